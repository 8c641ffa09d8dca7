"""Example photos shipped with uad-lite (see LICENSES.md beside this file)."""

from pathlib import Path

FOLDER = Path(__file__).resolve().parent
COFFEE = FOLDER / "coffee.png"    # a cup of coffee on a saucer, with a spoon
CHELSEA = FOLDER / "chelsea.png"  # a cat
EXAMPLES = (COFFEE, CHELSEA)
