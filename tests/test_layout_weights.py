"""The shipped layout weights: they load as the contract says and segment unseen synthetic rooms."""

from __future__ import annotations

import numpy as np
import torch

from recordings.frame import labels_from_heatmaps
from recordings.synth.training import training_scene
from stages.layout.stage import DEFAULT_WEIGHTS, LayoutModel

ABLATION = DEFAULT_WEIGHTS.with_name("layout_single.pt")
NO_TOPOLOGY = DEFAULT_WEIGHTS.with_name("layout_two_stage_notopo.pt")
V1 = DEFAULT_WEIGHTS.with_name("layout_two_stage_v1.pt")  # session 6's shipped net: the scale-free inputs
SHORTER = DEFAULT_WEIGHTS.with_name("layout_two_stage_6k.pt")  # session 7's shipped net: the same recipe, 6000 steps
MORE_DATA = DEFAULT_WEIGHTS.with_name("layout_two_stage_20k.pt")  # session 18: 20000 steps on 3072 scenes, not the default
FLIPPED = DEFAULT_WEIGHTS.with_name("layout_two_stage_flip.pt")  # session 19: the recipe with --flip 0.5, not the default


def test_shipped_weights_are_small_and_plain():
    for path in (DEFAULT_WEIGHTS, ABLATION, NO_TOPOLOGY, V1, SHORTER, MORE_DATA, FLIPPED):
        assert path.stat().st_size <= 5 * 1024 * 1024
        blob = torch.load(path, weights_only=True)  # plain values and tensors only
        assert blob["format"] == "mirage-layout-v1"
        assert blob["config"]["architecture"] in ("two_stage", "single")
        assert blob["info"]["steps"] > 0


def iou(predicted: np.ndarray, truth: np.ndarray, label: int, where: np.ndarray) -> float:
    p, t = (predicted == label) & where, (truth == label) & where
    return float((p & t).sum() / max((p | t).sum(), 1))


def test_shipped_two_stage_segments_unseen_rooms():
    model = LayoutModel.load()
    assert model.net_config.architecture == "two_stage"
    assert model.net_config.features == "v2" and model.net_config.in_channels == 7
    walls, floors = [], []
    for k in range(3):
        # seed 12345 is not the training shards' (7): rooms the net has not seen
        depth, truth, _, scene, _ = training_scene(np.random.default_rng([12345, k]))
        intrinsics = scene.calib.depth  # the scene's own (per-household) depth camera
        predicted = labels_from_heatmaps(model.predict(depth[None], intrinsics)[0])
        valid = depth > 0
        walls.append(iou(predicted, truth, 1, valid))
        if (truth[valid] == 2).mean() > 0.02:
            floors.append(iou(predicted, truth, 2, valid))
    assert np.mean(walls) > 0.75, walls
    assert floors and np.mean(floors) > 0.75, floors


def test_weights_without_a_feature_set_load_as_v1_with_the_same_outputs(tmp_path):
    from stages.layout.model import NetConfig, build_net
    from stages.layout.stage import save_weights

    blob = torch.load(V1, weights_only=True)
    assert "features" not in blob["config"]  # written before the field existed
    old = LayoutModel.load(V1)
    assert old.net_config.features == "v1" and old.net_config.in_channels == 6
    assert old.net.floor_ceiling.encoders[0][0][0].in_channels == 6
    # The same weights saved with the field spelled out give the same heat maps, bit for bit.
    explicit = tmp_path / "v1.pt"
    net = build_net(NetConfig.from_dict(blob["config"]))
    net.load_state_dict(blob["state_dict"])
    save_weights(explicit, net, NetConfig.for_features("v1", architecture="two_stage",
                                                       widths=tuple(blob["config"]["widths"])), blob["info"])
    assert torch.load(explicit, weights_only=True)["config"]["features"] == "v1"
    depth, _, _, scene, _ = training_scene(np.random.default_rng([12345, 0]))
    a = LayoutModel.load(V1).predict(depth[None], scene.calib.depth)
    b = LayoutModel.load(explicit).predict(depth[None], scene.calib.depth)
    assert np.array_equal(a, b)
