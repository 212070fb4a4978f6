"""The planes stage on ray-cast box rooms whose planes are known: accuracy, geometry of the records,
degenerate inputs, the stream stage and the command line."""

from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest

from recordings.frame import LAYOUT_CLASSES, ColorImage, Frame, Intrinsics, Transform
from recordings.geometry import depth_to_points_m
from stages.planes import PlanesConfig, fit_planes, fit_planes_stage
from stages.planes.scenes import living_room, render_box_room

K = Intrinsics.kinect2_depth()
CFG = PlanesConfig()


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))


def one_hot_layout(labels: np.ndarray) -> np.ndarray:
    """(H, W) labels -> (3, H, W) heat maps, LAYOUT_CLASSES order."""
    return np.stack([(labels == c + 1).astype(np.float32) for c in range(len(LAYOUT_CLASSES))])


def frame_of(depth_mm: np.ndarray | None, layout: np.ndarray | None) -> Frame:
    return Frame(
        recording="synthetic", household="test", index=0, stamp_ns=0,
        depth_stamp_ns=None if depth_mm is None else 0, depth_mm=depth_mm,
        color=ColorImage("bgr8", bytes(3), 1, 1), depth_intrinsics=K,
        color_intrinsics=Intrinsics.kinect2_color(), color_from_depth=Transform.identity(),
        layout=layout,
    )


def check_against_truth(planes, truth, total_px, same_label=True):
    """Every true plane over 2 % of the pixels is found within 1 deg and 1 cm, and every fitted plane over
    2 % of the pixels is one of the true planes (no spurious plane)."""
    big_truth = [t for t in truth if t.mask.sum() > 0.02 * total_px]
    assert big_truth
    for t in big_truth:
        candidates = [p for p in planes if not same_label or p.label == t.label]
        assert candidates, f"no {t.label} plane"
        best = max(candidates, key=lambda p: (p.mask & t.mask).sum())
        assert angle_deg(best.normal, t.normal) <= 1.0, (t.label, t.offset_m)
        assert abs(best.offset_m - t.offset_m) <= 0.01, (t.label, t.offset_m, best.offset_m)
    for p in planes:
        if p.pixels <= 0.02 * total_px:
            continue
        assert any(
            angle_deg(p.normal, t.normal) <= 1.0 and abs(p.offset_m - t.offset_m) <= 0.01
            and (not same_label or t.label == p.label)
            for t in truth
        ), f"spurious {p.label} plane n={p.normal} d={p.offset_m} ({p.pixels} px)"


@pytest.mark.parametrize("noise_rms_at_1m_m", [0.0, 1.5e-3])
def test_layout_planes_of_a_room_are_within_1_deg_and_1_cm(noise_rms_at_1m_m):
    room = living_room(noise_rms_at_1m_m=noise_rms_at_1m_m)
    assert room.depth_mm[room.labels == 1].max() > 4000  # the walls reach past 4 m
    (frame,) = fit_planes_stage([frame_of(room.depth_mm, one_hot_layout(room.labels))], CFG)
    layout_truth = [t for t in room.planes if t.label != "other"]
    layout_planes = [p for p in frame.planes if p.label != "clutter"]
    check_against_truth(layout_planes, layout_truth, room.depth_mm.size)
    labels = [p.label for p in frame.planes]
    order = [*LAYOUT_CLASSES, "clutter"]
    assert labels == sorted(labels, key=order.index)  # walls first, then floor, ceiling, clutter
    assert labels.count("wall") == 2 and "floor" in labels
    for plane in frame.planes[len(layout_planes):]:  # each clutter plane is one of the furniture's faces
        assert any(t.label == "other" and angle_deg(plane.normal, t.normal) <= 1.0
                   and abs(plane.offset_m - t.offset_m) <= 0.01 for t in room.planes)
    assert frame.timings_ms["planes"] > 0


def test_unmasked_fit_finds_room_and_furniture_faces():
    room = living_room(noise_rms_at_1m_m=1.0e-3)
    planes = fit_planes(depth_to_points_m(room.depth_mm, K), np.ones(room.depth_mm.shape, bool), "unknown", CFG)
    assert {p.label for p in planes} == {"unknown"}
    check_against_truth(planes, room.planes, room.depth_mm.size, same_label=False)


def test_wall_facing_the_camera_has_the_frustum_as_extent_and_the_noise_as_rms():
    # a wall 2 m ahead filling the view; noise 1 mm * z^2 = 4 mm at 2 m
    room = render_box_room(K, (-10, -10, -1), (10, 10, 2.0), np.eye(3), noise_rms_at_1m_m=1e-3, seed=3)
    points = depth_to_points_m(room.depth_mm, K)
    (plane,) = fit_planes(points, np.ones(room.depth_mm.shape, bool), "wall", CFG)
    assert plane.pixels == K.width * K.height == plane.mask.sum()
    assert angle_deg(plane.normal, np.array([0.0, 0.0, -1.0])) < 0.1
    assert plane.offset_m == pytest.approx(2.0, abs=2e-3)
    assert plane.rms_m == pytest.approx(np.hypot(4e-3, 1e-3 / np.sqrt(12)), rel=0.1)
    # the in-plane rectangle: the image corners seen at 2 m
    x = (np.array([0, K.width - 1]) - K.cx) / K.fx * 2.0
    y = (np.array([0, K.height - 1]) - K.cy) / K.fy * 2.0
    corners = plane.extent_m
    assert np.abs(corners[:, 2] - 2.0).max() < 0.02
    assert sorted(corners[:, 0].round(2)) == pytest.approx(sorted(np.repeat(x, 2).round(2)), abs=0.03)
    assert sorted(corners[:, 1].round(2)) == pytest.approx(sorted(np.repeat(y, 2).round(2)), abs=0.03)


def test_plane_records_are_oriented_toward_the_camera_with_center_and_extent_on_the_plane():
    room = living_room(yaw_deg=-30, pitch_deg=-10, noise_rms_at_1m_m=1e-3)
    points = depth_to_points_m(room.depth_mm, K)
    planes = fit_planes(points, room.labels > 0, "wall", CFG)
    assert len(planes) >= 3
    for p in planes:
        assert np.linalg.norm(p.normal) == pytest.approx(1.0)
        assert p.offset_m > 0 and p.normal @ p.center_m < 0
        assert p.signed_distance_m(p.center_m) == pytest.approx(0.0, abs=1e-9)
        assert np.abs(p.signed_distance_m(p.extent_m)).max() < 1e-9
        inliers = points[p.mask]
        assert p.mask.sum() == p.pixels and p.mask.shape == room.depth_mm.shape
        assert np.sqrt(np.mean(p.signed_distance_m(inliers) ** 2)) == pytest.approx(p.rms_m, rel=1e-4)
        # the rectangle holds every inlier's projection
        a0 = p.extent_m[1] - p.extent_m[0]
        a1 = p.extent_m[3] - p.extent_m[0]
        u = (inliers - p.extent_m[0]) @ a0 / (a0 @ a0)
        v = (inliers - p.extent_m[0]) @ a1 / (a1 @ a1)
        assert u.min() > -1e-4 and u.max() < 1 + 1e-4 and v.min() > -1e-4 and v.max() < 1 + 1e-4
        assert abs(a0 @ a1) < 1e-9  # a rectangle
    assert [p.pixels for p in planes] == sorted((p.pixels for p in planes), reverse=True)


def test_missing_depth_and_nan_points_are_skipped():
    room = render_box_room(K, (-10, -10, -1), (10, 10, 2.0), np.eye(3))
    points = depth_to_points_m(room.depth_mm, K).copy()
    points[100:150, 200:250] = np.nan
    points[300:310, :] = 0.0
    (plane,) = fit_planes(points, np.ones(room.depth_mm.shape, bool), "wall", CFG)
    assert plane.pixels == K.width * K.height - 50 * 50 - 10 * K.width
    assert not plane.mask[100:150, 200:250].any() and not plane.mask[300:310].any()
    assert np.isfinite(plane.normal).all() and np.isfinite(plane.extent_m).all()


def test_degenerate_inputs():
    room = render_box_room(K, (-10, -10, -1), (10, 10, 2.0), np.eye(3))
    points = depth_to_points_m(room.depth_mm, K)
    shape = room.depth_mm.shape
    assert fit_planes(points, np.zeros(shape, bool), "wall", CFG) == []
    assert fit_planes(np.zeros_like(points), np.ones(shape, bool), "wall", CFG) == []
    patch = np.zeros(shape, bool)
    patch[100:120, 100:120] = True  # 400 px, below min_plane_pixels
    assert fit_planes(points, patch, "wall", CFG) == []
    (small,) = fit_planes(points, patch, "wall", replace(CFG, min_plane_pixels=100))
    assert small.pixels == 400
    with pytest.raises(ValueError, match="does not match"):
        fit_planes(points, np.ones((10, 10), bool), "wall", CFG)
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        fit_planes(points[..., :2], np.ones(shape, bool), "wall", CFG)


def test_stage_passes_frames_without_depth_or_layout_and_resizes_small_layouts():
    room = living_room()
    no_depth = frame_of(None, one_hot_layout(room.labels))
    no_layout = frame_of(room.depth_mm, None)
    half = cv2.resize(room.labels, (K.width // 2, K.height // 2), interpolation=cv2.INTER_NEAREST)
    small_layout = frame_of(room.depth_mm, one_hot_layout(half))
    out = list(fit_planes_stage([no_depth, no_layout, small_layout], CFG))
    assert out[0] is no_depth and out[1] is no_layout
    assert out[0].planes is None and "planes" not in out[1].timings_ms
    assert sum(p.label == "wall" for p in out[2].planes) == 2
    assert all(p.mask.shape == room.depth_mm.shape for p in out[2].planes)


def test_stage_masks_by_heat_map_threshold():
    room = living_room()
    layout = one_hot_layout(room.labels) * 0.4  # every class below the default 0.5
    (frame,) = fit_planes_stage([frame_of(room.depth_mm, layout)], CFG)
    assert [p for p in frame.planes if p.label != "clutter"] == []  # everything is other now
    (frame,) = fit_planes_stage([frame_of(room.depth_mm, layout)], replace(CFG, layout_threshold=0.3))
    assert len(frame.planes) >= 3


def test_command_writes_planes_json(tmp_path, capsys):
    from pipeline.cli import main

    room = living_room()
    depth_png, labels_png = tmp_path / "d.png", tmp_path / "l.png"
    cv2.imwrite(str(depth_png), room.depth_mm)
    cv2.imwrite(str(labels_png), room.labels)
    out = tmp_path / "out" / "p.json"
    intrinsics = f"{K.fx},{K.fy},{K.cx},{K.cy}"
    assert main(["planes", "--depth", str(depth_png), "--labels", str(labels_png), "--out", str(out),
                 "--intrinsics", intrinsics]) == 0
    planes = json.loads(out.read_text())
    assert [p["label"] for p in planes][:2] == ["wall", "wall"]
    assert {p["label"] for p in planes} == {"wall", "floor"}  # the camera looks down: no ceiling in view
    floor = max((p for p in planes if p["label"] == "floor"), key=lambda p: p["pixels"])
    assert floor["offset_m"] == pytest.approx(1.1, abs=0.01)  # the camera is 1.1 m above the floor
    assert set(floor) == {"label", "normal", "offset_m", "center_m", "pixels", "rms_m", "extent_m"}
    # without labels every plane is "unknown"; 0.5 mm units halve the distances
    cv2.imwrite(str(depth_png), (room.depth_mm * 2).astype(np.uint16))
    assert main(["planes", "--depth", str(depth_png), "--out", str(out), "--depth-unit-mm", "0.5"]) == 0
    planes = json.loads(out.read_text())
    assert {p["label"] for p in planes} == {"unknown"}
    assert max(p["pixels"] for p in planes) > 40000
    # a label image of another size is refused, naming the file
    cv2.imwrite(str(labels_png), room.labels[:100])
    assert main(["planes", "--depth", str(depth_png), "--labels", str(labels_png), "--out", str(out)]) == 2
    assert "l.png" in capsys.readouterr().err


def test_stage_layout_masks_are_those_of_labels_from_heatmaps():
    from recordings.frame import labels_from_heatmaps
    from stages.planes import kernels

    rng = np.random.default_rng(0)
    heat = rng.choice(np.array([0.0, 0.3, 0.5, 0.5, 0.7, 1.0], np.float32), size=(3, 60, 80))  # ties, 0.5 exactly
    for threshold in (0.0, 0.5, 0.6):
        np.testing.assert_array_equal(kernels.layout_labels(heat, threshold), labels_from_heatmaps(heat, threshold))


def test_stage_reuses_planes_with_a_reused_layout_and_cuts_their_masks() -> None:
    room = living_room(noise_rms_at_1m_m=1.5e-3)
    layout = one_hot_layout(room.labels)
    first = frame_of(room.depth_mm, layout)
    occluded = layout.copy()
    occluded[:, 100:300, 200:260] = 0.0  # the layout stage cleared where someone now stands
    reused = replace(frame_of(room.depth_mm, occluded), index=1, layout_reused=True)
    segmented = replace(frame_of(room.depth_mm, layout), index=2)  # a new segmentation: refit
    out = list(fit_planes_stage([first, reused, segmented], CFG))
    assert len(out[1].planes) == len(out[0].planes)
    for before, after in zip(out[0].planes, out[1].planes):
        if before.label == "clutter":  # cut to other, which the cleared pixels are too
            continue
        np.testing.assert_array_equal(after.normal, before.normal)
        assert after.offset_m == before.offset_m
        assert not after.mask[100:300, 200:260].any()
        assert after.pixels == after.mask.sum() <= before.pixels
    assert out[2].planes[0].mask[100:300, 200:260].any()
    no_reuse = list(fit_planes_stage([first, reused], replace(CFG, reuse=False)))
    assert not no_reuse[1].planes[0].mask[100:300, 200:260].any()  # refitted on the cut layout


def test_clutter_planes_are_the_upright_mirror_sized_surfaces_among_the_other_pixels() -> None:
    """PlanesConfig.fit_clutter: a wardrobe door is fitted as a "clutter" plane; a table top (not
    upright) and a small box face (not mirror-sized) are not; without the option, none is."""
    from stages.classify.scenes import Quad, render, wall_z

    quads = [
        wall_z(5.0, (-4.0, 4.0), (-1.5, 1.2)),  # the back wall
        Quad((0.0, 1.2, 3.0), (1, 0, 0), (0, 0, 1), 4.0, 2.5, "floor"),
        wall_z(3.0, (-1.8, -0.6), (-0.8, 1.2), "other"),  # a 1.2 x 2 m wardrobe door
        Quad((1.2, 0.45, 2.6), (1, 0, 0), (0, 0, 1), 0.5, 0.4, "other"),  # a 1 x 0.8 m table top
        wall_z(2.2, (0.8, 1.1), (-0.6, -0.3), "other"),  # a 0.3 x 0.3 m box face
    ]
    depth_mm, index = render(quads, K)
    code = {"wall": 1, "floor": 2, "other": 0}
    labels = np.vectorize(lambda i: code[quads[i].label] if i >= 0 else 0)(index).astype(np.uint8)
    frame = frame_of(depth_mm, one_hot_layout(labels))
    planes = next(fit_planes_stage(iter([frame]), PlanesConfig(fit_clutter=True))).planes
    clutter = [p for p in planes if p.label == "clutter"]
    assert len(clutter) == 1
    assert angle_deg(clutter[0].normal / np.linalg.norm(clutter[0].normal), np.array([0.0, 0.0, -1.0])) < 2
    assert abs(clutter[0].offset_m - 3.0) < 0.02
    corners = np.asarray(clutter[0].extent_m)
    sides = sorted([np.linalg.norm(corners[1] - corners[0]), np.linalg.norm(corners[2] - corners[1])])
    assert sides == pytest.approx([1.2, 2.0], abs=0.1)
    without = next(fit_planes_stage(iter([frame]), PlanesConfig(fit_clutter=False))).planes
    assert not [p for p in without if p.label == "clutter"]
    assert len(without) == len(planes) - 1


def test_a_tilted_wall_is_dropped_when_the_floor_says_where_up_is():
    from recordings.frame import Plane
    from stages.planes import _upright_walls

    def plane(label: str, normal: np.ndarray) -> Plane:
        return Plane(label, normal / np.linalg.norm(normal), 2.0, np.zeros(3), 1000, 0.01, np.zeros((2, 2), bool),
                     np.zeros((4, 3)))

    pitch, tilt = np.deg2rad(20), np.deg2rad(27)  # a camera looking 20 deg down; a sliver 27 deg off upright
    up = np.array([0.0, -np.cos(pitch), -np.sin(pitch)])  # the floor's normal, toward the camera
    facing = np.array([0.0, np.sin(pitch), -np.cos(pitch)])  # an upright wall's, toward the camera
    floor, upright = plane("floor", up), plane("wall", facing)
    tilted = plane("wall", np.cos(tilt) * facing + np.sin(tilt) * up)

    def ids(planes: list[Plane]) -> list[int]:
        return [id(p) for p in planes]

    assert ids(_upright_walls([upright, tilted, floor], PlanesConfig())) == ids([upright, floor])
    assert ids(_upright_walls([upright, tilted], PlanesConfig())) == ids([upright, tilted])  # no floor: up unknown
    assert ids(_upright_walls([upright, tilted, floor], PlanesConfig(wall_max_tilt_deg=30))) == ids([upright, tilted, floor])


def test_a_clutter_plane_of_two_pieces_far_apart_is_two_surfaces_a_door_split_by_a_mirror_one() -> None:
    # coplanar fronts of two pieces of furniture 2 m apart fit one plane, whose extent rectangle would
    # span the room between them; they are two surfaces. A door whose full-height mirror cuts it
    # into two strips a mirror's width apart stays one.
    from stages.classify.scenes import render, wall_z
    from stages.planes import _split_apart

    intrinsics = Intrinsics.kinect2_depth()
    cfg = PlanesConfig()
    for quads, expected in (
        ([wall_z(3.0, (-2.0, -1.2), (-1.0, 0.8)), wall_z(3.0, (1.0, 1.8), (-1.0, 0.8))], 2),
        ([wall_z(3.0, (-0.5, -0.2), (-1.0, 0.8)), wall_z(3.0, (0.2, 0.5), (-1.0, 0.8))], 1),
    ):
        depth_mm, index = render(quads, intrinsics)
        points = depth_to_points_m(depth_mm, intrinsics)
        (plane,) = fit_planes(points, index >= 0, "clutter", cfg)
        pieces = _split_apart(plane, points, cfg)
        assert len(pieces) == expected
        assert sum(p.pixels for p in pieces) == plane.pixels
        if expected == 2:
            xs = sorted((float(p.extent_m[:, 0].min()), float(p.extent_m[:, 0].max())) for p in pieces)
            assert xs[0][1] < -1.1 and xs[1][0] > 0.9  # each extent is its own piece's


def test_a_door_with_a_mirror_off_its_middle_keeps_its_corners_in_its_extent() -> None:
    # the inliers of a door around a mirror set off its middle have principal axes turned off the
    # upright: the rectangle along them cuts off the door's corners, where a reflection's box reaches;
    # along the room's upright the extent is the door
    from stages.classify.scenes import Quad, render, wall_z

    x0, x1, y0, y1 = -1.8, -0.6, -0.8, 1.2  # the door (y down, the floor at 1.2)
    hx0, hx1, hy0, hy1 = -1.65, -1.25, -0.65, 0.55  # the mirror, up and to the left of its middle
    door = [wall_z(3.0, (x0, x1), (y0, hy0), "other"), wall_z(3.0, (x0, x1), (hy1, y1), "other"),
            wall_z(3.0, (x0, hx0), (hy0, hy1), "other"), wall_z(3.0, (hx1, x1), (hy0, hy1), "other")]
    quads = [wall_z(5.0, (-4.0, 4.0), (-1.5, 1.2)), Quad((0.0, 1.2, 3.0), (1, 0, 0), (0, 0, 1), 4.0, 2.5, "floor"),
             *door]
    depth_mm, index = render(quads, K)
    code = {"wall": 1, "floor": 2, "other": 0}
    labels = np.vectorize(lambda i: code[quads[i].label] if i >= 0 else 0)(index).astype(np.uint8)
    frame = frame_of(depth_mm, one_hot_layout(labels))

    def door_extent(cfg: PlanesConfig) -> np.ndarray:
        (plane,) = [p for p in next(fit_planes_stage(iter([frame]), cfg)).planes if p.label == "clutter"]
        return np.asarray(plane.extent_m)[:, :2]  # x, y of the four corners

    def missed_m(extent: np.ndarray) -> float:  # how far the farthest door corner is from the extent's
        corners = np.array([[x, y] for x in (x0, x1) for y in (y0, y1)])
        return float(max(np.min(np.linalg.norm(extent - c, axis=1)) for c in corners))

    assert missed_m(door_extent(CFG)) < 0.03
    assert missed_m(door_extent(PlanesConfig(clutter_upright_extent=False))) > 0.05


def test_a_door_grows_over_the_strips_beside_a_mirror_that_returns_no_depth() -> None:
    # a mirror near a door's edge leaves strips of door beside and above it narrower than the blocks
    # that start the fit (a block needs most of its pixels with depth): without growing over them,
    # the door's extent stops at the mirror's far side, and a reflection's box lies past it
    from stages.classify.scenes import Quad, render, wall_z

    x0, x1, y0, y1 = -1.8, -0.6, -0.8, 1.2  # the door (y down, the floor at 1.2), 3 m away
    mx0, mx1, my0, my1 = -1.1, -0.63, -0.75, 1.15  # the mirror: 3 cm of door to its right, 5 above and below
    mirror = wall_z(2.999, (mx0, mx1), (my0, my1), "other")
    quads = [wall_z(5.0, (-4.0, 4.0), (-1.5, 1.2)), Quad((0.0, 1.2, 3.0), (1, 0, 0), (0, 0, 1), 4.0, 2.5, "floor"),
             wall_z(3.0, (x0, x1), (y0, y1), "other"), mirror]
    depth_mm, index = render(quads, K)
    depth_mm[index == 3] = 0  # the mirror shows a room beyond the sensor's range
    code = {"wall": 1, "floor": 2, "other": 0}
    labels = np.vectorize(lambda i: code[quads[i].label] if i >= 0 else 0)(index).astype(np.uint8)
    frame = frame_of(depth_mm, one_hot_layout(labels))

    def door(cfg: PlanesConfig):
        (plane,) = [p for p in next(fit_planes_stage(iter([frame]), cfg)).planes if p.label == "clutter"]
        return plane

    grown, fitted = door(CFG), door(PlanesConfig(clutter_grow_m=0.0))
    assert float(np.asarray(fitted.extent_m)[:, 0].max()) < mx0 + 0.1  # the blocks' fit: the left part
    assert float(np.asarray(grown.extent_m)[:, 0].max()) > x1 - 0.02  # grown: the whole door
    assert grown.pixels > fitted.pixels
    assert not (grown.mask & (labels != 0)).any()  # over pixels of other only: not the wall, nor the floor
    assert np.allclose(grown.normal, fitted.normal) and grown.offset_m == fitted.offset_m


def test_a_door_grows_over_the_strips_beside_a_mirror_that_shows_the_room() -> None:
    # the same door, its mirror returning the room it shows (1.5 m behind the door) instead of
    # nothing: the strips grow beside what lies behind the door's plane, as beside a hole
    from stages.classify.scenes import Quad, render, wall_z

    x0, x1, y0, y1 = -1.8, -0.6, -0.8, 1.2
    mx0, mx1, my0, my1 = -1.1, -0.63, -0.75, 1.15
    quads = [wall_z(5.0, (-4.0, 4.0), (-1.5, 1.2)), Quad((0.0, 1.2, 3.0), (1, 0, 0), (0, 0, 1), 4.0, 2.5, "floor"),
             wall_z(3.0, (x0, x1), (y0, y1), "other"), wall_z(2.999, (mx0, mx1), (my0, my1), "other")]
    depth_mm, index = render(quads, K)
    depth_mm[index == 3] = 4500  # the room in the mirror, behind the door
    code = {"wall": 1, "floor": 2, "other": 0}
    labels = np.vectorize(lambda i: code[quads[i].label] if i >= 0 else 0)(index).astype(np.uint8)
    frame = frame_of(depth_mm, one_hot_layout(labels))

    def door(cfg: PlanesConfig):
        return [p for p in next(fit_planes_stage(iter([frame]), cfg)).planes
                if p.label == "clutter" and abs(float(p.center_m[2]) - 3.0) < 0.2]

    (grown,) = door(CFG)
    (holes_only,) = door(PlanesConfig(clutter_grow_behind_m=0.0))
    assert float(np.asarray(holes_only.extent_m)[:, 0].max()) < mx0 + 0.1  # no hole: no growth
    assert float(np.asarray(grown.extent_m)[:, 0].max()) > x1 - 0.02  # the whole door
    assert not (grown.mask & (index == 3)).any()  # not over the mirror's image


def test_a_walls_extent_ends_where_the_wall_does_on_a_pitched_camera() -> None:
    # a side wall 1 m to the right of a camera pitched 25 deg down, floor to ceiling, ending 3.5 m
    # ahead (the inner corner of an L-shaped room; the other arm beyond the sensor's range). The
    # frustum cuts the wall's visible part slantwise, so its inliers' principal axes lie off the
    # upright and the rectangle along them reaches almost a metre past the wall's end, where a
    # person in the other arm would be behind it; along the room's upright the extent is the wall's
    from stages.classify.scenes import Quad, render

    pitch = np.deg2rad(25.0)
    up = np.array([0.0, -np.cos(pitch), -np.sin(pitch)])  # the room's up, in the camera's frame
    ahead = np.array([0.0, -np.sin(pitch), np.cos(pitch)])  # level, straight ahead
    right, below_m, above_m, end_m = np.array([1.0, 0.0, 0.0]), 1.8, 0.7, 3.5

    def quad(center: np.ndarray, u: np.ndarray, v: np.ndarray, half_u: float, half_v: float, label: str) -> Quad:
        return Quad(tuple(center), tuple(u), tuple(v), half_u, half_v, label)

    middle_m = (above_m - below_m) / 2
    quads = [quad(right + (0.3 + end_m) / 2 * ahead + middle_m * up, ahead, up, (end_m - 0.3) / 2,
                  (above_m + below_m) / 2, "wall"),
             quad(-below_m * up + 4.0 * ahead, right, ahead, 4.0, 4.0, "floor"),
             quad(7.0 * ahead + middle_m * up, right, up, 5.0, (above_m + below_m) / 2, "wall")]
    depth_mm, index = render(quads, K)
    depth_mm = np.where(depth_mm > 4500, 0, depth_mm).astype(np.uint16)  # the far wall: beyond the range
    code = {"wall": 1, "floor": 2}
    labels = np.vectorize(lambda i: code[quads[i].label] if i >= 0 else 0)(index).astype(np.uint8)
    frame = frame_of(depth_mm, one_hot_layout(np.where(depth_mm > 0, labels, 0)))

    def reach_m(cfg: PlanesConfig) -> float:  # how far ahead the side wall's extent reaches
        (wall,) = [p for p in next(fit_planes_stage(iter([frame]), cfg)).planes if p.label == "wall"]
        return float((np.asarray(wall.extent_m) @ ahead).max())

    assert reach_m(CFG) == pytest.approx(end_m, abs=0.02)
    assert reach_m(PlanesConfig(wall_upright_extent=False)) > end_m + 0.5
