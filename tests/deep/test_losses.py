import pytest

torch = pytest.importorskip("torch")

from rlcore.deep.losses import (  # noqa: E402
    LOSSES,
    huber,
    mean_loss_and_gradient,
    squared_error,
    td_targets,
)


def test_squared_error_is_exactly_the_chapters_definition_36():
    q = torch.tensor([1.0, -2.0, 0.5, 3.0])
    y = torch.tensor([0.0, 2.0, 0.5, 1.0])
    # (1/n) sum (y - Q)^2 = (1 + 16 + 0 + 4) / 4
    assert squared_error(q, y).item() == 21.0 / 4.0


def test_huber_is_quadratic_inside_one_and_linear_outside():
    q = torch.tensor([0.0, 0.0])
    y = torch.tensor([0.5, 3.0])
    assert huber(q, y).item() == pytest.approx((0.5 * 0.25 + (3.0 - 0.5)) / 2)


def test_targets_do_not_bootstrap_past_termination():
    rewards = torch.tensor([1.0, 1.0])
    terminated = torch.tensor([0.0, 1.0])
    next_values = torch.tensor([10.0, 10.0])
    assert td_targets(rewards, terminated, next_values, 0.9).tolist() == pytest.approx([10.0, 1.0])


def test_loss_table():
    assert set(LOSSES) == {"squared", "huber"}


def test_the_torch_free_config_names_match_the_tables():
    from rlcore.deep.config import ARCHITECTURES, LOSS_NAMES
    from rlcore.deep.networks import NETWORKS

    assert tuple(NETWORKS) == ARCHITECTURES
    assert tuple(LOSSES) == LOSS_NAMES


def test_the_config_module_imports_without_torch():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'torch' or name.startswith('torch.'):\n"
        "            raise ImportError('blocked')\n"
        "sys.meta_path.insert(0, Block())\n"
        "from rlcore.deep.config import DQNConfig, FittedQConfig\n"
        "print(DQNConfig().architecture, FittedQConfig().points_per_iteration)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["shared", "1000"]


@pytest.mark.parametrize("name", ["squared", "huber"])
def test_mean_loss_and_gradient_are_autograds_row_by_row(name):
    generator = torch.Generator().manual_seed(3)
    q = torch.randn(4, 12, generator=generator) * 3  # Huber's both branches
    targets = torch.randn(4, 12, generator=generator) * 3
    losses, gradient = mean_loss_and_gradient(name, q, targets)
    for k in range(4):
        row = q[k].clone().requires_grad_(True)
        loss = LOSSES[name](row, targets[k])
        loss.backward()
        assert torch.equal(losses[k], loss.detach())
        assert torch.equal(gradient[k], row.grad)


def test_mean_loss_and_gradient_refuses_an_unknown_loss():
    with pytest.raises(ValueError, match="'absolute'"):
        mean_loss_and_gradient("absolute", torch.zeros(1, 2), torch.zeros(1, 2))
