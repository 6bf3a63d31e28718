"""Buffered uniform random numbers whose position can be saved and restored exactly.

Drawing one float at a time from a :class:`numpy.random.Generator` costs far more than the
rest of a tabular update, so learners draw uniforms in blocks. A block of ``k`` doubles is
the same sequence as ``k`` scalar ``random()`` calls, so buffering changes nothing but the
speed. The state saved in a checkpoint is the generator's state at the start of the
current block plus the position inside it; restoring redraws the block.

>>> stream = UniformStream(make_rng(0), block=4)
>>> first = [stream.next() for _ in range(6)]
>>> again = UniformStream.from_state(UniformStream(make_rng(0), block=4).state())
>>> [again.next() for _ in range(6)] == first
True
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rlcore.seeding import generator_from_state, generator_state, make_rng

__all__ = ["UniformStream"]

#: Default block size: a multiple of 2, since each epsilon-greedy choice takes two uniforms.
DEFAULT_BLOCK = 4096
#: The largest block a saved state may ask for (a file never sizes an allocation freely).
MAX_BLOCK = 1 << 20


class UniformStream:
    """Uniforms in [0, 1) from ``rng``, drawn ``block`` at a time."""

    def __init__(self, rng: np.random.Generator, *, block: int = DEFAULT_BLOCK) -> None:
        if block < 2 or block % 2:
            raise ValueError(f"block must be an even integer >= 2; got {block!r}")
        self.rng = rng
        self.block = block
        self.buffer: list[float] = []
        self.position = block
        self._block_state: dict[str, Any] = generator_state(rng)

    def refill(self) -> None:
        """Draw the next block (called when ``position`` reaches ``block``)."""
        self._block_state = generator_state(self.rng)
        self.buffer = self.rng.random(self.block).tolist()
        self.position = 0

    def next(self) -> float:
        """One uniform."""
        if self.position >= self.block:
            self.refill()
        value = self.buffer[self.position]
        self.position += 1
        return value

    def pair(self) -> tuple[float, float]:
        """Two uniforms (the block size is even, so a pair never straddles two blocks)."""
        position = self.position
        if position >= self.block:
            self.refill()
            position = 0
        self.position = position + 2
        return self.buffer[position], self.buffer[position + 1]

    def state(self) -> dict[str, Any]:
        """JSON-able state: the generator at the block's start and the position in it."""
        if self.position >= self.block:  # block used up: the generator is where to go on
            current = generator_state(self.rng)
            return {"block_state": current, "position": self.block, "block": self.block}
        return {"block_state": self._block_state, "position": self.position, "block": self.block}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> UniformStream:
        """Rebuild a stream from :meth:`state`, positioned exactly where it was."""
        block, position = state["block"], state["position"]
        for name, value, high in (("block", block, MAX_BLOCK), ("position", position, block)):
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= high:
                raise ValueError(f"a uniform stream's {name} must be an int in [0, {high}]; "
                                 f"got {value!r}")
        stream = cls(generator_from_state(state["block_state"]), block=block)
        if position < stream.block:  # a block was drawn: draw it again
            stream.refill()
            stream.position = position
        return stream

    @classmethod
    def from_seed(cls, seed: int, *, block: int = DEFAULT_BLOCK) -> UniformStream:
        """A stream from a fresh PCG64 generator seeded with ``seed``."""
        return cls(make_rng(seed), block=block)
