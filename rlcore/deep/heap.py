"""glibc's malloc asked to keep freed heap, so a gradient step's buffers are not faulted in again.

A training step allocates and frees tensors of tens of KB to a few MB (a round's batches,
activations, gradients and targets). With glibc's defaults the top of the heap is given back
to the kernel once more than 128 KiB of it is free, and the next step faults the pages in
again, zeroed: about 880,000 minor page faults in one DQN run of 50,000 steps at the
defaults (CartPole-v1), 79,000 with 64 MiB kept. :class:`~rlcore.deep.DQN` asks for it
when it learns (not when it is built or loaded to predict), :class:`~rlcore.deep.BatchedDQN`
when it is built; it holds for the whole process (on Linux with glibc; elsewhere nothing
changes).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["TOP_PAD", "keep_freed_heap"]

#: Freed memory glibc's malloc keeps at the top of the heap (``M_TOP_PAD``).
TOP_PAD = 64 * 2**20
_M_TOP_PAD = -2
_asked = False


def keep_freed_heap() -> None:
    """Ask glibc's malloc (Linux), once per process, to keep :data:`TOP_PAD` bytes of freed heap."""
    global _asked
    if _asked or not sys.platform.startswith("linux"):
        return
    _asked = True
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.mallopt(_M_TOP_PAD, TOP_PAD)
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        return
