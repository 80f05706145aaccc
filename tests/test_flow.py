import pytest
import torch

from deco.flow import euler_sample, flow_loss, get_schedule, interpolate, sample_time, velocity_target


@pytest.mark.parametrize(
    "chunk, expected",
    [
        (16, [1, 0.8636, 0.7037, 0.5135, 0.2836, 0]),
        (32, [1, 0.8639, 0.7042, 0.5142, 0.2841, 0]),
    ],
)
def test_shifted_schedule_matches_reference(chunk, expected):
    ts = get_schedule(5, chunk)
    assert torch.allclose(ts, torch.tensor(expected, dtype=torch.float32), atol=6e-5)
    assert ts[0] == 1 and ts[-1] == 0


def test_uniform_schedule():
    assert torch.allclose(get_schedule(5, 32, shift=False), torch.tensor([1, 0.8, 0.6, 0.4, 0.2, 0.0]))


def test_euler_is_exact_on_constant_velocity():
    g = torch.Generator().manual_seed(0)
    noise = torch.randn(3, 8, 4, generator=g)
    c = torch.randn(1, 8, 4, generator=g)
    out = euler_sample(lambda x, t: c.expand_as(x), noise, get_schedule(7, 32))
    # integrating v = c from t=1 to t=0 gives x_0 = x_1 - c
    assert torch.allclose(out, noise - c, atol=1e-6)


def test_interpolation_and_target_define_a_straight_path():
    a, noise = torch.randn(2, 8, 3), torch.randn(2, 8, 3)
    t = torch.tensor([0.0, 1.0])
    x = interpolate(a, noise, t)
    assert torch.equal(x[0], a[0]) and torch.equal(x[1], noise[1])
    t = torch.tensor([0.3, 0.7])
    dt = 1e-3
    fd = (interpolate(a, noise, t + dt) - interpolate(a, noise, t)) / dt
    assert torch.allclose(fd, velocity_target(a, noise), atol=1e-2)


def test_flow_loss_ignores_padded_steps():
    v, target = torch.randn(2, 6, 3), torch.randn(2, 6, 3)
    pad = torch.zeros(2, 6, dtype=torch.bool)
    pad[1, 4:] = True
    masked = flow_loss(v, target, pad)
    se = (v - target).pow(2)
    expected = (se[0].mean() + se[1, :4].mean()) / 2  # per sample over its real steps, then batch
    assert torch.allclose(masked, expected)
    v2 = v.clone()
    v2[1, 4:] += 100.0  # whatever the network says on padded steps does not count
    assert torch.allclose(flow_loss(v2, target, pad), masked)


def test_flow_loss_of_a_batch_is_the_mean_over_equal_splits():
    v, target = torch.randn(4, 6, 3), torch.randn(4, 6, 3)
    pad = torch.rand(4, 6) < 0.4
    halves = (flow_loss(v[:2], target[:2], pad[:2]) + flow_loss(v[2:], target[2:], pad[2:])) / 2
    assert torch.allclose(flow_loss(v, target, pad), halves)


def test_logit_normal_time_statistics():
    g = torch.Generator().manual_seed(0)
    t = sample_time(200_000, generator=g)
    assert t.min() > 0 and t.max() < 1
    assert abs(t.mean().item() - 0.5) < 0.005 and abs(t.std().item() - 0.208) < 0.005
    with pytest.raises(ValueError, match="unknown time distribution"):
        sample_time(2, dist="beta")
