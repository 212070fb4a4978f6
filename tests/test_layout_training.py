"""Training of the layout net: augmentation geometry, targets, a reproducible run; box rooms."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from recordings.frame import LABEL_CEILING, LABEL_FLOOR, LABEL_WALL, Intrinsics
from stages.layout.boxroom import Box, Room, render, write_box_room_shards
from stages.layout.features import feature_channels, pool_depth, pooled_features
from stages.layout.training import (
    AugmentConfig,
    Sample,
    TrainConfig,
    _rotation,
    augment,
    flipped,
    flipped_intrinsics,
    prepare,
    soft_targets,
    tilt,
    train_layout,
)

K = Intrinsics.kinect2_depth()
CELLS = Intrinsics(128, 106, K.fx / 4, K.fy / 4, (K.cx + 0.5) / 4 - 0.5, (K.cy + 0.5) / 4 - 0.5)


def wall_sample(z_m: float = 2.0) -> Sample:
    z = np.full((106, 128), z_m, np.float32)
    targets = np.zeros((3, 106, 128), np.float32)
    targets[0] = 1
    return Sample(z, np.ones_like(z), targets)


def test_tilt_identity_is_a_no_op():
    sample = wall_sample()
    out = tilt(sample, np.eye(3), CELLS)
    np.testing.assert_allclose(out.z_m, sample.z_m, atol=1e-5)
    np.testing.assert_allclose(out.targets, sample.targets, atol=1e-5)


def test_tilt_recomputes_depth_of_a_rotated_camera():
    # A frontal wall at 2 m; pitch the camera by 5 degrees: the centre ray now meets the wall at
    # 2 / cos(5 deg) along its own axis.
    pitch = np.deg2rad(5.0)
    out = tilt(wall_sample(2.0), _rotation(pitch, 0.0), CELLS)
    row, col = round(CELLS.cy), round(CELLS.cx)
    centre = out.z_m[row - 1 : row + 2, col - 1 : col + 2]
    # nearest-cell lookup: within the depth change of one cell's angular step
    assert np.median(centre) == pytest.approx(2.0 / np.cos(pitch), abs=0.004)
    assert (out.z_m == 0).any()  # cells coming from outside the old image have no depth
    assert out.valid[out.z_m == 0].max() == 0


def test_augment_is_reproducible_and_keeps_the_contract():
    sample = wall_sample(3.0)
    a = augment(sample, np.random.default_rng(5), AugmentConfig(), CELLS)
    b = augment(sample, np.random.default_rng(5), AugmentConfig(), CELLS)
    c = augment(sample, np.random.default_rng(6), AugmentConfig(), CELLS)
    np.testing.assert_array_equal(a.z_m, b.z_m)
    assert not np.array_equal(a.z_m, c.z_m)
    for out in (a, c):
        assert out.z_m.min() >= 0 and np.all(np.isfinite(out.z_m))
        assert out.valid.min() >= 0 and out.valid.max() <= 1
        assert np.all(out.valid[out.z_m > 0] >= 0.25)
        assert out.targets.shape == (3, 106, 128)


def test_range_and_noise_augmentation_by_hand():
    cfg = AugmentConfig(tilt_deg=0, range_scale=(1.5, 1.5), max_range_mm=(4000.0, 4000.0),
                        noise_gain=(0.0, 0.0), holes=0, dropout=0.0)
    near = augment(wall_sample(2.0), np.random.default_rng(0), cfg, CELLS)
    np.testing.assert_allclose(near.z_m, 3.0, rtol=1e-6)
    far = augment(wall_sample(3.0), np.random.default_rng(0), cfg, CELLS)  # 4.5 m > 4 m range
    assert np.all(far.z_m == 0)
    noisy_cfg = AugmentConfig(tilt_deg=0, range_scale=(1.0, 1.0), max_range_mm=(9e3, 9e3),
                              noise_gain=(2.0, 2.0), holes=0, dropout=0.0)
    noisy = augment(wall_sample(3.0), np.random.default_rng(0), noisy_cfg, CELLS)
    # sigma of a 16-pixel mean at 3 m, gain 2: 2 * 1.5 mm * 9 / 4 = 6.75 mm
    assert np.std(noisy.z_m) * 1000 == pytest.approx(6.75, rel=0.1)


def test_a_flipped_sample_gives_the_flipped_features():
    """Flipping the cells left to right, with the principal point mirrored, is the view of the
    mirrored room: every feature is the mirror image of the original's, the normal's x negated."""
    rng = np.random.default_rng(2)
    depth_mm, labels, _ = render(Room((4.0, 3.5, 2.6), (Box((1.0, 2.5, 0.4), (0.3, 0.3, 0.4), 0.3, 0),),
                                      np.array([[1.0, 0.0, 0.0], [0.0, -0.3, -0.954], [0.0, 0.954, -0.3]]),
                                      np.array([1.3, 0.4, 1.7])), K, rng)
    sample = prepare(depth_mm, labels, K, 4)
    flipped_sample = flipped(sample)
    np.testing.assert_array_equal(flipped_sample.targets, sample.targets[:, :, ::-1])
    names = feature_channels("v2")
    original = pooled_features(sample.z_m, sample.valid, K, 4, "v2")
    flipped_features = pooled_features(flipped_sample.z_m, flipped_sample.valid, flipped_intrinsics(K), 4, "v2")
    expected = original[:, :, ::-1].copy()
    expected[names.index("normal_x")] *= -1
    for index, name in enumerate(names):
        # the relative log depth's median is taken over every other cell, which the flip shifts by one
        atol = 0.02 if name == "log_depth_rel" else 1e-4
        np.testing.assert_allclose(flipped_features[index], expected[index], atol=atol, err_msg=name)


def test_soft_targets_are_cell_fractions():
    labels = np.zeros((424, 512), np.uint8)
    labels[:, :2] = LABEL_WALL  # half of the first column of cells
    labels[400:, :] = LABEL_FLOOR
    labels[0:4, 100:104] = LABEL_CEILING
    targets = soft_targets(labels, 4)
    assert targets.shape == (3, 106, 128)
    assert targets[0, 10, 0] == pytest.approx(0.5) and targets[0, 10, 1] == 0
    assert targets[1, 100, 50] == 1 and targets[2, 0, 25] == 1
    assert np.all(targets.sum(0) <= 1 + 1e-6)


def test_prepare_pools_like_inference():
    depth = np.full((424, 512), 2500, np.uint16)
    depth[:8] = 0
    sample = prepare(depth, np.ones((424, 512), np.uint8), K, 4)
    z, valid = pool_depth(depth, K, 4)
    np.testing.assert_array_equal(sample.z_m, z)
    assert sample.valid[0, 0] == 0 and sample.z_m[5, 5] == pytest.approx(2.5)


LEVEL = np.stack([np.array([1.0, 0, 0]), np.array([0, 0, -1.0]), np.array([0, 1.0, 0])])  # looking along +y


def test_box_room_truth_agrees_with_the_geometry():
    # Level camera 1.6 m high in a 4 x 4 x 2.5 m room, looking at the far wall (y = 4 m) from y = 0.3.
    room = Room((4.0, 4.0, 2.5), (), LEVEL, np.array([2.0, 0.3, 1.6]))
    depth, labels, clutter = render(room, K)
    row, col = int(K.cy), int(K.cx)
    assert labels[row - 60, col + 150] == LABEL_WALL
    assert depth[row - 60, col + 150] == pytest.approx(3700, abs=1)
    assert labels[-1, col] == LABEL_FLOOR and labels[0, col] == LABEL_CEILING
    # the floor 1.6 m below: z = 1.6 * fy / (v - cy); the ceiling 0.9 m above
    assert depth[-1, col] == pytest.approx(1600 * K.fy / (423 - K.cy), abs=1)
    assert depth[0, col] == pytest.approx(900 * K.fy / K.cy, abs=1)
    assert not clutter.any()


def test_box_room_mirror_folds_the_ray_and_is_wall():
    # A mirror on the wall 1.7 m ahead; the ray folds back to the wall behind the camera (y = 0).
    mirror = Box((2.0, 1.99, 1.3), (0.4, 0.01, 0.5), 0.0, 0, mirror=True)
    room = Room((4.0, 2.0, 2.5), (mirror,), LEVEL, np.array([2.0, 0.3, 1.6]))
    depth, labels, _ = render(room, K)
    row, col = int(round(K.cy)), int(round(K.cx))
    assert labels[row, col] == LABEL_WALL
    assert depth[row, col] == pytest.approx(1680 + 1980, abs=2)  # to the mirror and back to y = 0
    assert depth[row, col + 150] == pytest.approx(1700, abs=1)  # beside the mirror: the wall


def test_training_is_reproducible_and_writes_weights_log_and_curve(tmp_path):
    shards = write_box_room_shards(tmp_path / "rooms", n_scenes=6, seed=3, shard_size=4)
    assert [p.name for p in shards] == ["boxrooms_3_0000.npz", "boxrooms_3_0001.npz"]
    runs = []
    for name in ("a", "b"):
        cfg = TrainConfig(shards=(str(tmp_path / "rooms"),), out=str(tmp_path / f"{name}.pt"), widths=(4, 8),
                          steps=2, batch_size=2, val_scenes=2, val_every=1)
        summary = train_layout(cfg, progress=False)
        assert summary["steps_done"] == 2 and not summary["stopped_early"]
        runs.append(torch.load(tmp_path / f"{name}.pt", weights_only=True))
    for key, value in runs[0]["state_dict"].items():
        assert torch.equal(value, runs[1]["state_dict"][key]), key
    lines = [json.loads(line) for line in (tmp_path / "a.log.jsonl").read_text().splitlines()]
    assert [line["event"] for line in lines] == ["start", "step", "step", "end"]
    assert lines[0]["train_scenes"] == 5 and lines[0]["val_scenes"] == 1  # at most a fifth held out
    assert {"val_iou_wall", "train_topology", "lr"} <= set(lines[1])
    assert (tmp_path / "a.curve.png").stat().st_size > 1000
    other = TrainConfig(shards=(str(tmp_path / "rooms"),), out=str(tmp_path / "c.pt"), widths=(4, 8),
                        steps=2, batch_size=2, val_scenes=2, val_every=1, seed=1)
    train_layout(other, progress=False)
    seeded = torch.load(tmp_path / "c.pt", weights_only=True)["state_dict"]
    assert not all(torch.equal(v, seeded[k]) for k, v in runs[0]["state_dict"].items())


def test_missing_shards_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no shard file or folder"):
        train_layout(TrainConfig(shards=(str(tmp_path / "nope"),), out=str(tmp_path / "w.pt")))
