"""Buffered uniform random numbers whose position can be saved and restored exactly.

Drawing one float at a time from a :class:`numpy.random.Generator` costs far more than the
rest of a tabular update, so learners draw uniforms in blocks. A block of ``k`` doubles is
the same sequence as ``k`` scalar ``random()`` calls, so buffering changes nothing but the
speed. The state saved in a checkpoint is the generator's state at the start of the
current block plus the position inside it; restoring redraws the block.

The compiled kernel reads the stream as one array: :meth:`UniformStream.lookahead` lays the
rest of the current block and as many further blocks as asked for end to end (each drawn
as a refill would draw it, its generator state noted), and :meth:`UniformStream.settle`
takes the position the kernel reached in it, keeps the block that position lies in and puts
the generator back to that block's end. Blocks are even and uniforms are taken in pairs, so
reading across block boundaries takes the same uniforms as refilling at them, and the
stream afterwards (block, position, generator) is the one ``pair()`` calls would have left.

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
        self.buffer: np.ndarray = np.zeros(0)
        self.position = block
        self._block_state: dict[str, Any] = generator_state(rng)
        self._ahead: tuple[np.ndarray, list[dict[str, Any]]] | None = None

    def refill(self) -> None:
        """Draw the next block (called when ``position`` reaches ``block``)."""
        self._block_state = generator_state(self.rng)
        self.buffer = self.rng.random(self.block)
        self.position = 0

    def next(self) -> float:
        """One uniform."""
        if self.position >= self.block:
            self.refill()
        value = self.buffer.item(self.position)
        self.position += 1
        return value

    def pair(self) -> tuple[float, float]:
        """Two uniforms (the block size is even, so a pair never straddles two blocks)."""
        position = self.position
        if position >= self.block:
            self.refill()
            position = 0
        self.position = position + 2
        return self.buffer.item(position), self.buffer.item(position + 1)

    def lookahead(self, count: int) -> np.ndarray:
        """The stream as one array: read from ``position``, it holds at least ``count`` uniforms.

        Index ``position`` of the result is the next uniform; further blocks are drawn (each
        as :meth:`refill` draws it) until ``count`` lie ahead. Call :meth:`settle` with the
        position reached before using the stream in any other way.
        """
        block = self.block
        drawn = self.buffer.size == block
        blocks = -(-(self.position + max(count, 0)) // block)  # ceil
        window = np.empty(max(blocks, 1) * block)
        if drawn:
            window[:block] = self.buffer
        states = [self._block_state]
        for index in range(1, blocks):
            states.append(generator_state(self.rng))
            self.rng.random(out=window[index * block : (index + 1) * block])
        states.append(generator_state(self.rng) if blocks > 1 else {})
        self._ahead = (window, states)
        return window

    def settle(self, position: int) -> None:
        """Go on from ``position`` in the last :meth:`lookahead`'s array (see the module)."""
        if self._ahead is None:
            raise RuntimeError("settle() needs a lookahead() first")
        window, states = self._ahead
        self._ahead = None
        block, last = self.block, len(states) - 2
        index = min(max(position - 1, 0) // block, last)  # the block the last uniform read is in
        if index > 0 or self.buffer.size == block:
            self.buffer = window[index * block : (index + 1) * block].copy()
        self._block_state = states[index]
        self.position = position - index * block
        if index < last:  # un-draw the blocks past it: the generator stands at its end
            self.rng.bit_generator.state = states[index + 1]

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
