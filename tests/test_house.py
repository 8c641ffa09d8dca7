"""The house: imports run one way without circles, importing the package changes nothing global, and
``uad-lite query`` imports only what it needs."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

from uad_lite.assets import COFFEE

REPO = Path(__file__).resolve().parent.parent
# Where each subpackage's files are (pyproject's package-dir), and the layers: a module imports only its own
# layer and those below, the command line (uad_lite.cli and every *.cli module) being the top.
FOLDERS = {"uad_lite": REPO / "src" / "uad_lite", "uad_lite.export": REPO / "export", "uad_lite.robot": REPO / "robot",
           "uad_lite.plugins": REPO / "plugins"}
LAYERS = {"nn": 1, "export": 2, "annotate": 3, "plugins": 3, "evaluation": 4, "demo": 4, "robot": 5, "train": 6}
TOP = 9


def _modules() -> dict[str, Path]:
    found = {}
    for package, folder in FOLDERS.items():
        for path in folder.rglob("*.py"):
            parts = [p for p in path.relative_to(folder).with_suffix("").parts if p != "__init__"]
            found[".".join([package, *parts])] = path
    return found


def _imports(name: str, path: Path, lazy: bool) -> set[str]:
    """The modules `name` imports: at its top level (``if TYPE_CHECKING`` blocks too: a circle of type hints is
    a circle), and with `lazy` also inside functions. ``from package import name`` counts as the submodule
    where there is one."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found = set()

    def visit(node, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if top or lazy:
                if isinstance(child, ast.Import):
                    found.update(a.name for a in child.names)
                elif isinstance(child, ast.ImportFrom):
                    base = ".".join(package[:len(package) - child.level + 1]) if child.level else ""
                    module = ".".join(p for p in (base, child.module) if p)
                    found.update({module} | {f"{module}.{a.name}" for a in child.names})
            visit(child, top and not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    visit(ast.parse(path.read_text()), True)
    return found


def _graph(lazy: bool) -> dict[str, set[str]]:
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        imported = _imports(name, path, lazy)
        # a submodule named by `from package import submodule` stands for the package's own import
        graph[name] = {m for m in imported if m in modules and m != name
                       and not any(other.startswith(m + ".") for other in imported if other in modules)}
    return graph


def _layer(name: str) -> int:
    parts = name.split(".")
    if parts[-1] in ("cli", "__main__"):
        return TOP
    return LAYERS.get(parts[1], 0) if len(parts) > 1 else 0


def test_no_module_imports_a_higher_layer():
    upward = [f"{name} -> {dep}" for name, deps in _graph(lazy=True).items() for dep in deps
              if _layer(dep) > _layer(name)]
    assert upward == []
    assert "uad_lite.export" not in _graph(lazy=True)["uad_lite.nn.backbones"]


def test_no_import_circles():
    graph, seen, path, circles = _graph(lazy=False), set(), [], []

    def walk(node: str) -> None:
        if node in path:
            circles.append(path[path.index(node):] + [node])
            return
        if node in seen:
            return
        seen.add(node)
        path.append(node)
        for dep in sorted(graph[node]):
            walk(dep)
        path.pop()

    for node in sorted(graph):
        walk(node)
    assert circles == []


def _python(code: str, **env) -> str:
    environ = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env={**environ, **env}, cwd=REPO)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_importing_the_package_changes_nothing_global():
    defaults = _python("import PIL.Image, os; print(PIL.Image.MAX_IMAGE_PIXELS, os.environ.get('MUJOCO_GL'))")
    assert defaults == "89478485 None"
    assert _python("import uad_lite, PIL.Image, os; print(PIL.Image.MAX_IMAGE_PIXELS, os.environ.get('MUJOCO_GL'))"
                   ) == defaults
    assert _python("import uad_lite.robot, uad_lite.annotate, uad_lite.cli, PIL.Image, os; "
                   "print(PIL.Image.MAX_IMAGE_PIXELS, os.environ.get('MUJOCO_GL'))") == defaults


def test_mujoco_gl_is_set_where_mujoco_is_first_imported_unless_the_user_chose(monkeypatch):
    from uad_lite.headless import DEFAULT_GL, use_headless_gl

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    assert use_headless_gl() == DEFAULT_GL and os.environ["MUJOCO_GL"] == DEFAULT_GL
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert use_headless_gl() == "osmesa"


def test_query_imports_neither_robot_nor_annotate_nor_torch(tiny_bundle):
    out = _python("import sys; from uad_lite.cli import main; "
                  f"assert main(['query', {str(COFFEE)!r}, 'handle of the mug', '--bundle', {str(tiny_bundle.path)!r},"
                  " '--json']) == 0; "
                  "print(sorted(m for m in sys.modules if m.startswith(('uad_lite.robot', 'uad_lite.annotate', "
                  "'uad_lite.train', 'uad_lite.evaluation', 'torch'))))")
    assert out.splitlines()[-1] == "[]"


def test_the_full_parser_still_lists_every_command():
    from uad_lite.cli import COMMANDS, build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert list(sub.choices) == list(COMMANDS)
    assert list(next(a for a in build_parser(["query", "x", "y"])._actions if a.dest == "command").choices) == \
        ["query", "bundle"]
