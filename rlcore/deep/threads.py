"""Torch's thread count, set only when the command line or the runner asks (never by a learner).

>>> set_torch_threads(1)
>>> import torch
>>> torch.get_num_threads()
1
"""

from __future__ import annotations

import torch

from rlcore.validation import check_integer

__all__ = ["set_torch_threads"]


def set_torch_threads(count: int) -> None:
    """Run torch's intra-op parallelism on ``count`` threads in this process."""
    torch.set_num_threads(check_integer(count, "threads", minimum=1))
