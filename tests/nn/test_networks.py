import numpy as np
import pytest
import torch
from gymnasium import spaces
from torch import nn

from apprentice import load_policy
from apprentice.errors import UserError
from apprentice.nn import TorchPolicy
from apprentice.nn.networks import (
    NATURE_CONV,
    SMALL_CONV,
    build_network,
    cnn,
    default_architecture,
    image_layout,
    mlp,
)


def image(shape):
    return spaces.Box(0, 255, shape, np.uint8)


@pytest.mark.parametrize(
    ("space", "layout"),
    [
        (image((3, 64, 64)), "chw"),
        (image((64, 64, 3)), "hwc"),
        (image((96, 96, 12)), "hwc"),
        (image((1, 84, 84)), "chw"),
        (image((4, 8, 8)), "chw"),
        (spaces.Box(-1, 1, (4,), np.float32), None),
        (spaces.Box(-1, 1, (3, 4), np.float32), None),
        (spaces.Discrete(5), None),
        (spaces.MultiDiscrete([2, 3, 4]), None),
    ],
)
def test_image_layout(space, layout):
    assert image_layout(space) == layout


def test_mlp_shapes_and_activation():
    net = mlp(5, 3, (8, 7), "relu")
    assert net(torch.zeros(4, 5)).shape == (4, 3)
    linears = [m for m in net if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(5, 8), (8, 7), (7, 3)]
    assert sum(isinstance(m, nn.ReLU) for m in net) == 2
    assert isinstance(mlp(2, 1, ())[0], nn.Linear)  # no hidden layers: one linear map
    with pytest.raises(UserError, match="activation: 'gelu'"):
        mlp(2, 1, (4,), "gelu")


def test_default_architecture_picks_the_conv_stack_by_image_size():
    assert default_architecture(spaces.Box(-1, 1, (4,)))["network"] == "mlp"
    assert default_architecture(image((3, 64, 64)))["conv"] == [list(c) for c in NATURE_CONV]
    assert default_architecture(image((84, 84, 4)))["conv"] == [list(c) for c in NATURE_CONV]
    assert default_architecture(image((10, 10, 3)))["conv"] == [list(c) for c in SMALL_CONV]
    assert default_architecture(image((3, 20, 20)))["conv"] == [list(c) for c in SMALL_CONV]


@pytest.mark.parametrize("shape", [(3, 64, 64), (64, 64, 3), (96, 96, 12)])
def test_cnn_sees_channel_first_input(shape):
    space = image(shape)
    net = build_network(space, 6, default_architecture(space))
    channels = shape[0] if image_layout(space) == "chw" else shape[-1]
    first = next(m for m in net.modules() if isinstance(m, nn.Conv2d))
    assert first.in_channels == channels
    side = shape[1]
    assert net(torch.zeros(2, channels, side, side)).shape == (2, 6)


def test_network_errors():
    with pytest.raises(UserError, match="too small"):
        cnn((3, 6, 6), 2, NATURE_CONV)
    with pytest.raises(UserError, match="needs image observations"):
        build_network(spaces.Box(-1, 1, (4,)), 2, {"network": "cnn"})
    with pytest.raises(UserError, match="unknown network 'rnn'"):
        build_network(spaces.Box(-1, 1, (4,)), 2, {"network": "rnn"})
    with pytest.raises(UserError, match="Dict observation spaces are not supported"):
        build_network(spaces.Dict({"a": spaces.Discrete(2)}), 2, {"network": "mlp"})


@pytest.mark.parametrize("shape", [(12, 12, 3), (3, 12, 12), (40, 40, 1)])
@pytest.mark.parametrize("actions", [spaces.Discrete(3), spaces.Box(-1, 1, (2,), np.float32)])
def test_torch_policy_on_uint8_images(tmp_path, shape, actions):
    space = image(shape)
    policy = TorchPolicy(space, actions, seed=0)
    assert policy.architecture["network"] == "cnn"
    assert any(isinstance(m, nn.Conv2d) for m in policy.module.modules())
    obs = np.random.default_rng(0).integers(0, 256, (5, *shape), dtype=np.uint8)
    # uint8 pixels are scaled to [0, 1] and the network sees channel-first images
    encoded = policy.encode(obs)
    chw = shape if image_layout(space) == "chw" else (shape[2], shape[0], shape[1])
    assert encoded.shape == (5, *chw) and encoded.dtype == torch.float32
    assert encoded.min() >= 0.0 and encoded.max() <= 1.0
    if image_layout(space) == "hwc":
        torch.testing.assert_close(
            encoded[1, :, 2, 3], torch.from_numpy(obs[1, 2, 3] / 255.0).float()
        )
    sampled = policy.act(obs)
    assert all(actions.contains(a) for a in sampled)
    loaded = load_policy(policy.save(tmp_path / "p"))
    assert isinstance(loaded, TorchPolicy) and loaded.architecture == policy.architecture
    np.testing.assert_array_equal(
        policy.act(obs, deterministic=True), loaded.act(obs, deterministic=True)
    )
    policy.seed(4)
    loaded.seed(4)
    np.testing.assert_array_equal(policy.act(obs), loaded.act(obs))


def test_too_small_images_give_a_clear_error():
    with pytest.raises(UserError, match=r"shape \(3, 2, 2\) \(HWC\) are too small"):
        TorchPolicy(image((3, 2, 2)), spaces.Discrete(2))
    with pytest.raises(UserError, match=r"shape \(1, 2, 2\) \(CHW\) are too small"):
        TorchPolicy(image((1, 2, 2)), spaces.Discrete(2))
    with pytest.raises(UserError, match="too small"):
        TorchPolicy(image((4, 4, 3)), spaces.Discrete(2))  # HWC: 4x4 with two 3x3 convs
    with pytest.raises(UserError, match="normalize_obs applies to vector"):
        TorchPolicy(image((12, 12, 3)), spaces.Discrete(2), normalize_obs=True)


def test_small_cnn_is_seed_004s_network() -> None:
    from apprentice.nn.networks import small_cnn

    net = small_cnn((3, 40, 80), 2)
    convs = [m for m in net if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size) for c in convs] == [
        (16, (5, 5)),
        (32, (5, 5)),
        (64, (5, 5)),
    ]
    assert sum(isinstance(m, torch.nn.BatchNorm2d) for m in net) == 3
    assert sum(isinstance(m, torch.nn.LeakyReLU) for m in net) == 3
    assert sum(isinstance(m, torch.nn.MaxPool2d) for m in net) == 3
    assert net[-1].in_features == 12800  # 64 x 10 x 20: the seed's figure
    assert net(torch.zeros(4, 3, 40, 80)).shape == (4, 2)
    assert small_cnn((1, 40, 80), 2)(torch.zeros(2, 1, 40, 80)).shape == (2, 2)  # binary input


def test_pilotnet_layers_and_its_minimum_size() -> None:
    from apprentice.nn.networks import Rescale, pilotnet

    net = pilotnet((3, 66, 200), 1)
    assert isinstance(net[0], Rescale)
    convs = [m for m in net if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size[0], c.stride[0]) for c in convs] == [
        (24, 5, 2),
        (36, 5, 2),
        (48, 5, 2),
        (64, 3, 1),
        (64, 3, 1),
    ]
    head = [m for m in net[-1] if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in head] == [
        (1152, 100),
        (100, 50),
        (50, 10),
        (10, 1),
    ]
    assert net(torch.rand(2, 3, 66, 200)).shape == (2, 1)
    with pytest.raises(UserError, match="at least 61x61"):
        pilotnet((3, 40, 80), 1)


def test_named_architecture_checks_the_observation_space() -> None:
    from apprentice.nn.networks import named_architecture

    image = spaces.Box(0, 255, (66, 200, 3), np.uint8)
    vector = spaces.Box(-1, 1, (4,), np.float32)
    assert named_architecture(image, "pilotnet") == {"network": "pilotnet"}
    assert named_architecture(vector, "auto")["network"] == "mlp"
    assert named_architecture(image, "auto")["network"] == "cnn"
    with pytest.raises(UserError, match="needs image observations"):
        named_architecture(vector, "small-cnn")
    with pytest.raises(UserError, match="not one of"):
        named_architecture(vector, "resnet")


def test_binary_uint8_images_are_read_as_zero_and_one() -> None:
    from apprentice.nn.torch_policy import ObservationEncoder

    mask = spaces.Box(0, 1, (4, 4, 1), np.uint8)
    frame = spaces.Box(0, 255, (4, 4, 1), np.uint8)
    x = np.ones((1, 4, 4, 1), np.uint8)
    assert ObservationEncoder(mask)(x, None).max().item() == 1.0
    assert ObservationEncoder(frame)(x, None).max().item() == pytest.approx(1 / 255)
