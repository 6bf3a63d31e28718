"""Saved files: one format, one reader, one trust boundary.

Every saved learner or agent is one ``.safetensors`` file: its arrays as tensors, and one
JSON document in the file's metadata with

- ``format`` (``"rlcore"``), ``format_version`` and the ``rlcore_version`` that wrote it;
- ``class``: the learner's class name (``"QLearning"``, ``"DQN"``, ``"UCB1"``, ...);
- ``env``: the env as a Gymnasium-registered id with its JSON keyword arguments
  (``{"id": "FrozenLake-v1", "kwargs": {...}, "max_episode_steps": 100}``), or None;
- ``spaces``: the observation and action spaces the learner was made for, or None;
- ``config``: the learner's configuration (its constructor's keyword arguments);
- ``state``: everything else it needs to go on exactly (counters, generator states);

beside it, ``rlcore.sha256``: a SHA-256 checksum of that JSON and of every tensor's name,
dtype, shape and bytes, so a changed byte anywhere is found.

Reading (:func:`load_file`) checks all of it and turns every problem (an empty, truncated
or corrupt file, JSON of the wrong shape, missing keys, another learner's file, a file made
for another env, a checksum that does not match) into one error type,
:class:`FileFormatError` (a ``ValueError``), whose message names the file and what is wrong.
Nothing in a file is code and reading never imports, calls or builds anything the file
names: learners rebuild their env only through :func:`rlcore.envs.env_for_file`, which makes
ids already in Gymnasium's registry and nothing else.

Writes go to a temporary file in the same folder, are flushed with ``fsync`` and renamed
over the target, so a crash at any moment leaves the previous file intact; the next save of
the same path removes what a killed save left behind. Saved files get the user's usual
file mode (a file saved over keeps its own).

>>> import tempfile, pathlib, numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "q.safetensors"
>>> save_file(path, {"q_values": np.eye(2)}, learner="Demo", config={"gamma": 0.9},
...           state={"steps": 3})
>>> saved = load_file(path, learner="Demo")
>>> saved.learner, saved.config["gamma"], saved.state["steps"], saved.arrays["q_values"].tolist()
('Demo', 0.9, 3, [[1.0, 0.0], [0.0, 1.0]])
>>> path.write_bytes(path.read_bytes()[:-3])  and None  # a truncated file
>>> try:
...     load_file(path)
... except FileFormatError as error:
...     print(error.problem)
not a readable safetensors file (truncated or corrupt): ...
"""

from __future__ import annotations

import glob
import hashlib
import json
import math
import os
import stat
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from safetensors.numpy import load as _load_bytes
from safetensors.numpy import save as _save_bytes

from rlcore.version import __version__

__all__ = [
    "FORMAT_VERSION",
    "FileFormatError",
    "SavedFile",
    "atomic_write_bytes",
    "describe_env",
    "describe_space",
    "load_file",
    "save_file",
]

FORMAT_NAME = "rlcore"
FORMAT_VERSION = 2
_METADATA_KEY = "rlcore"
_CHECKSUM_KEY = "rlcore.sha256"
_TOP_KEYS = ("format", "format_version", "rlcore_version", "class", "env", "spaces", "config",
             "state")
_ENV_KEYS = ("id", "kwargs", "max_episode_steps")


class FileFormatError(ValueError):
    """A saved file that cannot be loaded; the message names the file and what is wrong."""

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        self.path = os.fspath(path)
        self.problem = problem
        super().__init__(f"cannot load {self.path!r}: {problem}")


# -- writing ------------------------------------------------------------------------------
def _umask() -> int:
    try:  # Linux: read it without changing it (no race with other threads)
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _process_alive(pid: int) -> bool:
    if os.name != "posix":
        return True  # os.kill(pid, 0) would end the process on Windows: leave it be
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_leftovers(folder: Path, name: str) -> None:
    """Remove temporary files of earlier saves of ``name`` whose process is gone."""
    for leftover in folder.glob(f".{glob.escape(name)}.*.tmp"):
        parts = leftover.name[len(name) + 2 :].split(".")
        if len(parts) != 3 or not parts[0].isdigit():
            continue
        pid = int(parts[0])
        if pid != os.getpid() and not _process_alive(pid):
            leftover.unlink(missing_ok=True)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename, fsync folder)."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(
            f"cannot save to {str(target)!r}: folder {str(folder)!r} does not exist"
        )
    _remove_leftovers(folder, target.name)
    try:
        mode = stat.S_IMODE(target.stat().st_mode)
    except FileNotFoundError:
        mode = 0o666 & ~_umask()
    handle, temporary = tempfile.mkstemp(
        prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=folder
    )
    try:
        with os.fdopen(handle, "wb") as stream:
            os.chmod(temporary, mode)
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    directory = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)


def _checksum(document: str, arrays: Mapping[str, np.ndarray]) -> str:
    digest = hashlib.sha256(b"rlcore-file\0" + document.encode("utf-8"))
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"\0{name}\0{array.dtype.str}\0{list(array.shape)}\0".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def _json_data(value: Any) -> bool:
    """Whether ``value`` is plain JSON data (finite numbers, strings, lists, str-keyed dicts)."""
    if value is None or isinstance(value, (bool, str, int)):
        return True
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, (list, tuple)):
        return all(_json_data(item) for item in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _json_data(v) for k, v in value.items())
    return False


def describe_space(space: Any) -> dict[str, Any]:
    """A Gymnasium space as JSON data: type and sizes (what a learner's arrays depend on)."""
    kind = type(space).__name__
    if kind == "Discrete":
        return {"type": kind, "n": int(space.n), "start": int(space.start)}
    if kind == "Box":
        return {"type": kind, "shape": [int(n) for n in space.shape], "dtype": str(space.dtype)}
    if kind == "MultiDiscrete":
        return {"type": kind, "nvec": np.asarray(space.nvec).astype(int).tolist()}
    return {"type": kind, "text": str(space)}


def space_text(description: Mapping[str, Any] | None) -> str:
    """A short text of :func:`describe_space`'s output, e.g. ``Discrete(16)``."""
    if not description:
        return "unknown"
    kind = description.get("type")
    if kind == "Discrete":
        start = description.get("start", 0)
        return f"Discrete({description.get('n')}{'' if not start else f', start={start}'})"
    if kind == "Box":
        return f"Box{tuple(description.get('shape', ()))} {description.get('dtype')}"
    if kind == "MultiDiscrete":
        return f"MultiDiscrete({description.get('nvec')})"
    return str(description.get("text", kind))


def describe_env(env: Any) -> dict[str, Any] | None:
    """``{"id", "kwargs", "max_episode_steps"}`` of a registered env, else None.

    ``kwargs`` is None when some keyword argument is not JSON data (a function, an array):
    such an env cannot be rebuilt from the file, and loading it needs ``env=``.
    """
    spec = getattr(env, "spec", None)
    if spec is None or not isinstance(getattr(spec, "id", None), str):
        return None
    kwargs = {k: v for k, v in dict(spec.kwargs).items() if k != "render_mode"}
    steps = spec.max_episode_steps
    return {"id": spec.id, "kwargs": kwargs if _json_data(kwargs) else None,
            "max_episode_steps": steps}


def _spaces(env: Any) -> dict[str, Any] | None:
    if env is None or not hasattr(env, "observation_space"):
        return None
    return {
        "observation": describe_space(env.observation_space),
        "action": describe_space(env.action_space),
    }


def save_file(
    path: str | os.PathLike[str],
    arrays: Mapping[str, np.ndarray],
    *,
    learner: str,
    config: Mapping[str, Any],
    state: Mapping[str, Any] | None = None,
    env: Any = None,
) -> None:
    """Save a learner: named arrays and its class, config and state, atomically.

    ``env`` (a Gymnasium env, or None) is described by its registered id and keyword
    arguments and by its spaces, so that loading can rebuild it or check the one given.
    """
    tensors = {name: np.ascontiguousarray(value) for name, value in arrays.items()}
    for name, value in tensors.items():
        if value.dtype == object:
            raise TypeError(f"array {name!r} has dtype object, which cannot be saved")
    body = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "rlcore_version": __version__,
        "class": learner,
        "env": describe_env(env) if env is not None else None,
        "spaces": _spaces(env),
        "config": dict(config),
        "state": dict(state or {}),
    }
    if not _json_data(body):
        raise TypeError(f"{learner}'s saved configuration and state must be plain JSON data")
    document = json.dumps(body, sort_keys=True, allow_nan=False)
    header = {_METADATA_KEY: document, _CHECKSUM_KEY: _checksum(document, tensors)}
    atomic_write_bytes(path, _save_bytes(tensors, metadata=header))


# -- reading ------------------------------------------------------------------------------
@dataclass(frozen=True)
class SavedFile:
    """A file read by :func:`load_file`: checked, with its parts by name."""

    path: str
    """The file, as given."""
    learner: str
    """The saved class name."""
    config: dict[str, Any]
    """The learner's configuration (constructor keyword arguments)."""
    state: dict[str, Any]
    """Everything else the learner saved (counters, generator states)."""
    env: dict[str, Any] | None
    """``{"id", "kwargs", "max_episode_steps"}`` of the env it was saved with, or None."""
    spaces: dict[str, Any] | None
    """``{"observation": ..., "action": ...}`` (see :func:`describe_space`), or None."""
    rlcore_version: str
    """The rlcore version that wrote the file."""
    arrays: dict[str, np.ndarray] = field(repr=False)
    """The saved arrays by name."""

    def error(self, problem: str) -> FileFormatError:
        """A :class:`FileFormatError` about this file."""
        return FileFormatError(self.path, problem)

    @contextmanager
    def reading(self) -> Iterator[None]:
        """Turn a missing key or a value of the wrong type found while rebuilding into one error.

        Loaders rebuild a learner inside ``with saved.reading():`` so that a file whose JSON
        lacks a key or holds a value of the wrong kind raises :class:`FileFormatError`.
        """
        try:
            yield
        except FileFormatError:
            raise
        except KeyError as error:
            raise self.error(f"the file lacks the entry {error.args[0]!r}") from None
        except (TypeError, ValueError, IndexError, AttributeError, OverflowError) as error:
            raise self.error(f"the saved data is not what {self.learner} writes: {error}") from None

    def array(
        self,
        name: str,
        *,
        shape: Sequence[int] | None = None,
        kind: str | None = None,
    ) -> np.ndarray:
        """The array ``name``, checked against ``shape`` and dtype ``kind`` (``"f"``, ``"i"``)."""
        if name not in self.arrays:
            raise self.error(f"the file lacks the array {name!r}")
        array = self.arrays[name]
        if shape is not None and tuple(array.shape) != tuple(shape):
            raise self.error(
                f"the array {name!r} has shape {tuple(array.shape)}; expected {tuple(shape)}"
            )
        if kind is not None and array.dtype.kind not in kind:
            raise self.error(f"the array {name!r} has dtype {array.dtype}; expected kind {kind!r}")
        return array

    def arrays_under(self, prefix: str) -> dict[str, np.ndarray]:
        """The arrays whose name starts with ``prefix``, keyed by the rest of the name."""
        return {k[len(prefix) :]: v for k, v in self.arrays.items() if k.startswith(prefix)}

    def check_spaces(self, env: Any) -> None:
        """Refuse ``env`` if its id or spaces differ from the ones the file was saved with.

        The spaces must match exactly (they size the learner's arrays); the id must match
        when both the file and ``env`` have one. Keyword arguments may differ (e.g. a policy
        learned on the slippery lake, evaluated on the non-slippery one).
        """
        given = _spaces(env)
        saved_id = (self.env or {}).get("id")
        spec = getattr(env, "spec", None)
        given_id = getattr(spec, "id", None) if spec is not None else None
        if self.spaces is not None and given is not None and given != self.spaces:
            raise self.error(
                f"it was saved for {saved_id or 'an env'} (observations "
                f"{space_text(self.spaces.get('observation'))}, actions "
                f"{space_text(self.spaces.get('action'))}); the given env "
                f"{given_id or type(env).__name__} has observations "
                f"{space_text(given['observation'])}, actions {space_text(given['action'])}"
            )
        if saved_id is not None and given_id is not None and saved_id != given_id:
            raise self.error(
                f"it was saved for {saved_id}, not for the given env {given_id}; pass an env "
                f"made with {saved_id!r}"
            )


def _header(path: str, data: bytes) -> dict[str, Any]:
    if len(data) < 8:
        raise FileFormatError(path, f"the file is {len(data)} bytes long: empty or truncated")
    length = int.from_bytes(data[:8], "little")
    if length > len(data) - 8:
        raise FileFormatError(
            path, f"the header claims {length} bytes but the file has {len(data) - 8}: truncated"
        )
    try:
        header = json.loads(data[8 : 8 + length])
    except (ValueError, RecursionError) as error:
        raise FileFormatError(path, f"the header is not valid JSON ({error})") from None
    if not isinstance(header, dict):
        raise FileFormatError(path, "the header is not a JSON object")
    metadata = header.get("__metadata__")
    if not isinstance(metadata, dict) or _METADATA_KEY not in metadata:
        raise FileFormatError(path, f"not an rlcore file (no {_METADATA_KEY!r} metadata)")
    return metadata


def _document(path: str, text: Any) -> dict[str, Any]:
    try:
        body = json.loads(text) if isinstance(text, str) else None
    except (ValueError, RecursionError) as error:
        raise FileFormatError(path, f"its rlcore metadata is not valid JSON ({error})") from None
    if not isinstance(body, dict):
        raise FileFormatError(path, "its rlcore metadata is not a JSON object")
    version = body.get("format_version")
    writer = body.get("rlcore_version", "an earlier rlcore")
    if version != FORMAT_VERSION:
        newer = isinstance(version, int) and version > FORMAT_VERSION
        advice = "upgrade rlcore" if newer else "train and save it again with this rlcore"
        raise FileFormatError(
            path,
            f"it was written by rlcore {writer} in file format {version!r}; this rlcore "
            f"({__version__}) reads format {FORMAT_VERSION}: {advice}",
        )
    missing = [key for key in _TOP_KEYS if key not in body]
    if missing or body.get("format") != FORMAT_NAME:
        raise FileFormatError(path, f"its rlcore metadata lacks {missing or ['format']}")
    for key, kind in (("class", str), ("config", dict), ("state", dict)):
        if not isinstance(body[key], kind):
            raise FileFormatError(path, f"its {key!r} entry is not a JSON {kind.__name__}")
    return body


def _check_env_entry(path: str, env: Any) -> None:
    if env is None:
        return
    if not isinstance(env, dict) or set(env) != set(_ENV_KEYS):
        raise FileFormatError(
            path, f"its env entry must hold exactly {list(_ENV_KEYS)}; got {env!r}"
        )
    kwargs = env["kwargs"]
    if not isinstance(env["id"], str) or not (kwargs is None or isinstance(kwargs, dict)):
        raise FileFormatError(path, f"its env entry is malformed: {env!r}")
    steps = env["max_episode_steps"]
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        raise FileFormatError(path, f"its env's max_episode_steps is not a positive int: {steps!r}")


def load_file(
    path: str | os.PathLike[str], *, learner: str | Sequence[str] | None = None
) -> SavedFile:
    """Read and check a file :func:`save_file` wrote; never runs anything from it.

    ``learner``: the class name (or names) the file must hold; any other raises a
    :class:`FileFormatError` saying what the file holds instead.
    """
    name = os.fspath(path)
    try:
        data = Path(path).read_bytes()
    except IsADirectoryError:
        raise FileFormatError(name, "it is a folder, not a file") from None
    except FileNotFoundError:
        raise FileFormatError(name, "no such file") from None
    except OSError as error:
        raise FileFormatError(name, f"it cannot be read ({error.strerror or error})") from None
    metadata = _header(name, data)
    body = _document(name, metadata.get(_METADATA_KEY))
    try:
        arrays = _load_bytes(data)
    except Exception as error:  # safetensors raises its own error type for every defect
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise FileFormatError(
            name, f"not a readable safetensors file (truncated or corrupt): {message}"
        ) from None
    if metadata.get(_CHECKSUM_KEY) != _checksum(metadata[_METADATA_KEY], arrays):
        raise FileFormatError(name, "its checksum does not match: the file was changed or damaged")
    _check_env_entry(name, body["env"])
    spaces = body["spaces"]
    if spaces is not None and not (
        isinstance(spaces, dict)
        and set(spaces) == {"observation", "action"}
        and all(isinstance(v, dict) and isinstance(v.get("type"), str) for v in spaces.values())
    ):
        raise FileFormatError(name, f"its spaces entry is malformed: {spaces!r}")
    wanted = (learner,) if isinstance(learner, str) else tuple(learner or ())
    if wanted and body["class"] not in wanted:
        raise FileFormatError(
            name, f"it holds a {body['class']}, not a {' or '.join(wanted)}"
        )
    return SavedFile(
        name,
        body["class"],
        body["config"],
        body["state"],
        body["env"],
        body["spaces"],
        str(body["rlcore_version"]),
        arrays,
    )
