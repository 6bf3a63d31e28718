"""The one file format: round trip, atomic writes, modes, leftovers, and every refusal."""

import json
import os
import stat
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from safetensors.numpy import save as plain_save

from rlcore.envs import env_for_file, make_registered
from rlcore.saving import (
    FORMAT_VERSION,
    FileFormatError,
    atomic_write_bytes,
    describe_env,
    load_file,
    save_file,
)


def _save(path, **overrides):
    options = {"learner": "Demo", "config": {"gamma": 0.9}, "state": {"steps": 3}}
    options.update(overrides)
    arrays = options.pop("arrays", {"q": np.arange(6.0).reshape(2, 3)})
    save_file(path, arrays, **options)


def test_round_trip(tmp_path):
    path = tmp_path / "model.safetensors"
    arrays = {"q": np.arange(6.0).reshape(2, 3), "n": np.array([1, 2], dtype=np.int64)}
    save_file(path, arrays, learner="Demo", config={"a": [1, 2]}, state={"s": {"t": 1}},
              env=gym.make("FrozenLake-v1", is_slippery=False))
    saved = load_file(path, learner="Demo")
    assert saved.arrays["q"].tolist() == [[0, 1, 2], [3, 4, 5]]
    assert saved.arrays["n"].dtype == np.int64
    assert (saved.learner, saved.config, saved.state) == ("Demo", {"a": [1, 2]}, {"s": {"t": 1}})
    assert saved.env == {"id": "FrozenLake-v1", "kwargs": {"map_name": "4x4", "is_slippery": False},
                         "max_episode_steps": 100}
    assert saved.spaces == {"observation": {"type": "Discrete", "n": 16, "start": 0},
                            "action": {"type": "Discrete", "n": 4, "start": 0}}
    made = env_for_file(saved, None)  # made from the registry, with the saved kwargs
    assert made.spec.id == "FrozenLake-v1" and made.spec.kwargs["is_slippery"] is False


def test_failed_write_leaves_the_previous_file_intact(tmp_path, monkeypatch):
    path = tmp_path / "model.safetensors"
    _save(path, state={"version": 1})

    def crash(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(OSError, match="disk full"):
        _save(path, state={"version": 2})
    monkeypatch.undo()
    assert load_file(path).state["version"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["model.safetensors"]  # no temporary left


def test_a_killed_save_leaves_litter_that_the_next_save_removes(tmp_path):
    path = tmp_path / "model.safetensors"
    code = (
        "import os, sys, numpy as np\n"
        "import rlcore.saving as saving\n"
        "def die(fd):\n"
        "    os._exit(9)  # killed after writing, before the rename\n"
        "os.fsync = die\n"
        f"saving.save_file({str(path)!r}, {{'q': np.zeros(10**6)}}, learner='Demo', config={{}})\n"
    )
    result = subprocess.run([sys.executable, "-c", code], check=False)
    assert result.returncode == 9
    litter = list(tmp_path.glob(".model.safetensors.*.tmp"))
    assert len(litter) == 1 and litter[0].stat().st_size > 8 * 10**6
    assert not path.exists()
    _save(path)
    assert [p.name for p in tmp_path.iterdir()] == ["model.safetensors"]


def test_saved_files_get_the_usual_mode(tmp_path):
    old = os.umask(0o022)
    try:
        path = tmp_path / "model.safetensors"
        _save(path)
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        path.chmod(0o600)
        _save(path)  # a file saved over keeps its own mode
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_foreign_files_and_missing_folders_are_refused(tmp_path):
    (tmp_path / "plain.safetensors").write_bytes(plain_save({"x": np.zeros(1)}))
    with pytest.raises(FileFormatError, match="not an rlcore file"):
        load_file(tmp_path / "plain.safetensors")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        atomic_write_bytes(tmp_path / "missing" / "file", b"x")
    with pytest.raises(TypeError, match="dtype object"):
        _save(tmp_path / "obj.safetensors", arrays={"x": np.array([None])})
    with pytest.raises(FileFormatError, match="no such file"):
        load_file(tmp_path / "absent.safetensors")
    with pytest.raises(FileFormatError, match="a folder"):
        load_file(tmp_path)


def test_the_class_is_checked(tmp_path):
    path = tmp_path / "agent.safetensors"
    _save(path, learner="DQN")
    assert load_file(path, learner="DQN").learner == "DQN"
    with pytest.raises(FileFormatError, match="holds a DQN, not a FittedQ"):
        load_file(path, learner="FittedQ")
    with pytest.raises(FileFormatError, match="holds a DQN, not a QLearning or Sarsa"):
        load_file(path, learner=("QLearning", "Sarsa"))


def _rewrite(path, edit):
    """Rewrite the rlcore metadata of ``path`` with ``edit(document)`` (checksum kept stale)."""
    data = path.read_bytes()
    length = int.from_bytes(data[:8], "little")
    header = json.loads(data[8 : 8 + length])
    document = json.loads(header["__metadata__"]["rlcore"])
    edit(document)
    header["__metadata__"]["rlcore"] = json.dumps(document)
    encoded = json.dumps(header).encode()
    encoded += b" " * (-len(encoded) % 8)
    path.write_bytes(len(encoded).to_bytes(8, "little") + encoded + data[8 + length :])


def test_an_older_or_newer_format_is_named(tmp_path):
    path = tmp_path / "old.safetensors"
    _save(path)
    _rewrite(path, lambda d: d.update(format_version=1, rlcore_version="0.1.0"))
    with pytest.raises(FileFormatError, match=r"written by rlcore 0\.1\.0 in file format 1; this "
                       rf"rlcore \(.*\) reads format {FORMAT_VERSION}: train and save it again"):
        load_file(path)
    _rewrite(path, lambda d: d.update(format_version=FORMAT_VERSION + 1, rlcore_version="9.0"))
    with pytest.raises(FileFormatError, match="upgrade rlcore"):
        load_file(path)


def test_any_edit_breaks_the_checksum(tmp_path):
    path = tmp_path / "model.safetensors"
    _save(path)
    _rewrite(path, lambda d: d["config"].update(gamma=0.5))
    with pytest.raises(FileFormatError, match="checksum does not match"):
        load_file(path)
    _save(path)
    data = bytearray(path.read_bytes())
    data[-5] ^= 0x01  # one bit of the tensor data
    path.write_bytes(bytes(data))
    with pytest.raises(FileFormatError, match="checksum does not match"):
        load_file(path)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"", "0 bytes long"),
        (b"\x10\x00\x00\x00\x00\x00\x00\x00{}", "truncated"),
        (b"\x02\x00\x00\x00\x00\x00\x00\x00[]", "not a JSON object"),
        (b"\x02\x00\x00\x00\x00\x00\x00\x00{x", "not valid JSON"),
    ],
)
def test_broken_headers_are_refused_naming_the_file(tmp_path, data, message):
    path = tmp_path / "broken.safetensors"
    path.write_bytes(data)
    with pytest.raises(FileFormatError, match=message) as error:
        load_file(path)
    assert str(path) in str(error.value)


def test_envs_that_cannot_be_remade_and_envs_of_other_shapes(tmp_path):
    env = gym.make("rlcore/GridWorld-v0")
    assert describe_env(env)["id"] == "rlcore/GridWorld-v0"
    path = tmp_path / "lake.safetensors"
    _save(path, env=gym.make("FrozenLake-v1"))
    saved = load_file(path)
    with pytest.raises(FileFormatError, match="saved for FrozenLake-v1, not for the given env "
                       "rlcore/GridWorld-v0"):
        env_for_file(saved, gym.make("rlcore/GridWorld-v0", size=(4, 4)))
    with pytest.raises(FileFormatError, match=r"observations Discrete\(16\), actions "
                       r"Discrete\(4\)\); the given env CliffWalking-v1 has observations "
                       r"Discrete\(48\)"):
        env_for_file(saved, make_registered("CliffWalking-v1"))
    assert env_for_file(saved, gym.make("FrozenLake-v1", is_slippery=False)).spec.id


def test_a_module_prefixed_env_id_is_never_imported(tmp_path):
    (tmp_path / "evilmod.py").write_text(
        "import pathlib\npathlib.Path('MARKER').write_text('ran')\n"
    )
    code = (
        "from rlcore.envs import env_for_file\n"
        "from rlcore.saving import SavedFile\n"
        "env = {'id': 'evilmod:Evil-v0', 'kwargs': {}, 'max_episode_steps': None}\n"
        "saved = SavedFile('evil.safetensors', 'Demo', {}, {}, env, None, '0', {})\n"
        "try:\n    env_for_file(saved, None)\nexcept ValueError as error:\n    print(error)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path,
                            capture_output=True, text=True, check=True)
    assert "names a module to import" in result.stdout and "evil.safetensors" in result.stdout
    assert not (tmp_path / "MARKER").exists()
