import json

import pytest

from uad_lite.atomic import atomic_path, write_atomic, write_json


def test_writes_make_the_folder_and_replace_the_old_file(tmp_path):
    path = tmp_path / "a" / "b" / "results.json"
    write_json(path, {"x": 1})
    write_json(path, {"x": 2})
    assert json.loads(path.read_text()) == {"x": 2}
    write_atomic(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    assert [p.name for p in path.parent.iterdir()] == ["results.json"]  # no temporary file left


def test_a_failed_write_keeps_the_old_file_and_leaves_nothing(tmp_path):
    path = tmp_path / "table.md"
    write_atomic(path, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(path) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["table.md"]


def test_the_temporary_name_matches_no_glob_of_the_real_files(tmp_path):
    with atomic_path(tmp_path / "episode_00001.npz") as tmp:
        tmp.write_bytes(b"")
        assert tmp.parent == tmp_path and tmp.name.startswith(".") and tmp.suffix == ".tmp"
        assert not list(tmp_path.glob("episode_*.npz")) and not list(tmp_path.glob("*.npz"))
