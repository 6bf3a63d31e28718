"""DQN (when it learns) and BatchedDQN (when built) ask glibc to keep freed heap, once."""

from __future__ import annotations

import gymnasium as gym
import pytest

pytest.importorskip("torch")

from rlcore.deep import DQN, BatchedDQN, heap


def test_dqn_and_batcheddqn_ask_once_when_they_learn(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[int, int]] = []

    class Libc:
        def mallopt(self, option: int, value: int) -> int:
            calls.append((option, value))
            return 1

    monkeypatch.setattr(heap.ctypes, "CDLL", lambda name: Libc())
    monkeypatch.setattr(heap.sys, "platform", "linux")
    monkeypatch.setattr(heap, "_asked", False)
    agent = DQN(gym.make("CartPole-v1"), net_arch=(4,), buffer_size=50)
    assert calls == []  # building one asks nothing (a learner loaded only to predict)
    agent.learn(5)
    assert calls == [(-2, heap.TOP_PAD)]  # M_TOP_PAD, 64 MiB
    agent.learn(5)
    monkeypatch.setattr(heap, "_asked", False)
    BatchedDQN("CartPole-v1", [0, 1], net_arch=(4,), buffer_size=50)
    assert calls == [(-2, heap.TOP_PAD)] * 2 and heap.TOP_PAD == 64 * 2**20
