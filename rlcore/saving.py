"""Saved files: arrays in safetensors plus JSON metadata, written atomically.

A saved learner is one ``.safetensors`` file: its arrays as tensors and everything else
(class name, hyperparameters, schedule positions, generator states) as JSON in the file's
metadata. Nothing in the file is code and loading never executes anything from it.
Writes go to a temporary file in the same folder, are flushed with ``fsync`` and then
renamed over the target, so a crash at any moment leaves the previous file intact.

>>> import tempfile, pathlib, numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "q.safetensors"
>>> save_file(path, {"q_values": np.eye(2)}, {"kind": "demo", "steps": 3})
>>> arrays, meta = load_file(path)
>>> meta["steps"], arrays["q_values"].tolist()
(3, [[1.0, 0.0], [0.0, 1.0]])
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from safetensors.numpy import load as _load_bytes
from safetensors.numpy import save as _save_bytes

__all__ = ["atomic_write_bytes", "load_file", "save_file"]

_METADATA_KEY = "rlcore"
FORMAT_VERSION = 1


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename, fsync folder)."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(
            f"cannot save to {str(target)!r}: folder {str(folder)!r} does not exist"
        )
    handle, temporary = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(handle, "wb") as stream:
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


def save_file(
    path: str | os.PathLike[str],
    arrays: Mapping[str, np.ndarray],
    metadata: Mapping[str, Any],
) -> None:
    """Save named arrays and JSON-serialisable metadata to one safetensors file, atomically."""
    tensors = {name: np.ascontiguousarray(value) for name, value in arrays.items()}
    for name, value in tensors.items():
        if value.dtype == object:
            raise TypeError(f"array {name!r} has dtype object, which cannot be saved")
    header = {_METADATA_KEY: json.dumps({"format_version": FORMAT_VERSION, **metadata})}
    atomic_write_bytes(path, _save_bytes(tensors, metadata=header))


def load_file(
    path: str | os.PathLike[str], *, holds: str | None = None
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Load what :func:`save_file` wrote: ``(arrays, metadata)``; never runs code from the file.

    ``holds``: the class name the metadata's ``"class"`` must give, else a ValueError saying
    what the file holds instead.
    """
    data = Path(path).read_bytes()
    arrays = _load_bytes(data)
    # The safetensors layout: an 8-byte little-endian length, then a JSON header.
    header_length = int.from_bytes(data[:8], "little")
    header = json.loads(data[8 : 8 + header_length]).get("__metadata__") or {}
    if _METADATA_KEY not in header:
        raise ValueError(
            f"{os.fspath(path)!r} is not an rlcore file (no {_METADATA_KEY!r} metadata)"
        )
    metadata = json.loads(header[_METADATA_KEY])
    version = metadata.pop("format_version", None)
    if version != FORMAT_VERSION:
        raise ValueError(
            f"{os.fspath(path)!r} has format version {version!r}; expected {FORMAT_VERSION}"
        )
    if holds is not None and metadata.get("class") != holds:
        raise ValueError(f"{os.fspath(path)!r} holds a {metadata.get('class')!r}, not a {holds}")
    return arrays, metadata
