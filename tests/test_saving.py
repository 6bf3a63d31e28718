import os

import numpy as np
import pytest

from rlcore.saving import atomic_write_bytes, load_file, save_file


def test_round_trip(tmp_path):
    path = tmp_path / "model.safetensors"
    save_file(
        path,
        {"q": np.arange(6.0).reshape(2, 3), "n": np.array([1, 2], dtype=np.int64)},
        {"a": [1, 2]},
    )
    arrays, metadata = load_file(path)
    assert arrays["q"].tolist() == [[0, 1, 2], [3, 4, 5]] and arrays["n"].dtype == np.int64
    assert metadata == {"a": [1, 2]}


def test_failed_write_leaves_the_previous_file_intact(tmp_path, monkeypatch):
    path = tmp_path / "model.safetensors"
    save_file(path, {"q": np.zeros(3)}, {"version": 1})

    def crash(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(OSError, match="disk full"):
        save_file(path, {"q": np.ones(3)}, {"version": 2})
    monkeypatch.undo()
    arrays, metadata = load_file(path)
    assert metadata["version"] == 1 and arrays["q"].tolist() == [0, 0, 0]
    assert [p.name for p in tmp_path.iterdir()] == ["model.safetensors"]  # no temporary left


def test_foreign_files_and_missing_folders_are_refused(tmp_path):
    from safetensors.numpy import save_file as plain_save

    plain_save({"x": np.zeros(1)}, str(tmp_path / "plain.safetensors"))
    with pytest.raises(ValueError, match="not an rlcore file"):
        load_file(tmp_path / "plain.safetensors")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        atomic_write_bytes(tmp_path / "missing" / "file", b"x")
    with pytest.raises(TypeError, match="dtype object"):
        save_file(tmp_path / "obj.safetensors", {"x": np.array([None])}, {})


def test_holds_checks_the_saved_class(tmp_path):
    path = tmp_path / "agent.safetensors"
    save_file(path, {"q": np.zeros(2)}, {"class": "DQN"})
    assert load_file(path, holds="DQN")[1]["class"] == "DQN"
    with pytest.raises(ValueError, match="holds a 'DQN', not a FittedQ"):
        load_file(path, holds="FittedQ")
