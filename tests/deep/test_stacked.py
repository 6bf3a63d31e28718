"""StackedMLP: K networks' forward and hand-written backward, float for float autograd's."""

import itertools

import pytest

torch = pytest.importorskip("torch")

from rlcore.deep.stacked import StackedMLP  # noqa: E402


def seed_networks(widths, count):
    networks = []
    for k in range(count):
        torch.manual_seed(k)
        networks.append([torch.nn.Linear(a, b) for a, b in itertools.pairwise(widths)])
    return networks


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("rows", [1, 2, 12, 128])
@pytest.mark.parametrize(
    "widths",
    [(4, 16, 16, 2), (4, 15, 7, 2), (4, 1, 2), (4, 3, 1), (2, 5, 3), (4, 128, 128, 2)],
    ids=str,
)
def test_outputs_and_gradients_are_autograds_for_each_seed(widths, rows):
    # Small products (torch's bmm loops them itself), widths of one (BLAS's matrix-vector
    # routine) and layer sizes off the 16-float blocks all take their own paths.
    count = 3
    networks = seed_networks(widths, count)
    stacked = StackedMLP(networks, trained=True)
    generator = torch.Generator().manual_seed(rows)
    x = torch.randn(count, rows, widths[0], generator=generator)
    grad_output = torch.randn(count, rows, widths[-1], generator=generator)
    output = stacked.train_forward(x).clone()
    stacked.backward(grad_output)
    assert torch.equal(stacked.forward(x), output)
    for k, layers in enumerate(networks):
        modules = []
        for layer in layers:
            modules += [layer, torch.nn.ReLU()]
        alone = torch.nn.Sequential(*modules[:-1])(x[k])
        alone.backward(grad_output[k])
        assert torch.equal(output[k], alone.detach())
        for index, layer in enumerate(layers):
            weight, bias = stacked.slots[2 * index], stacked.slots[2 * index + 1]
            assert torch.equal(weight.seed(k), layer.weight.detach())
            assert torch.equal(weight.leaf_of(k)[0].grad.reshape(-1, *layer.weight.shape)[
                0 if weight.split else k], layer.weight.grad)  # fmt: skip
            assert torch.equal(bias.gradient()[k, 0], layer.bias.grad)


def test_a_slot_is_split_into_seed_tensors_only_off_the_blocks():
    weight_in, bias_in, weight_out, bias_out = StackedMLP(seed_networks((4, 5, 16), 2), True).slots
    assert weight_in.split and bias_in.split  # 20 and 5 floats: not whole 16-float blocks
    assert len(weight_in.leaves) == 2 and weight_in.leaves[0].shape == (1, 5, 4)
    assert not weight_out.split and not bias_out.split  # 80 and 16 floats
    assert weight_out.leaves[0].shape == (2, 16, 5) and bias_out.leaves[0].shape == (2, 1, 16)


def test_the_compiled_passes_give_torchs_floats_on_zeros_of_both_signs_and_nans():
    from rlcore.deep.stacked import _add_bias, _threshold_backward

    special = [-0.0, 0.0, -1.5, 2.5, float("nan"), float("inf"), -float("inf"), 1e-45]
    values = torch.tensor(special * 4).reshape(2, 4, 4)  # (K, rows, C)
    bias = torch.tensor([[[0.0, -0.0, 1.0, -2.5]], [[-0.0, 0.5, 0.0, -0.0]]])
    for relu in (False, True):
        ours = values.clone()
        _add_bias(ours.numpy(), bias.numpy(), relu)
        theirs = values + bias
        if relu:
            theirs = theirs.clamp_min(0.0)
        assert torch.equal(torch.signbit(ours), torch.signbit(theirs))
        assert torch.equal(ours.nan_to_num(7.0), theirs.nan_to_num(7.0))
    grad = torch.tensor([-1.0, 2.0, -3.0, float("nan")] * 8).reshape(2, 4, 4)
    ours = grad.clone()
    _threshold_backward(ours.numpy(), values.numpy())
    theirs = torch.ops.aten.threshold_backward(grad, values, 0.0)
    assert torch.equal(torch.signbit(ours), torch.signbit(theirs))
    assert torch.equal(ours.nan_to_num(7.0), theirs.nan_to_num(7.0))
