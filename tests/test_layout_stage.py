"""The layout stage: heat maps at depth resolution, frames without depth, and layout reuse."""

from __future__ import annotations


import cv2
import numpy as np
import pytest
import torch

from recordings.frame import Frame, Intrinsics, Transform
from stages.layout.boxroom import Box, Room, random_room, render
from stages.layout.model import NetConfig, build_net
from stages.layout.stage import LayoutConfig, LayoutModel, layout_changed, segment_layout

K = Intrinsics.kinect2_depth()


def all_wall_model() -> LayoutModel:
    """A real (untrained) net whose wall map is ~1 everywhere: reuse then compares every pixel."""
    torch.manual_seed(0)
    net = build_net(NetConfig("two_stage", 6, (4, 8, 8, 8)))
    with torch.no_grad():
        net.wall.head_coarse.bias.fill_(8.0)
        net.floor_ceiling.head_coarse.bias.fill_(-8.0)
    return LayoutModel(net, NetConfig("two_stage", 6, (4, 8, 8, 8)))


def frame_of(depth: np.ndarray | None, index: int = 0) -> Frame:
    return Frame("rec", "home", index, index * 33_000_000, None if depth is None else index,
                 depth, None, K, Intrinsics.kinect2_color(), Transform.identity())


def room_facing_wall(yaw_deg: float = 0.0, boxes: tuple[Box, ...] = ()) -> Room:
    """A 4 x 5 x 2.5 m room; camera at (2, 0.3, 1.6) looking along +y, level."""
    yaw = np.deg2rad(90 + yaw_deg)
    forward = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    right = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    down = np.cross(forward, right)
    return Room((4.0, 5.0, 2.5), boxes, np.stack([right, down, forward]), np.array([2.0, 0.3, 1.6]))


def pitched_camera(yaw_deg: float) -> Room:
    """A 4 x 4.5 x 2.6 m room; camera 1 m from the left wall at 1.7 m, pitched 18 deg down."""
    yaw, pitch = np.deg2rad(90 + yaw_deg), np.deg2rad(18.0)
    level = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    right = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    forward = level * np.cos(pitch) - np.array([0.0, 0.0, np.sin(pitch)])
    down = np.cross(forward, right)
    return Room((4.0, 4.5, 2.6), (), np.stack([right, down, forward]), np.array([1.0, 0.1, 1.7]))


def noisy(room: Room, seed: int) -> np.ndarray:
    return render(room, K, np.random.default_rng(seed))[0]


def test_predict_shapes_batches_and_range():
    model = all_wall_model()
    depth = np.stack([noisy(room_facing_wall(), s) for s in range(3)])
    heat = model.predict(depth, K, batch_size=2)
    assert heat.shape == (3, 3, 424, 512) and heat.dtype == np.float32
    assert heat.min() >= 0 and heat.max() <= 1
    single = model.predict(depth[1])
    np.testing.assert_allclose(single[0], heat[1], atol=1e-5)
    assert heat[:, 0].mean() > 0.99 and heat[:, 1:].max() < 0.01


def test_frames_without_depth_pass_through():
    model = all_wall_model()
    frames = [frame_of(noisy(room_facing_wall(), 0), 0), frame_of(None, 1), frame_of(noisy(room_facing_wall(), 2), 2)]
    for cfg in (LayoutConfig(), LayoutConfig(reuse=False, batch_size=4)):
        out = list(segment_layout(iter(frames), model, cfg))
        assert [f.index for f in out] == [0, 1, 2]
        assert out[1].layout is None and not out[1].layout_reused
        assert out[0].layout.shape == (3, 424, 512) and out[0].layout.dtype == np.float32
        assert all("layout" in f.timings_ms and f.timings_ms["layout"] >= 0 for f in out)


def test_batched_and_one_by_one_agree():
    model = all_wall_model()
    frames = [frame_of(noisy(random_room(np.random.default_rng(s)), s), s) for s in range(3)]
    one = list(segment_layout(frames, model, LayoutConfig(reuse=False, batch_size=1)))
    batched = list(segment_layout(frames, model, LayoutConfig(reuse=False, batch_size=2)))
    for a, b in zip(one, batched):
        np.testing.assert_allclose(a.layout, b.layout, atol=1e-5)


def test_a_still_room_is_reused_and_a_person_walking_does_not_break_it():
    model = all_wall_model()
    still = [noisy(room_facing_wall(), seed) for seed in range(4)]
    person = [Box((1.2 + 0.4 * i, 2.5, 0.85), (0.22, 0.15, 0.85), 0.0, 0) for i in range(4)]
    walking = [noisy(room_facing_wall(boxes=(p,)), 10 + i) for i, p in enumerate(person)]
    frames = [frame_of(d, i) for i, d in enumerate(still + walking)]
    out = list(segment_layout(frames, model, LayoutConfig()))
    assert [f.layout_reused for f in out] == [False] + [True] * 7
    # the reused layout is the first one, less the pixels a person now stands on
    for frame in out[1:4]:  # still: only the rare > 4-sigma noise pixel is dropped
        assert np.mean(frame.layout[0] != out[0].layout[0]) < 1e-3
    last = out[-1]
    person_pixels = (last.depth_mm > 0) & (out[0].depth_mm.astype(int) - last.depth_mm > 300)
    assert person_pixels.sum() > 2000
    assert np.all(last.layout[:, person_pixels] == 0)
    # ... and less what answers now inside a region that had no depth when it was segmented
    hole = cv2.erode((out[0].depth_mm == 0).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    kept = ~person_pixels & ~hole & (last.depth_mm > 0)
    assert np.array_equal(last.layout[:, kept].round(5), out[0].layout[:, kept].round(5))


class FarIsWallModel:
    """Stands in for the net where the test needs a layout with people in it: wall where the depth
    is beyond 3 m (the room's far wall), other elsewhere (the person in front of it)."""

    def predict(self, depth_mm: np.ndarray, intrinsics: Intrinsics | None = None) -> np.ndarray:
        heat = np.zeros((len(depth_mm), 3, *depth_mm.shape[1:]), np.float32)
        heat[:, 0] = depth_mm > 3000
        return heat


def test_where_a_person_stood_is_segmented_again_and_merged():
    """Frame 0 is segmented with a person in front of the wall (other there); in frame 1 they have
    moved left: the wall behind their old place shows, so the frame is segmented again, and merged:
    where they stand now keeps frame 0's wall. Frame 2, without anyone, then reuses a layout with
    wall everywhere. Without the merge, frame 1's person is a hole that frame 2 must fill again."""
    people = [Box((x, 2.5, 0.85), (0.22, 0.15, 0.85), 0.0, 0) for x in (2.0, 1.2)]
    depths = [noisy(room_facing_wall(boxes=(people[0],)), 0), noisy(room_facing_wall(boxes=(people[1],)), 1),
              noisy(room_facing_wall(), 2)]
    frames = [frame_of(d, i) for i, d in enumerate(depths)]
    out = list(segment_layout(frames, FarIsWallModel(), LayoutConfig()))  # type: ignore[arg-type]
    assert [f.layout_reused for f in out] == [False, False, True]
    behind_them = (depths[2] > 3000) & (((depths[0] > 0) & (depths[0] < 3000)) | ((depths[1] > 0) & (depths[1] < 3000)))
    assert behind_them.sum() > 4000
    # clear of the model's 3 m edge (where noise flips it) and of pixels without depth (other to it)
    seen = (depths[2] > 3200) & np.all([(d > 3200) | ((d > 0) & (d < 2800)) for d in depths[:2]], axis=0)
    wall = out[2].layout[0][seen]  # the wall behind both places too; the outline of a place left,
    assert np.mean(wall == 1.0) > 0.99 and wall.min() >= 0.5  # where no 5x5 region changed, is averaged
    standing_now = (depths[1] > 0) & (depths[1] < 2800) & (depths[2] > 3200)
    assert standing_now.sum() > 2000 and np.all(out[1].layout[:, standing_now] == 0)  # not wall: a person
    unmerged = list(segment_layout(frames, FarIsWallModel(), LayoutConfig(reuse_merge=False)))  # type: ignore[arg-type]
    assert [f.layout_reused for f in unmerged] == [False, False, False]


def test_averaged_over_segmentations_of_the_same_surface():
    """Three segmentations of the same still room (forced by the age limit) average per pixel."""

    class Drifting:
        calls = 0

        def predict(self, depth_mm: np.ndarray, intrinsics: Intrinsics | None = None) -> np.ndarray:
            heat = np.zeros((len(depth_mm), 3, *depth_mm.shape[1:]), np.float32)
            heat[:, 0] = (0.9, 0.3, 0.6)[Drifting.calls]
            Drifting.calls += 1
            return heat

    frames = [frame_of(noisy(room_facing_wall(), s), s) for s in range(3)]
    out = list(segment_layout(frames, Drifting(), LayoutConfig(reuse_max_frames=1)))  # type: ignore[arg-type]
    assert not any(f.layout_reused for f in out)
    steady = (frames[0].depth_mm > 0) & (frames[1].depth_mm > 0) & (frames[2].depth_mm > 0)
    # (0.9 + 0.3) / 2, then the mean of three; the rare > 4-sigma noise pixel restarts or is an occluder
    assert np.mean(np.isclose(out[1].layout[0][steady], 0.6)) > 0.999
    assert np.mean(np.isclose(out[2].layout[0][steady], 0.6)) > 0.999
    assert np.allclose(out[0].layout[0], 0.9)


def test_a_moved_camera_or_a_changed_room_is_segmented_again():
    model = all_wall_model()
    depths = [
        noisy(room_facing_wall(), 0),
        noisy(room_facing_wall(), 1),  # reuse
        noisy(room_facing_wall(yaw_deg=4.0), 2),  # the camera turned: segment
        noisy(room_facing_wall(yaw_deg=4.0), 3),  # reuse the new one
        noisy(Room((4.0, 6.5, 2.5), (), room_facing_wall().camera_from_room, np.array([2.0, 0.3, 1.6])), 4),  # wall moved back
    ]
    out = list(segment_layout([frame_of(d, i) for i, d in enumerate(depths)], model, LayoutConfig()))
    assert [f.layout_reused for f in out] == [False, True, False, True, False]


def test_a_slow_pan_is_segmented_again():
    """Turning 0.4 deg a frame toward the near side wall makes a third of the layout nearer and none
    of it farther: as if a person stood in front, under both limits, for as long as the pan lasts.
    Most of it is nearer by centimetres, not the decimetres an occluder is: the camera turned."""
    model = all_wall_model()
    frames = [frame_of(noisy(pitched_camera(0.4 * i), i), i) for i in range(8)]
    unchecked = list(segment_layout(frames, model, LayoutConfig(reuse_max_shifted_fraction=0)))
    assert [f.layout_reused for f in unchecked] == [False] + [True] * 7  # 2.8 deg off by the end
    out = list(segment_layout(frames, model, LayoutConfig()))
    assert [f.layout_reused for f in out][:3] == [False, True, False]
    assert sum(not f.layout_reused for f in out) >= 3


def test_reuse_off_and_reuse_age_limit():
    model = all_wall_model()
    frames = [frame_of(noisy(room_facing_wall(), s), s) for s in range(5)]
    assert not any(f.layout_reused for f in segment_layout(frames, model, LayoutConfig(reuse=False)))
    capped = list(segment_layout(frames, model, LayoutConfig(reuse_max_frames=2)))
    assert [f.layout_reused for f in capped] == [False, True, False, True, False]


def test_layout_changed_by_hand():
    cfg = LayoutConfig()
    reference = np.full((50, 60), 2000, np.uint16)
    mask = np.ones((50, 60), bool)
    rng = np.random.default_rng(0)
    # sigma at 2 m is 6 mm: two readings differ by ~8.5 mm rms, well under 4 sqrt(2) 6 + 10 = 44 mm
    same = (reference + rng.normal(0, 6, reference.shape)).astype(np.uint16)
    check = layout_changed(reference, mask, same, cfg)
    assert not check.changed and check.farther_fraction < 0.01 and check.compared == 3000
    occluded = same.copy()
    occluded[:20] = 900  # 40 % nearer: people in front
    assert not layout_changed(reference, mask, occluded, cfg).changed
    occluded[:30] = 900  # 60 % nearer
    assert layout_changed(reference, mask, occluded, cfg).changed
    assert layout_changed(reference, mask, occluded, cfg).shifted_fraction == 0  # 1.1 m nearer: occluded
    turned = same.copy()
    turned[:2] -= 60  # 4 % of the layout 6 cm nearer: the same wall, seen from a turned camera
    check = layout_changed(reference, mask, turned, cfg)
    assert check.changed and check.shifted_fraction == pytest.approx(0.04)
    assert not layout_changed(reference, mask, turned, LayoutConfig(reuse_max_shifted_fraction=0)).changed
    farther = same.copy()
    farther[:4] += 100  # 8 % of the layout 10 cm farther
    check = layout_changed(reference, mask, farther, cfg)
    assert check.changed and check.farther_fraction == pytest.approx(0.08)
    blind = same.copy()
    blind[:30] = 0  # most of the layout lost its depth
    assert layout_changed(reference, mask, blind, cfg).changed
    # pixels outside the reference's layout are not compared; 10 cm farther is not a person leaving
    other = farther.copy()
    assert not layout_changed(reference, mask & (np.arange(50)[:, None] >= 4), other, cfg).changed
    left = same.copy()
    left[:4] += 600  # 8 % of the pixels, other in the reference, now 60 cm farther: someone left
    check = layout_changed(reference, mask & (np.arange(50)[:, None] >= 4), left, cfg)
    assert check.changed and check.revealed_fraction == pytest.approx(0.08)
    assert not layout_changed(reference, mask & (np.arange(50)[:, None] >= 4), left,
                              LayoutConfig(reuse_max_revealed_fraction=0)).changed
    assert layout_changed(reference, np.zeros_like(mask), same, cfg).changed


def test_cuda_without_a_gpu_says_so():
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    net = build_net(NetConfig("single", 6, (4, 8)))
    with pytest.raises(RuntimeError, match="no CUDA device"):
        LayoutModel(net, NetConfig("single", 6, (4, 8)), device="cuda")


def test_the_frozen_net_gives_the_eager_outputs():
    model = all_wall_model()
    with torch.no_grad():  # a net with some structure, not just biases
        model.net.wall.head_fine.weight.normal_(0, 1)
    depth = noisy(random_room(np.random.default_rng(3)), 3)
    first = model.predict(depth)  # eager
    for _ in range(model.freeze_after + 1):
        later = model.predict(depth)
    assert len(model._frozen) == 1  # traced and frozen by now
    np.testing.assert_allclose(later, first, atol=1e-5)


def test_a_person_where_the_segmented_frame_had_no_depth_is_cleared_from_the_reused_layout() -> None:
    from stages.layout.stage import LayoutConfig, occluders

    reference = np.full((20, 30), 3000, np.uint16)
    reference[:, 12:] = 0  # a doorway / beyond range when the layout was segmented
    reference[3, 4] = 0  # a single dropout
    now = np.full((20, 30), 3000, np.uint16)
    now[:, 12:] = 0
    now[5:15, 18:22] = 2500  # someone walked into the doorway
    now[0, 0] = 2990  # within the noise of the reference: not an occluder
    mask = occluders(reference, now, LayoutConfig())
    assert mask[5:15, 18:22].all() and mask.sum() == 40  # the dropout answering again is not one
