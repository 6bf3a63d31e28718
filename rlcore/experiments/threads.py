"""How many threads torch gets when rlcore runs deep learners for you.

A small network's gradient step on a CPU is all overhead: torch's default, one thread per
core, makes DQN on CartPole slower, not faster, and oversubscribes the machine as soon as
anything else runs (``rlcore experiment``'s process backend starts one worker per core).
So ``rlcore train`` and ``rlcore experiment`` give torch **one thread** (per worker) unless
told otherwise; a learner built in your own code (``DQN(...).learn``) never changes torch's
threads. The usual settings are respected, first match wins:

1. ``--threads N`` of ``rlcore train`` / ``rlcore experiment``: N threads;
2. ``RLCORE_TORCH_THREADS=N`` in the environment: N threads;
3. ``OMP_NUM_THREADS`` (or ``MKL_NUM_THREADS``) in the environment: torch reads it itself;
4. otherwise: 1.

>>> chosen_threads(4, environ={})
4
>>> chosen_threads(None, environ={"OMP_NUM_THREADS": "8"}) is None  # torch's own reading stands
True
>>> chosen_threads(None, environ={})
1
"""

from __future__ import annotations

import importlib.util
import os
import sys
from collections.abc import Mapping

from rlcore.validation import check_integer

__all__ = ["TORCH_THREADS_VARIABLE", "chosen_threads", "prepare_worker", "use_torch_threads"]

TORCH_THREADS_VARIABLE = "RLCORE_TORCH_THREADS"
"""The environment variable that sets torch's threads for rlcore's commands."""
_OWN_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")


def chosen_threads(requested: int | None, environ: Mapping[str, str] | None = None) -> int | None:
    """The thread count the rules above give; None when torch's own reading should stand."""
    environ = os.environ if environ is None else environ
    if requested is not None:
        return check_integer(requested, "threads", minimum=1)
    if environ.get(TORCH_THREADS_VARIABLE):
        try:
            return check_integer(int(environ[TORCH_THREADS_VARIABLE]), TORCH_THREADS_VARIABLE, 1)
        except ValueError:
            raise ValueError(
                f"{TORCH_THREADS_VARIABLE} must be a positive integer; got "
                f"{environ[TORCH_THREADS_VARIABLE]!r}"
            ) from None
    if any(environ.get(name) for name in _OWN_VARIABLES):
        return None
    return 1


def use_torch_threads(requested: int | None = None) -> int | None:
    """Apply :func:`chosen_threads` to torch in this process (when torch is installed)."""
    count = chosen_threads(requested)
    if count is not None and importlib.util.find_spec("torch") is not None:
        from rlcore.deep.threads import set_torch_threads

        set_torch_threads(count)
    return count


def prepare_worker(requested: int | None = None) -> None:
    """In a fresh worker process, before torch is imported: torch will start on the chosen count.

    Sets ``OMP_NUM_THREADS``, which torch reads when it is imported, so that workers that
    never run a deep learner never import torch. A spawned worker re-imports the caller's
    main module first, so torch may be imported already (a script that imports torch and
    calls ``run_experiment``): then its threads are set directly, or every worker would run
    torch's default of one thread per core and oversubscribe the machine.
    """
    count = chosen_threads(requested)
    if count is not None:
        os.environ["OMP_NUM_THREADS"] = str(count)
        if "torch" in sys.modules:
            from rlcore.deep.threads import set_torch_threads

            set_torch_threads(count)
