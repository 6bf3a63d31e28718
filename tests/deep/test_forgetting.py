import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from rlcore.deep.forgetting import PhasedEnv, forgetting_experiment, true_q_values  # noqa: E402


def test_phased_env_visits_one_half_per_phase():
    env = PhasedEnv()
    left = [env.reset(seed=i)[0][0] for i in range(20)]
    env.phase = 1
    right = [env.reset(seed=i)[0][0] for i in range(20)]
    assert max(left) <= 0.0 <= min(right)
    observation, reward, terminated, truncated, _ = env.step(1)
    assert terminated and not truncated
    assert reward == pytest.approx(true_q_values(observation.astype(float))[0, 1], abs=1e-6)


def test_online_training_forgets_and_replay_cures_it():
    rows = {row.setting: row for row in forgetting_experiment(800, seed=0)}
    online, replay, small = rows["online"], rows["replay"], rows["small window"]
    assert online.error_after_phase_1 > 3 * online.error_after_phase_0  # forgotten
    assert replay.error_after_phase_1 < online.error_after_phase_1 / 3  # remembered
    assert small.error_after_phase_1 > 2 * replay.error_after_phase_1  # too small a window
    assert replay.policy_after_phase_1 >= online.policy_after_phase_1
    assert np.isfinite([r.error_after_phase_0 for r in rows.values()]).all()
