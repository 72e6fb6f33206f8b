import pytest
import torch

from dcbf_zoo.barriers import BarrierConfig, DenseContactBarrier


def tiny() -> DenseContactBarrier:
    torch.manual_seed(0)
    return DenseContactBarrier(BarrierConfig(history=5, lstm_hidden=8, robot_hidden=(8,), head_hidden=(8,)))


def test_the_two_halves_agree_with_the_whole():
    barrier = tiny()
    history, robots = torch.randn(3, 5, 4), torch.randn(3, 7, 2)
    enc = barrier.encode(history)
    many = barrier.score(enc, robots)
    assert many.shape == (3, 7)
    for c in range(7):
        torch.testing.assert_close(many[:, c], barrier(robots[:, c], history))


def test_normalisation_is_a_buffer_fitted_from_data_and_saved_with_the_weights():
    barrier = tiny()
    history = torch.randn(100, 5, 4) * torch.tensor([0.1, 0.2, 0.01, 0.05]) + torch.tensor([0.0, 0.0, 0.1, 0.02])
    robot = torch.randn(100, 2) * 0.3
    barrier.fit_normalisation(history, robot)
    torch.testing.assert_close(barrier.object_mean, history.reshape(-1, 4).mean(0), atol=1e-5, rtol=0)
    state = barrier.state_dict()
    assert {"object_mean", "object_std", "robot_mean", "robot_std"} <= set(state)
    assert all(name not in dict(barrier.named_parameters()) for name in ("object_mean", "robot_std"))


@pytest.mark.parametrize(
    "field, value, fragment",
    [("history", 0, "history=0"), ("lstm_hidden", -1, "lstm_hidden=-1"), ("head_hidden", (), "head_hidden=()"),
     ("object_features", ("x", "y"), "object_features=('x', 'y')")],
)
def test_config_names_the_bad_field(field, value, fragment):
    with pytest.raises(ValueError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        BarrierConfig(**{field: value})


def test_config_round_trip():
    cfg = BarrierConfig(history=7, robot_hidden=(16, 8))
    assert BarrierConfig.from_dict(cfg.to_dict()) == cfg
