"""Layout nets and loss: shapes, the two-stage wiring, inference fusion, weights on disk."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from stages.layout.loss import FixedFeatureNet, LayoutLoss, LossWeights, topology_loss
from stages.layout.model import NetConfig, UNet, build_net, fuse_for_inference
from stages.layout.stage import LayoutModel, save_weights

SMALL = (4, 8, 8, 8)


def test_unet_keeps_any_size():
    net = UNet(6, 3, SMALL).eval()
    for height, width in [(106, 128), (114, 152), (33, 47)]:
        assert net(torch.zeros(2, 6, height, width)).shape == (2, 3, height, width)


def test_two_stage_wall_depends_on_the_floor_ceiling_stage():
    torch.manual_seed(0)
    net = build_net(NetConfig("two_stage", 6, SMALL)).eval()
    x = torch.randn(1, 6, 48, 64)
    before = net(x)
    with torch.no_grad():
        net.floor_ceiling.head_fine.weight.add_(1.0)  # change only stage one's output
    after = net(x)
    assert not torch.allclose(before[:, 0], after[:, 0])  # wall (stage two) sees it
    assert not torch.allclose(before[:, 1:], after[:, 1:])
    # stage two is not trained through stage one
    net.train()
    net(x)[:, 0].sum().backward()
    grad = net.floor_ceiling.head_fine.weight.grad
    assert grad is None or not grad.any()
    assert net.wall.head_fine.weight.grad is not None


def test_single_net_gives_three_maps():
    net = build_net(NetConfig("single", 6, SMALL)).eval()
    assert net(torch.zeros(1, 6, 32, 32)).shape == (1, 3, 32, 32)
    with pytest.raises(ValueError, match="unknown layout architecture"):
        build_net(NetConfig("three_stage", 6, SMALL))  # type: ignore[arg-type]


def test_fusion_keeps_the_outputs():
    torch.manual_seed(1)
    net = build_net(NetConfig("two_stage", 6, SMALL))
    net.train()
    for _ in range(3):  # give the BatchNorms non-trivial statistics
        net(torch.randn(4, 6, 32, 48) * 3 + 1)
    net.eval()
    x = torch.randn(2, 6, 32, 48)
    expected = net(x)
    fused = fuse_for_inference(copy.deepcopy(net))
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fused.modules())
    torch.testing.assert_close(fused(x), expected, atol=1e-4, rtol=1e-4)


def test_weights_round_trip_with_weights_only(tmp_path):
    torch.manual_seed(2)
    cfg = NetConfig("single", 6, SMALL)
    net = build_net(cfg).eval()
    path = tmp_path / "w.pt"
    save_weights(path, net, cfg, {"seed": 2, "note": "test"})
    blob = torch.load(path, weights_only=True)
    assert blob["config"]["architecture"] == "single" and blob["info"]["seed"] == 2
    model = LayoutModel.load(path)
    assert model.net_config == cfg
    depth = np.full((1, 424, 512), 2000, np.uint16)
    heat = model.predict(depth)
    assert heat.shape == (1, 3, 424, 512) and heat.dtype == np.float32


def test_loading_rejects_other_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="layout weights not found"):
        LayoutModel.load(tmp_path / "missing.pt")
    torch.save({"state_dict": {}}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a layout weights file"):
        LayoutModel.load(tmp_path / "other.pt")


def _target(batch: int = 2) -> torch.Tensor:
    target = torch.zeros(batch, 3, 32, 32)
    target[:, 0, :16] = 1  # wall above
    target[:, 1, 20:] = 1  # floor below
    return target


def test_loss_prefers_the_truth():
    loss = LayoutLoss()
    target = _target()
    right, parts_right = loss((target * 2 - 1) * 8, target)
    wrong, _ = loss((target.flip(2) * 2 - 1) * 8, target)
    blank, _ = loss(torch.zeros_like(target), target)
    assert right < blank < wrong
    assert set(parts_right) == {"bce", "dice", "topology", "loss"}
    assert parts_right["topology"] < 1e-3


def test_loss_weights_are_the_issues():
    target = _target()
    logits = torch.randn_like(target)
    total, parts = LayoutLoss()(logits, target)
    assert LossWeights() == LossWeights(0.3, 0.7, 0.1)
    assert float(total) == pytest.approx(0.3 * parts["bce"] + 0.7 * parts["dice"] + 0.1 * parts["topology"], rel=1e-5)
    _, without = LayoutLoss(LossWeights(topology=0.0))(logits, target)
    assert "topology" not in without


def test_topology_term_sees_a_broken_line_more_than_pixel_losses_do():
    # A one-cell gap in a thin wall strip vs. the strip one cell thinner: similar pixel error,
    # but the gap breaks the structure, which the fixed feature net's responses change more for.
    features = FixedFeatureNet()
    truth = torch.zeros(1, 1, 32, 32)
    truth[..., 10:13, :] = 1
    gap = truth.clone()
    gap[..., 10:13, 15:17] = 0  # 6 px wrong
    assert float(topology_loss(features, gap, truth)) > 0
    assert float(topology_loss(features, truth, truth)) == 0


def test_the_fixed_feature_net_is_fixed():
    a, b = FixedFeatureNet(), FixedFeatureNet()
    for wa, wb in zip(a.parameters(), b.parameters()):
        assert torch.equal(wa, wb) and not wa.requires_grad
    assert not torch.equal(next(FixedFeatureNet(seed=1).parameters()), next(a.parameters()))


def test_a_v2_net_takes_seven_channels_and_keeps_its_feature_set(tmp_path):
    cfg = NetConfig.for_features("v2", architecture="two_stage", widths=SMALL)
    assert cfg.features == "v2" and cfg.in_channels == 7
    net = build_net(cfg)
    assert net.floor_ceiling.encoders[0][0][0].in_channels == 7
    assert net.wall.encoders[0][0][0].in_channels == 9  # + stage one's floor and ceiling
    assert net(torch.zeros(1, 7, 32, 32)).shape == (1, 3, 32, 32)
    assert NetConfig.from_dict(cfg.to_dict()) == cfg
    assert NetConfig.from_dict({k: v for k, v in NetConfig("single", 6, SMALL).to_dict().items()
                                if k != "features"}).features == "v1"
    with pytest.raises(ValueError, match="has 7 channels"):
        NetConfig("two_stage", 6, SMALL, features="v2")
    save_weights(tmp_path / "v2.pt", net, cfg, {"steps": 0})
    model = LayoutModel.load(tmp_path / "v2.pt")
    assert model.net_config.features == "v2"
    heat = model.predict(np.full((1, 424, 512), 2000, np.uint16))
    assert heat.shape == (1, 3, 424, 512) and np.all(np.isfinite(heat))
