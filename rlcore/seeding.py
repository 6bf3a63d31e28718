"""Seeds and generators: the one place where randomness is created.

Every random draw in rlcore comes from a :class:`numpy.random.Generator` made here from an
explicit seed; nothing reads or writes NumPy's (or Python's) global random state.

>>> rng = make_rng(7)
>>> int(rng.integers(100)) == int(make_rng(7).integers(100))
True
>>> [int(s) for s in spawn_seeds(0, 3)] == [int(s) for s in spawn_seeds(0, 3)]
True
"""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np

SeedLike: TypeAlias = "int | np.random.Generator | np.random.SeedSequence | None"

__all__ = [
    "ENV_CHILD",
    "SeedLike",
    "env_seed",
    "generator_from_state",
    "generator_state",
    "make_rng",
    "spawn_rngs",
    "spawn_seeds",
]


def _check_seed(seed: object) -> None:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(
            f"seed must be an int, a numpy Generator, a SeedSequence or None; got {seed!r}"
        )
    if int(seed) < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")


def make_rng(seed: SeedLike = None) -> np.random.Generator:
    """Return a Generator for ``seed``.

    An int or SeedSequence makes a new PCG64 generator; a Generator is returned as it is
    (so that callers can share one stream); ``None`` draws fresh OS entropy, which is the
    only non-reproducible choice and is never a default inside rlcore's learners.
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, np.random.SeedSequence):
        return np.random.Generator(np.random.PCG64(seed))
    if seed is not None:
        _check_seed(seed)
    return np.random.Generator(np.random.PCG64(seed))


def _seed_sequence(seed: SeedLike) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, np.random.Generator):
        # Child seeds drawn from the generator itself: advances it, stays reproducible.
        return np.random.SeedSequence(int(seed.integers(2**63)))
    if seed is not None:
        _check_seed(seed)
    return np.random.SeedSequence(seed)


def spawn_seeds(seed: SeedLike, count: int) -> list[int]:
    """Return ``count`` independent child seeds (ints) derived from ``seed``.

    The i-th child depends only on ``seed`` and ``i``, never on how many siblings are
    spawned, so runs of a grid can be derived in any order or place.
    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise ValueError(f"count must be a non-negative integer; got {count!r}")
    children = _seed_sequence(seed).spawn(int(count))
    return [int(child.generate_state(2, np.uint32).view(np.uint64)[0] >> 1) for child in children]


#: The child of a learner's seed that seeds its env's first reset (see :func:`env_seed`).
ENV_CHILD = 1


def env_seed(seed: int) -> int:
    """The seed of a learner's env: its first reset's, the one rule of every learner's loop.

    It is child :data:`ENV_CHILD` of ``spawn_seeds(seed, ...)`` (which depends only on the
    seed and the index), so a learner's other streams take the other children. Every later
    reset continues the env's own generator.

    >>> env_seed(0) == spawn_seeds(0, 2)[1]
    True
    """
    return spawn_seeds(seed, ENV_CHILD + 1)[ENV_CHILD]


def spawn_rngs(seed: SeedLike, count: int) -> list[np.random.Generator]:
    """Return ``count`` independent Generators derived from ``seed`` (see spawn_seeds)."""
    return [make_rng(child) for child in spawn_seeds(seed, count)]


def generator_state(rng: np.random.Generator) -> dict[str, Any]:
    """Return the bit generator's state as a JSON-serialisable dict (for checkpoints)."""
    state = rng.bit_generator.state
    return _to_json(state)


def generator_from_state(state: dict[str, Any]) -> np.random.Generator:
    """Rebuild a Generator from :func:`generator_state`'s dict (PCG64 only)."""
    name = state.get("bit_generator")
    if name != "PCG64":
        raise ValueError(f"only PCG64 generator states can be restored; got {name!r}")
    bit_generator = np.random.PCG64()
    bit_generator.state = state  # type: ignore[assignment]
    return np.random.Generator(bit_generator)


def _to_json(value: Any) -> Any:
    if isinstance(value, dict):
        return {key: _to_json(item) for key, item in value.items()}
    if isinstance(value, np.integer):
        return int(value)
    return value
