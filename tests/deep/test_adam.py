"""Adam's subnormal moments set to zero: the parameters are those of torch's Adam unchanged."""

import copy

import gymnasium as gym
import pytest

torch = pytest.importorskip("torch")

import rlcore.deep.adam as adam  # noqa: E402
from rlcore.deep import DQN  # noqa: E402

TINY = torch.finfo(torch.float32).tiny


def subnormal_count(optimizer):
    return sum(
        int(((moment != 0) & (moment.abs() < TINY)).sum())
        for state in optimizer.state.values()
        for moment in (state["exp_avg"], state["exp_avg_sq"])
    )


def test_flush_zeroes_exactly_the_subnormal_moments():
    parameter = torch.nn.Parameter(torch.zeros(5))
    optimizer = torch.optim.Adam([parameter])
    parameter.grad = torch.ones(5)
    optimizer.step()
    state = optimizer.state[parameter]
    values = [1e-39, -1e-40, TINY, -TINY, float("nan")]
    state["exp_avg"].copy_(torch.tensor(values))
    state["exp_avg_sq"][0] = 5e-45  # the smallest subnormal
    adam.flush_subnormal_moments(optimizer)
    kept = state["exp_avg"].tolist()
    assert kept[:4] == [0.0, 0.0, TINY, -TINY]  # the smallest normal floats stay
    assert kept[4] != kept[4]  # NaN stays NaN, for the finite-value checks to see
    assert state["exp_avg_sq"][0].item() == 0.0
    assert state["exp_avg_sq"][1:].tolist() == pytest.approx([0.001] * 4)


def test_flush_sees_moments_that_replace_earlier_ones():
    parameter = torch.nn.Parameter(torch.zeros(3))
    optimizer = torch.optim.Adam([parameter])
    parameter.grad = torch.ones(3)
    optimizer.step()
    adam.flush_subnormal_moments(optimizer)  # builds and keeps the views
    optimizer.load_state_dict(optimizer.state_dict())  # new moment tensors
    optimizer.state[parameter]["exp_avg"][1] = 1e-40
    adam.flush_subnormal_moments(optimizer)
    assert optimizer.state[parameter]["exp_avg"][1].item() == 0.0


def test_a_dqn_run_that_flushes_ends_with_the_weights_of_one_that_does_not(monkeypatch):
    # A large step size kills ReLU units; their first moments sink through the subnormals.
    settings = {"net_arch": (32,), "learning_rate": 1e-2, "learning_starts": 100,
                "train_freq": 1, "gradient_steps": 1, "batch_size": 32, "buffer_size": 2000,
                "horizon": 1500}  # fmt: skip
    flushed = []
    flush = adam._flush  # what KeptAdam's steps and flush_subnormal_moments call

    def counting(arrays):
        flushed.append(sum(int(((a != 0) & (abs(a) < TINY)).sum()) for a in arrays))
        flush(arrays)

    monkeypatch.setattr(adam, "_flush", counting)
    flushing = DQN(gym.make("CartPole-v1"), seed=0, **settings).learn(1500)
    monkeypatch.setattr(adam, "_flush", lambda arrays: None)
    plain = DQN(gym.make("CartPole-v1"), seed=0, **settings).learn(1500)
    assert sum(flushed) > 0
    assert subnormal_count(flushing.optimizer) == 0
    assert subnormal_count(plain.optimizer) > 0
    for ours, theirs in zip(flushing.q_network.parameters(), plain.q_network.parameters(),
                            strict=True):  # fmt: skip
        assert torch.equal(ours, theirs)
    assert flushing.episode_returns == plain.episode_returns


def twin_optimizers(shapes):
    """Equal parameters under torch's fused Adam and under KeptAdam (around another one)."""
    twins = [[torch.nn.Parameter(torch.randn(s)) for s in shapes] for _ in range(2)]
    for a, b in zip(*twins, strict=True):
        b.data.copy_(a.data)
    plain = torch.optim.Adam(twins[0], lr=1e-2, fused=True)
    kept_optimizer = torch.optim.Adam(twins[1], lr=1e-2, fused=True)
    return twins, plain, kept_optimizer, adam.KeptAdam(kept_optimizer)


def assert_same_steps(twins, plain, kept_optimizer):
    for a, b in zip(*twins, strict=True):
        assert torch.equal(a, b)
        for name in ("exp_avg", "exp_avg_sq", "step"):
            assert torch.equal(plain.state[a][name], kept_optimizer.state[b][name])


def test_kept_adam_steps_as_optimizer_step_then_flushes():
    torch.manual_seed(0)
    shapes = [(3, 5), (1, 7), (16,)]
    twins, plain, kept_optimizer, kept = twin_optimizers(shapes)
    for step in range(30):
        if step == 10:  # a schedule's new step size is read at every step
            plain.param_groups[0]["lr"] = kept_optimizer.param_groups[0]["lr"] = 3e-3
        gradients = [torch.randn(s) * (step % 3) for s in shapes]  # zeros every third step
        for a, b, g in zip(*twins, gradients, strict=True):
            a.grad, b.grad = g.clone(), g.clone()
        plain.step()
        adam.flush_subnormal_moments(plain)
        kept.step()
    assert_same_steps(twins, plain, kept_optimizer)
    kept_optimizer.state[twins[1][0]]["exp_avg"][0, 0] = 1e-40
    for b in twins[1]:
        b.grad.zero_()
    kept.step()  # 0.9 x 1e-40 is subnormal
    assert kept_optimizer.state[twins[1][0]]["exp_avg"][0, 0].item() == 0.0


def test_kept_adam_sees_replaced_state_and_missing_gradients():
    torch.manual_seed(1)
    shapes = [(4, 3), (4,)]
    twins, plain, kept_optimizer, kept = twin_optimizers(shapes)
    saved = None
    for step in range(12):
        gradients = [torch.randn(s) for s in shapes]
        for a, b, g in zip(*twins, gradients, strict=True):
            a.grad, b.grad = g.clone(), g.clone()
        if step in (5, 6):  # a parameter without a gradient: its moments and count stay
            twins[0][1].grad = twins[1][1].grad = None
        if step == 3:  # (state_dict() holds the live tensors)
            saved = copy.deepcopy(kept_optimizer.state_dict())
        if step == 8:  # reloaded: new state tensors, which the kept ones must not shadow
            plain.load_state_dict(copy.deepcopy(saved))
            kept_optimizer.load_state_dict(copy.deepcopy(saved))
        plain.step()
        adam.flush_subnormal_moments(plain)
        kept.step()
    assert_same_steps(twins, plain, kept_optimizer)
    # the bias's count: 3 steps before the save, then steps 8 to 11
    assert kept_optimizer.state[twins[1][1]]["step"].item() == 3 + 4


@pytest.mark.parametrize("max_norm", [0.5, 1e3])
def test_clip_grad_norm_gives_torchs_floats(max_norm):
    torch.manual_seed(2)
    shapes = [(128, 4), (128,), (128, 128), (128,), (2, 128), (2,)]
    for trial in range(5):
        ours = [torch.nn.Parameter(torch.zeros(s)) for s in shapes]
        theirs = [torch.nn.Parameter(torch.zeros(s)) for s in shapes]
        for a, b in zip(ours, theirs, strict=True):
            a.grad = torch.randn(a.shape) * 10.0 ** (trial - 2)
            b.grad = a.grad.clone()
        ours[1].grad = theirs[1].grad = None  # left out, as torch leaves it out
        adam.clip_grad_norm(ours, max_norm)
        torch.nn.utils.clip_grad_norm_(theirs, max_norm, foreach=True)
        for a, b in zip(ours, theirs, strict=True):
            assert (a.grad is None and b.grad is None) or torch.equal(a.grad, b.grad)


def test_kept_adam_refuses_what_it_does_not_step():
    parameter = torch.nn.Parameter(torch.zeros(2))
    with pytest.raises(ValueError, match="fused Adam"):
        adam.KeptAdam(torch.optim.Adam([parameter]))
    with pytest.raises(ValueError, match="fused Adam"):
        adam.KeptAdam(torch.optim.Adam([parameter], fused=True, weight_decay=0.1))
