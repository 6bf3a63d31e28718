import numpy as np
import pytest

from rlcore.tabular import expected_sarsa_update, q_learning_update, sarsa_update, td_update


def table() -> np.ndarray:
    q = np.zeros((3, 2))
    q[1] = [3.0, 5.0]
    return q


def test_q_learning_step_by_hand() -> None:
    q = table()
    # target = 1 + 0.9 * max(3, 5) = 5.5; Q = 0.5 * 0 + 0.5 * 5.5 = 2.75
    td_error = q_learning_update(q, 0, 1, 1.0, 1, False, 0.5, 0.9)
    assert td_error == 5.5
    assert q[0, 1] == 2.75
    assert q[0, 0] == 0.0 and q[1].tolist() == [3.0, 5.0]


def test_q_learning_from_a_nonzero_value() -> None:
    q = table()
    q[0, 1] = 2.0
    # target 5.5; (1 - 0.25) * 2 + 0.25 * 5.5 = 1.5 + 1.375 = 2.875; td error 3.5
    assert q_learning_update(q, 0, 1, 1.0, 1, False, 0.25, 0.9) == 3.5
    assert q[0, 1] == 2.875


def test_terminal_step_does_not_bootstrap() -> None:
    q = table()
    td_error = q_learning_update(q, 0, 0, 2.0, 1, True, 0.5, 0.9)
    assert td_error == 2.0  # target is the reward alone
    assert q[0, 0] == 1.0


def test_truncated_step_bootstraps() -> None:
    q = table()  # truncation is passed as terminated=False
    q_learning_update(q, 0, 0, 0.0, 1, False, 1.0, 0.5)
    assert q[0, 0] == 2.5


def test_alpha_one_gives_exactly_the_target() -> None:
    q = np.array([[0.1, 0.0], [0.7, 0.3]])
    q_learning_update(q, 0, 0, 0.3, 1, False, 1.0, 0.9)
    assert q[0, 0] == 0.3 + 0.9 * 0.7


def test_sarsa_uses_the_next_action() -> None:
    q = table()
    assert sarsa_update(q, 0, 1, 1.0, 1, 0, False, 0.5, 0.9) == pytest.approx(1.0 + 0.9 * 3.0)
    assert q[0, 1] == 0.5 * (1.0 + 0.9 * 3.0)


def test_expected_sarsa_uses_the_expectation() -> None:
    q = table()
    # E[Q(s', .)] = 0.25 * 3 + 0.75 * 5 = 4.5; target 1 + 0.9 * 4.5 = 5.05
    td_error = expected_sarsa_update(q, 0, 1, 1.0, 1, np.array([0.25, 0.75]), False, 1.0, 0.9)
    assert td_error == pytest.approx(5.05)
    assert q[0, 1] == 1.0 + 0.9 * 4.5


def test_td_update_is_the_common_formula() -> None:
    q = np.zeros((1, 1))
    assert td_update(q, 0, 0, 1.0, 10.0, False, 0.1, 0.5) == 6.0
    assert q[0, 0] == pytest.approx(0.6)
