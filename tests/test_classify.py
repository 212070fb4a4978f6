"""The verdict: hand-built scenes (mirror, finite wall, open door, L-shaped room), the near-mode
reference point, degenerate inputs, pairing, the tracker and the stage."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from recordings.frame import Detections, Frame, Intrinsics, Plane, Transform, Verdicts
from recordings.registration import registration_for
from stages.classify import (
    ClassifyConfig,
    Tracker,
    WallSet,
    behind_margin_m,
    classify,
    classify_frame,
    judge,
    planes_in_boxes,
    reference_point,
)
from stages.classify.core import (
    _kernel_point, _numpy_point, box_depth_area, clutter_surfaces, framed_margin_m, surfaces_holding_box,
    unknown_verdicts,
)
from stages.classify.kernels import connects_in_front, framing, mask_pixels_in_windows
from stages.classify.scenes import (
    PERSON_SIZE_M, Quad, Scene, build_scene, color_box, cuboid, cuboid_corners, mirror_room, plane_of, render, wall_x,
    wall_z,
)

CFG = ClassifyConfig()


def verdicts_of(scene: Scene, cfg: ClassifyConfig = CFG, kernel: bool = True):
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics,
                                    scene.color_from_depth)
    return classify_frame(scene.depth_mm, scene.boxes, scene.planes, registration, cfg,
                          kernel=kernel)


# --- hand-built scenes ----------------------------------------------------------------------

def test_mirror_reflection_is_reflected_and_paired_with_the_real_person() -> None:
    scene, real, reflection = mirror_room(real_person=(-0.9, 0.2, 1.5), wall_z_m=3.0)
    v = verdicts_of(scene)
    assert v.verdict[real] == "real" and v.verdict[reflection] == "reflected"
    assert v.verdict_infinite == v.verdict
    # the reflection's visible (near) face is at z = 6 - 1.5 - 0.15 = 4.35: 1.35 m behind the wall
    assert v.margin_m[reflection] == pytest.approx(-1.35, abs=0.01)
    assert v.point_m[reflection][2] == pytest.approx(4.35, abs=0.01)
    # the real person's front face is at z = 1.35: 1.65 m in front of the wall
    assert v.margin_m[real] == pytest.approx(1.65, abs=0.01)
    assert list(v.plane_index) == [0, 0]
    assert v.pair_index[reflection] == real and v.pair_index[real] == -1


def test_numba_kernel_and_numpy_reference_agree() -> None:
    scene, _, _ = mirror_room(real_person=(0.8, 0.1, 2.0), wall_z_m=3.5)
    fast, slow = verdicts_of(scene, kernel=True), verdicts_of(scene, kernel=False)
    assert fast.verdict == slow.verdict
    np.testing.assert_allclose(fast.point_m, slow.point_m, atol=2e-3)
    np.testing.assert_allclose(fast.margin_m, slow.margin_m, atol=2e-3)


def test_finite_wall_segment_person_beside_it_is_real_by_the_extent_rule() -> None:
    # a wall only on the left (x -3..0 at z 3), open space on the right up to a far wall at z 6;
    # the person at x 1.0, z 4.5 is behind the left wall's infinite plane but not behind the wall
    quads = [wall_z(3.0, (-3.0, 0.0), (-1.5, 1.5)), wall_z(6.0, (0.0, 4.0), (-1.5, 1.5))]
    scene = build_scene(quads, [[0], [1]], [(1.0, 0.2, 4.5)])
    v = verdicts_of(scene)
    assert v.verdict == ("real",)
    assert v.verdict_infinite == ("reflected",)
    assert v.plane_index[0] == 1  # decided by the far wall it stands in front of
    assert v.margin_m[0] == pytest.approx(6.0 - 4.35, abs=0.01)
    paper = verdicts_of(scene, dataclasses.replace(CFG, rule="infinite"))
    assert paper.verdict == ("reflected",) and paper.plane_index[0] == 0
    assert paper.margin_m[0] == pytest.approx(3.0 - 4.35, abs=0.01)


def test_person_beyond_an_open_doors_plane_is_real_by_the_extent_rule() -> None:
    # back wall at z 4 with a doorway (x -1.4..-0.6); its leaf stands open into the room in the
    # plane x = -0.6 (z 3.2..4.0). A person at x -1.5, z 2.5 is on the far side of the leaf's
    # infinite plane, but the line of sight to them never meets the leaf.
    quads = [
        wall_z(4.0, (-4.0, -1.4), (-1.5, 1.5)),
        wall_z(4.0, (-0.6, 4.0), (-1.5, 1.5)),
        wall_z(4.0, (-1.4, -0.6), (-1.5, -1.0)),  # lintel
        wall_x(-0.6, (3.2, 4.0), (-1.0, 1.5)),  # the open door leaf
        wall_z(7.0, (-6.0, 6.0), (-3.0, 3.0), "other"),  # the next room, through the doorway
    ]
    scene = build_scene(quads, [[0, 1, 2], [3]], [(-1.5, 0.2, 2.5)])
    assert scene.planes[1].normal @ np.array([1.0, 0, 0]) == pytest.approx(1.0)  # faces +x
    v = verdicts_of(scene)
    assert v.verdict == ("real",) and v.verdict_infinite == ("reflected",)
    assert v.margin_m[0] == pytest.approx(4.0 - 2.35, abs=0.01)  # the back wall decides


def floor_y(y_m: float, x_range: tuple[float, float], z_range: tuple[float, float]) -> Quad:
    """A floor at height y_m below the camera (y down), facing up."""
    (x0, x1), (z0, z1) = x_range, z_range
    return Quad(((x0 + x1) / 2, y_m, (z0 + z1) / 2), (1, 0, 0), (0, 0, 1), (x1 - x0) / 2, (z1 - z0) / 2, "floor")


def wall_with_hole(z_m: float, hole_x: tuple[float, float], hole_y: tuple[float, float]) -> list[Quad]:
    """A wall at z_m from y -1.5 down to the floor at y 1.2, with a rectangular hole."""
    (x0, x1), (y0, y1) = hole_x, hole_y
    quads = [wall_z(z_m, (-4.0, x0), (-1.5, 1.2)), wall_z(z_m, (x1, 4.0), (-1.5, 1.2)),
             wall_z(z_m, (x0, x1), (-1.5, y0))]
    if y1 < 1.2:
        quads.append(wall_z(z_m, (x0, x1), (y1, 1.2)))
    return quads


def test_person_seen_through_a_doorway_stands_on_the_rooms_floor_and_is_real() -> None:
    # back wall at z 4 with a doorway (x -1.4..-0.4, floor to y -0.9); the floor (1.2 m below the
    # camera) runs on into the next room, where a person stands at z 5. The wall's full-height
    # extent covers the doorway, so only the opening check tells the door from a mirror: the
    # person's feet, the floor beyond the door and the floor of the room are one surface.
    wall = wall_with_hole(4.0, (-1.4, -0.4), (-0.9, 1.2))
    quads = [*wall, floor_y(1.2, (-4.0, 4.0), (0.5, 8.0)), wall_z(8.0, (-6.0, 6.0), (-3.0, 3.0), "other")]
    scene = build_scene(quads, [list(range(len(wall)))], [(-0.9, 0.35, 5.0)])  # feet on the floor
    v = verdicts_of(scene)
    assert v.verdict == ("real",) and v.verdict_infinite == ("reflected",)
    assert v.margin_m[0] < -0.8 and v.plane_index[0] == 0  # still says which wall it is behind
    unchecked = verdicts_of(scene, dataclasses.replace(CFG, opening_check=False))
    assert unchecked.verdict == ("reflected",)


def test_reflection_in_a_mirror_above_the_floor_stays_reflected_with_the_opening_check() -> None:
    # the same wall with a mirror (bottom 0.3 m above the floor): the reflected person stands on the
    # reflected floor, which meets the wall below the mirror only across the mirror's edge, a jump
    wall = wall_with_hole(4.0, (-1.4, -0.4), (-0.9, 0.9))
    quads = [*wall, floor_y(1.2, (-4.0, 4.0), (0.5, 8.0)), wall_z(8.0, (-6.0, 6.0), (-3.0, 3.0), "other")]
    scene = build_scene(quads, [list(range(len(wall)))], [(-0.9, 0.35, 5.0)])
    v = verdicts_of(scene)
    assert v.verdict == ("reflected",) and v.margin_m[0] < -0.8


def opening_walk(depth_m: np.ndarray, seed: tuple[int, int], seed_z_m: float,
                 far_step_m: float = CFG.opening_far_step_m) -> int:
    """The opening check's walk over a depth image whose rays all point along z, against the plane
    z = 2.5 (its camera's side: z < 2.5); 5 cm on the camera's side counts as reached."""
    depth_mm = np.round(depth_m * 1000).astype(np.uint16)
    rays = np.zeros((*depth_mm.shape, 3))
    rays[..., 2] = 1.0
    return int(connects_in_front(depth_mm, rays, np.array([0.0, 0.0, -1.0]), 2.5, seed[0], seed[1], 4, seed_z_m,
                                 CFG.mode_half_width_m, CFG.opening_step_fraction, CFG.opening_step_floor_m,
                                 far_step_m, 0.05, CFG.opening_max_pixels))


def test_the_opening_walk_steps_past_the_front_of_a_leg_onto_the_floor_never_onto_a_nearer_edge() -> None:
    # a leg at 2.82 m (rows 0-19) above the floor seen just past it, 12 cm farther (2.94 m), which
    # then comes nearer row by row (3 cm a row) to the camera's side of the wall plane at 2.5 m:
    # a person seen through a door (seed 505 h02). In a mirror the image's edge is a *nearer* jump.
    depth_m = np.full((40, 12), 2.82)
    depth_m[20:] = (2.94 - 0.03 * np.arange(20))[:, None]
    assert opening_walk(depth_m, (5, 6), 2.82) == 1
    assert opening_walk(depth_m, (5, 6), 2.82, far_step_m=0.0) == 0  # the step alone: stuck on the leg
    mirror = depth_m.copy()
    mirror[20:] = 2.40  # the wall below the mirror, 42 cm nearer than the image's feet
    assert opening_walk(mirror, (5, 6), 2.82) == 0


def test_the_opening_walk_starts_from_the_persons_pixels_behind_the_wall_only() -> None:
    # a reflection at 2.65 m whose seed window also holds wall pixels at 2.45 m, within the seed
    # tolerance of its depth but on the camera's side of the plane: starting there would reach the
    # room at once; the walk starts from the image's pixels only, which the wall's edge closes in
    depth_m = np.full((30, 30), 2.45)
    depth_m[5:25, 5:15] = 2.65
    assert opening_walk(depth_m, (15, 13), 2.65) == 0
    # an isolated speck next to the seed (a flying pixel) no longer decides alone: every pixel of
    # the person near the seed starts the walk
    standing = np.full((30, 30), 2.65)
    standing[20:] = (2.65 - 0.03 * np.arange(10))[:, None]  # the floor at the feet, coming nearer
    assert opening_walk(standing, (15, 15), 2.65) == 1
    standing[15, 15] = 2.80
    assert opening_walk(standing, (15, 15), 2.78) == 1


def framed_mirror_scene(with_frame: bool, hole_x_m: float = 0.3, hole_y_m: float = 0.6,
                        center_m: tuple[float, float] = (0.0, 0.0), person_z_m: float = 4.0) -> Scene:
    """A room (back wall at z 6, floor 1.2 m below the camera); a free-standing mirror at z 2.5 seen
    as its 5 cm frame around a hole (x -hole_x_m..hole_x_m, y -hole_y_m..hole_y_m about center_m)
    through which a person appears at z person_z_m (the cuboid's centre), in front of the back wall:
    no wall plane is crossed, only the frame tells."""
    room = [wall_z(6.0, (-4.0, 4.0), (-1.5, 1.2)), floor_y(1.2, (-4.0, 4.0), (0.5, 6.0))]
    (cx, cy), x, y, e = center_m, hole_x_m, hole_y_m, 0.05
    frame = [wall_z(2.5, (cx - x - e, cx + x + e), (cy - y - e, cy - y), "other"),
             wall_z(2.5, (cx - x - e, cx + x + e), (cy + y, cy + y + e), "other"),
             wall_z(2.5, (cx - x - e, cx - x), (cy - y, cy + y), "other"),
             wall_z(2.5, (cx + x, cx + x + e), (cy - y, cy + y), "other")]
    person = (cx * person_z_m / 2.5, 0.1 + cy * person_z_m / 2.5, person_z_m)  # seen through the hole's middle
    return build_scene(room + (frame if with_frame else []), [[0]], [person])


def panel(z_m: float, x_range: tuple[float, float], y_range: tuple[float, float],
          hole: tuple[tuple[float, float], tuple[float, float]] | None = None) -> list[Quad]:
    """An upright furniture surface (a wardrobe door, a counter's front) facing the camera, as
    "clutter" quads, with an optional rectangular hole (the mirror set in it)."""
    (x0, x1), (y0, y1) = x_range, y_range
    if hole is None:
        return [wall_z(z_m, (x0, x1), (y0, y1), "clutter")]
    (hx0, hx1), (hy0, hy1) = hole
    return [wall_z(z_m, (x0, x1), (y0, hy0), "clutter"), wall_z(z_m, (x0, x1), (hy1, y1), "clutter"),
            wall_z(z_m, (x0, hx0), (hy0, hy1), "clutter"), wall_z(z_m, (hx1, x1), (hy0, hy1), "clutter")]


NO_FRAME = dataclasses.replace(CFG, framed_check=False, clutter_check=False)
CLUTTER = dataclasses.replace(NO_FRAME, clutter_check=True)  # the clutter check alone


def clutter_scene(surface: list[Quad], *people: tuple[float, float, float]) -> Scene:
    """A room (back wall at z 6, floor 1.2 m below the camera) with a clutter surface and people;
    planes: the back wall, then the surface."""
    room = [wall_z(6.0, (-4.0, 4.0), (-1.5, 1.2)), floor_y(1.2, (-4.0, 4.0), (0.5, 6.0))]
    return build_scene(room + surface, [[0], list(range(2, 2 + len(surface)))], list(people))


def test_a_person_seen_in_a_wardrobe_door_is_its_mirror_image() -> None:
    # a 1.2 x 2 m door at z 2.5 with a mirror (0.6 x 1.4 m) in it; the image appears at z 4
    scene = clutter_scene(panel(2.5, (-0.6, 0.6), (-1.0, 1.0), ((-0.3, 0.3), (-0.7, 0.7))), (0.0, 0.1, 4.0))
    assert scene.planes[1].label == "clutter"
    assert verdicts_of(scene, NO_FRAME).verdict == ("real",)  # the door is the near mode, no wall is crossed
    v = verdicts_of(scene, CLUTTER)
    assert v.verdict == ("reflected",) and v.plane_index[0] == 1
    assert v.margin_m[0] == pytest.approx(2.5 - 3.85, abs=0.1)  # the image's front, behind the door
    assert verdicts_of(scene, dataclasses.replace(CLUTTER, rule="infinite")).verdict == ("real",)


def test_a_wardrobe_mirror_that_returns_no_depth_around_the_door_is_a_reflection() -> None:
    # the door at z 2.5 with a narrow mirror (0.24 m wide); the image (at z 4.8) and the room it
    # shows lie beyond the sensor's range: the box's only depth is the door beside the mirror
    door = panel(2.5, (-0.6, 0.6), (-1.0, 1.0), ((-0.12, 0.12), (-0.7, 0.9)))
    scene = beyond_range(clutter_scene(door, (0.0, 0.1, 4.8)))
    assert verdicts_of(scene, NO_FRAME).verdict == ("real",)  # the door is the near mode
    v = verdicts_of(scene, CLUTTER)
    assert v.verdict == ("reflected",) and v.plane_index[0] == 1
    assert np.isnan(v.margin_m[0]) and np.isnan(v.point_m[0]).all()
    assert verdicts_of(scene, dataclasses.replace(CLUTTER, no_depth_in_surface=False)).verdict == ("real",)
    # a real person in front of the same door, the mirror returning nothing: their own points decide
    front = beyond_range(clutter_scene(door, (0.0, 0.1, 1.9)))
    assert verdicts_of(front, CLUTTER).verdict == ("real",)


def test_a_box_without_depth_in_a_wardrobe_door_is_a_reflection() -> None:
    # a wider mirror in the door: the box holds the mirror alone, which returns nothing (the image
    # at z 4.8 and the room beyond the sensor's range); the door the depth sees around it holds it
    door = panel(2.5, (-0.6, 0.6), (-1.0, 1.0), ((-0.3, 0.3), (-0.9, 0.9)))
    scene = beyond_range(clutter_scene(door, (0.0, 0.1, 4.8)))
    v = verdicts_of(scene, CLUTTER)
    assert v.verdict == ("reflected",) and v.plane_index[0] == 1 and np.isnan(v.point_m[0]).all()
    assert verdicts_of(scene, dataclasses.replace(CLUTTER, no_depth_in_surface=False)).verdict == ("unknown",)
    # beside the door, not held by it: nothing to say
    beside = beyond_range(clutter_scene(panel(2.5, (-1.6, -0.6), (-1.0, 1.0)), (0.0, 0.1, 4.8)))
    assert verdicts_of(beside, CLUTTER).verdict == ("unknown",)


def test_a_wardrobe_mirror_half_hidden_by_a_real_person_looks_past_them() -> None:
    # a narrow mirror in the door shows a room beyond the sensor's range; a real person at z 2.2
    # stands in front of the door and hides the door's strip right of the mirror in the
    # reflection's box, and part of the mirror: without the door's pixels, the nearest surface in
    # that box is the real person, not anything behind the door; and the box's window mostly
    # returns no depth only without the person's pixels
    door = panel(2.5, (-0.6, 0.6), (-1.0, 1.0), ((-0.08, 0.08), (-0.7, 0.9)))
    scene = beyond_range(clutter_scene(door, (0.0, 0.1, 4.8), (0.25, 0.1, 2.2)))
    v = verdicts_of(scene, CLUTTER)
    assert v.verdict == ("reflected", "real") and v.plane_index[0] == 1
    alone = dataclasses.replace(CLUTTER, claim_overlaps=False)
    assert verdicts_of(scene, alone).verdict == ("real", "real")


def test_a_box_past_a_turned_door_s_extent_within_its_pixels_is_held_by_it() -> None:
    # a door turned 40 degrees about the upright, its mirror showing an image beyond the sensor's
    # range; the image's box, widened and lowered, reaches 0.05-0.15 m past the door's far lower
    # edge in the plane, yet stays within the door's pixels' bounding box in the depth image (the
    # near edge reaches lower in the picture): held, the image `reflected`. Farther past, and
    # beyond the door's pixels, not.
    turn = np.radians(40.0)
    across, up, center = np.array([np.cos(turn), 0.0, np.sin(turn)]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.1, 2.6])

    def part(s0: float, s1: float, t0: float, t1: float) -> Quad:
        middle = center + (s0 + s1) / 2 * across + (t0 + t1) / 2 * up
        return Quad(tuple(middle), tuple(across), tuple(up), (s1 - s0) / 2, (t1 - t0) / 2, "clutter")

    door = [part(-0.5, 0.5, -1.0, -0.7), part(-0.5, 0.5, 0.9, 1.0), part(-0.5, -0.25, -0.7, 0.9), part(0.25, 0.5, -0.7, 0.9)]
    scene = beyond_range(clutter_scene(door, (0.0, 0.15, 3.8)))
    assert verdicts_of(scene, CLUTTER).verdict == ("reflected",)

    def verdict_with_box(x1: float, y1: float, cfg: ClassifyConfig = CLUTTER) -> str:
        box = scene.boxes.copy()
        box[0, 2:] = x1, y1
        return verdicts_of(dataclasses.replace(scene, boxes=box), cfg).verdict[0]

    assert verdict_with_box(1100.0, 1000.0) == "reflected"
    assert verdict_with_box(1100.0, 1000.0, dataclasses.replace(CLUTTER, clutter_image_tolerance_m=0.0)) == "real"
    assert verdict_with_box(1150.0, 1100.0) == "real"


def test_a_person_behind_a_counter_rises_above_it_and_is_real() -> None:
    # a 1 m high counter front at z 2 and a person standing behind it: behind the surface, but their
    # box reaches above it, so it does not hold them
    scene = clutter_scene(panel(2.0, (-0.8, 0.8), (0.2, 1.2)), (0.0, 0.35, 2.6))
    v = verdicts_of(scene, CLUTTER)
    assert v.verdict == ("real",)


def test_a_person_beside_a_wardrobe_is_real() -> None:
    # behind the door's plane but beside the door: the box is not within its extent
    scene = clutter_scene(panel(2.5, (-1.4, -0.4), (-1.0, 1.0)), (0.3, 0.35, 3.0))
    assert verdicts_of(scene, CLUTTER).verdict == ("real",)


def test_a_surface_holds_a_box_where_the_depth_camera_does_not_see_it() -> None:
    # a door at z 2.5 reaching past the left edge of the depth image (there at x -1.77 m): its
    # fitted extent ends at that edge, but the color camera sees wider
    scene = clutter_scene(panel(2.5, (-2.4, -1.2), (-1.0, 1.0)), (1.5, 0.1, 3.0))
    surfaces = clutter_surfaces(scene.planes, CFG)
    assert np.asarray(scene.planes[1].extent_m)[:, 0].min() > -1.8  # what the depth saw
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)

    def box(x0: float, x1: float) -> np.ndarray:  # the color box of a rectangle on the door
        corners = np.array([[x, y, 2.5] for x in (x0, x1) for y in (-0.5, 0.5)])
        return color_box(corners, scene.color_intrinsics, scene.color_from_depth).astype(np.float64)

    assert surfaces_holding_box(box(-2.1, -1.4), surfaces, registration, 0.05) == [0]  # left corners unseen
    assert surfaces_holding_box(box(-1.7, -0.9), surfaces, registration, 0.05) == []  # past its seen side
    assert surfaces_holding_box(box(-2.35, -2.0), surfaces, registration, 0.05) == []  # no corner seen


def test_a_person_closed_in_by_a_nearer_frame_is_a_reflection_off_the_walls() -> None:
    v = verdicts_of(framed_mirror_scene(with_frame=True))
    assert v.verdict == ("reflected",) and v.verdict_infinite == ("real",)
    assert v.plane_index[0] == -1 and v.margin_m[0] == pytest.approx(2.5 - 3.85, abs=0.05)
    assert verdicts_of(framed_mirror_scene(True), dataclasses.replace(CFG, framed_check=False)).verdict == ("real",)


def test_a_reflection_just_behind_its_frame_is_closed_in_by_the_frame() -> None:
    # the image's front 0.10 m behind the frame (a person beside the mirror): less than the
    # behind-the-wall margin at 2.6 m (0.114 m), more than 0.75 of it
    scene = framed_mirror_scene(True, person_z_m=2.75)
    v = verdicts_of(scene)
    assert v.verdict == ("reflected",) and v.plane_index[0] == -1
    assert v.margin_m[0] == pytest.approx(-0.10, abs=0.03)
    assert verdicts_of(scene, dataclasses.replace(CFG, framed_margin_fraction=1.0)).verdict == ("real",)


def beyond_range(scene: Scene, range_m: float = 4.5) -> Scene:
    """The scene as the sensor returns it: no depth beyond its range."""
    depth_mm = np.where(scene.depth_mm > range_m * 1000, 0, scene.depth_mm).astype(np.uint16)
    return dataclasses.replace(scene, depth_mm=depth_mm)


def test_a_mirror_whose_reflected_room_returns_no_depth_is_still_closed_by_its_frame() -> None:
    # the reflected room (the back wall at 6 m, the floor beyond 4.5 m) returns nothing: only the
    # person's image has depth inside the frame; the region behind them runs on through the pixels
    # without depth to the frame on every side
    scene = beyond_range(framed_mirror_scene(with_frame=True))
    v = verdicts_of(scene)
    assert v.verdict == ("reflected",) and v.plane_index[0] == -1
    assert verdicts_of(scene, dataclasses.replace(CFG, framed_through_no_depth=False)).verdict == ("real",)
    # without the frame the pixels without depth lead on into the room: real
    assert verdicts_of(beyond_range(framed_mirror_scene(with_frame=False))).verdict == ("real",)


def test_a_wide_box_of_an_image_counts_the_glass_without_depth_towards_its_support() -> None:
    # a 2 m wide free-standing mirror whose reflected room lies beyond the range; the detector's box
    # of the image is much wider than the body (a person sitting, arms out): the body is under
    # min_support_fraction of the box, the glass around it returns nothing (seed 1212's h04)
    scene = beyond_range(framed_mirror_scene(with_frame=True, hole_x_m=1.0))
    wide = dataclasses.replace(scene, boxes=scene.boxes + np.array([-260.0, 0.0, 260.0, 0.0], np.float32))
    v = verdicts_of(wide)
    assert v.verdict == ("reflected",) and v.plane_index[0] == -1
    assert verdicts_of(wide, dataclasses.replace(CFG, framed_count_no_depth=False)).verdict == ("real",)
    # the region counts the glass only for a box whose depth is its own: a body in front (a real
    # person whose box the point looked past) would close it like a bar
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    point = v.point_m[0].astype(np.float64)
    window = registration.depth_box(wide.boxes[0].astype(np.float64), float(point[2]))
    min_pixels = int(CFG.min_support_fraction * (window[1] - window[0]) * (window[3] - window[2]))
    assert framed_margin_m(wide.depth_mm, point, registration, CFG, min_pixels, seen=True) is not None
    assert framed_margin_m(wide.depth_mm, point, registration, CFG, min_pixels, seen=False) is None
    # without the frame the glass's pixels without depth are the open room's
    open_room = beyond_range(framed_mirror_scene(with_frame=False, hole_x_m=1.0))
    assert verdicts_of(dataclasses.replace(open_room, boxes=wide.boxes)).verdict == ("real",)


def test_a_speck_of_a_person_walled_in_by_nearer_things_is_no_mirror_image() -> None:
    # a real person behind furniture, seen through a gap: their few visible pixels are closed in by
    # nearer surfaces, but the region is far smaller than a person's minimal support in the box
    scene = framed_mirror_scene(with_frame=True, hole_x_m=0.11, hole_y_m=0.11)  # ~1000 px of 6000 in the box
    v = verdicts_of(scene)
    assert v.verdict == ("real",) and v.plane_index[0] == 0
    assert verdicts_of(scene, dataclasses.replace(CFG, min_support_fraction=0.0)).verdict == ("reflected",)


def framed_region(bottom_bar_m: float, bar_gap: bool = False) -> np.ndarray:
    """60x60 depth, mm: a region at 3 m (the reflected room, the person's image in it) closed by
    bars at 2 m, the bottom bar at bottom_bar_m; outside the frame the room at 3 m too. bar_gap: a
    dropout (no depth) through the bottom bar."""
    depth = np.full((60, 60), 3000, np.uint16)
    depth[8:10, 8:53] = depth[8:43, 8:10] = depth[8:43, 51:53] = 2000  # top, left, right bars
    depth[41:43, 8:53] = int(bottom_bar_m * 1000)
    if bar_gap:
        depth[41:43, 30] = 0
    return depth


def frame_walk(depth: np.ndarray, jump_steps: float, plug: bool) -> int:
    rays = np.zeros((*depth.shape, 3), np.float32)
    rays[..., 2] = 1.0
    front = np.array([0.0, 0.0, -1.0, 2.97, 0.0])  # in front of the person: nearer than 2.97 m
    return framing(depth, 25, 30, 1, 3.0, 0.3, 0.01, 0.01, rays, front, 2000, 0, True, jump_steps, plug,
                   False, False)[0]


def test_a_frame_bar_a_few_cm_in_front_of_the_reflection_beside_it_closes_the_region() -> None:
    # a free-standing mirror's bottom bar stands just in front of the reflected floor inside it:
    # 5 cm at 3 m, more than one walk step (4 cm), less than two
    low_contrast = framed_region(bottom_bar_m=2.95)
    assert frame_walk(low_contrast, jump_steps=1.0, plug=True) == 1
    assert frame_walk(low_contrast, jump_steps=2.0, plug=True) == 0  # the bar was not a frame
    assert frame_walk(framed_region(bottom_bar_m=2.98), jump_steps=1.0, plug=True) == 0  # within a step: no bar


def test_a_dropout_through_a_frame_bar_does_not_let_the_region_out() -> None:
    gap = framed_region(bottom_bar_m=2.0, bar_gap=True)
    assert frame_walk(gap, jump_steps=1.0, plug=True) == 1
    assert frame_walk(gap, jump_steps=1.0, plug=False) == 0  # out through the dropout, into the room
    assert frame_walk(framed_region(bottom_bar_m=2.0), jump_steps=1.0, plug=False) == 1


def test_a_box_running_past_the_depth_view_beside_a_mirror_in_view_is_not_its_image() -> None:
    # a free-standing mirror wholly in the depth camera's view, right of centre; a box that takes in
    # the glass and runs on to the color image's right edge, past the depth camera's narrower view
    # (a real person sitting out there): its seen part is the glass, closed in by the frame on every
    # side, but an image in that mirror would lie inside the frame, and the frame is in view
    scene = framed_mirror_scene(with_frame=True, hole_x_m=0.3, center_m=(1.0, 0.0))
    assert verdicts_of(scene).verdict == ("reflected",)  # the image's own box
    wide = scene.boxes.copy()
    wide[0, 2] = scene.color_intrinsics.width
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    window = registration.depth_box(wide[0].astype(np.float64), 4.0)
    seen = (window[1] - window[0]) * (window[3] - window[2]) / box_depth_area(wide[0], registration)
    assert 0.5 < seen < CFG.framed_min_seen_closed_fraction
    assert verdicts_of(dataclasses.replace(scene, boxes=wide)).verdict == ("real",)
    unchecked = dataclasses.replace(CFG, framed_min_seen_closed_fraction=0.0)
    assert verdicts_of(dataclasses.replace(scene, boxes=wide), unchecked).verdict == ("reflected",)


NO_BORDER = dataclasses.replace(CFG, framed_picture_border=False)


def test_a_mirror_cut_off_by_the_side_of_the_picture_is_closed_by_the_border() -> None:
    # the mirror stands at the right edge of the depth image (its right bar is out of view): the
    # frame closes the top, bottom and left of the region behind the person, the border the right
    scene = framed_mirror_scene(with_frame=True, hole_x_m=0.35, center_m=(1.6, 0.0))
    v = verdicts_of(scene)
    assert v.verdict == ("reflected",) and v.plane_index[0] == -1
    # the frame in front of the person's upright plane facing the camera, which, the person seen off
    # to the side, lies deeper than 3.85 m at the frame's pixels
    assert -1.65 < v.margin_m[0] < 2.5 - 3.85
    assert verdicts_of(scene, NO_BORDER).verdict == ("real",)


def pitch(down_deg: float) -> np.ndarray:
    """The rotation from a level camera's frame (y down) to that of a camera pitched down by down_deg."""
    t = np.radians(down_deg)
    return np.array([[1.0, 0.0, 0.0], [0.0, np.cos(t), -np.sin(t)], [0.0, np.sin(t), np.cos(t)]])


def pitched(quad: Quad, down_deg: float) -> Quad:
    """`quad`, given in a level camera's frame, as a camera pitched down by down_deg sees it."""
    to_camera = pitch(down_deg)
    return Quad(tuple(to_camera @ quad.center_m), tuple(to_camera @ quad.u_axis), tuple(to_camera @ quad.v_axis),
                quad.half_u_m, quad.half_v_m, quad.label)


def pitched_mirror_scene(down_deg: float, mirror_z_m: float = 2.5, glass_y_m: tuple[float, float] = (-0.05, 1.15),
                         center_x_m: float = 0.0, person_z_m: float = 2.9, with_frame: bool = True) -> Scene:
    """A camera 1.8 m above the floor pitched down by down_deg; a free-standing mirror mirror_z_m
    ahead (a 0.6 m wide glass, top and bottom at glass_y_m (y down, from the camera's height), in a
    5 cm frame; by default 1.2 m high, its bottom 0.55 m above the floor) and the image of a person
    standing behind the glass (the cuboid's centre person_z_m, straight behind the glass' middle);
    the room behind: a wall at 6 m, the floor."""
    (y0, y1), x, e, m = glass_y_m, 0.3, 0.05, center_x_m  # the glass' top, bottom and half width, the bar
    frame = [wall_z(mirror_z_m, (m - x - e, m + x + e), (y0 - e, y0), "other"),
             wall_z(mirror_z_m, (m - x - e, m + x + e), (y1, y1 + e), "other"),
             wall_z(mirror_z_m, (m - x - e, m - x), (y0, y1), "other"), wall_z(mirror_z_m, (m + x, m + x + e), (y0, y1), "other")]
    level = [wall_z(6.0, (-4.0, 4.0), (-1.5, 1.8)), floor_y(1.8, (-4.0, 4.0), (0.5, 6.0)), *(frame if with_frame else [])]
    person_m = (m * person_z_m / mirror_z_m, 0.95, person_z_m)  # standing on the floor
    person = cuboid(person_m, PERSON_SIZE_M, "other")
    quads = [pitched(q, down_deg) for q in level + person]
    depth = Intrinsics.kinect2_depth()
    color, color_from_depth = Intrinsics.kinect2_color(), Transform.kinect2_color_from_depth()
    depth_mm, index = render(quads, depth)
    planes = tuple(plane_of(quads, group, depth_mm, index, depth) for group in ([0], [1]))
    corners = cuboid_corners(person_m, PERSON_SIZE_M) @ pitch(down_deg).T
    boxes = color_box(corners, color, color_from_depth)[None]
    return Scene(depth_mm, planes, boxes, depth, color, color_from_depth)


def test_a_mirror_seen_from_a_camera_pitched_down_is_closed_by_its_bottom_bar() -> None:
    # pitched down 30 degrees, the bottom bar lies deeper in the picture than the person's image
    # just behind the glass: only the upright plane through the person puts it in front of them
    scene = pitched_mirror_scene(30.0)
    assert [p.label for p in scene.planes] == ["wall", "floor"]
    v = verdicts_of(scene)
    assert v.verdict == ("reflected",) and v.plane_index[0] == -1
    bar_z_m = 2.5 * np.cos(np.radians(30.0)) + 1.2 * np.sin(np.radians(30.0))
    assert bar_z_m > v.point_m[0, 2]  # deeper than the person's point, yet in front of them
    level_depth = dataclasses.replace(CFG, framed_upright_plane=False)
    assert verdicts_of(scene, level_depth).verdict == ("real",)
    assert verdicts_of(pitched_mirror_scene(0.0), level_depth).verdict == ("reflected",)  # a level camera


def test_a_near_mirror_cut_off_by_the_bottom_of_the_picture_is_closed_by_the_border() -> None:
    # a tall free-standing mirror 1.3 m ahead of a camera pitched down 20 degrees: its bottom bar (5
    # cm above the floor) lies below the picture, whose bottom rows see the floor through the glass;
    # the top and side bars close the rest
    near = dict(mirror_z_m=1.3, glass_y_m=(-0.1, 1.75), person_z_m=1.9)
    scene = pitched_mirror_scene(20.0, **near)
    v = verdicts_of(scene)
    assert v.verdict == ("reflected",) and v.plane_index[0] == -1
    assert verdicts_of(scene, dataclasses.replace(CFG, framed_picture_bottom=False)).verdict == ("real",)
    # the same person standing there in the open room, their feet below the picture
    assert verdicts_of(pitched_mirror_scene(20.0, **near, with_frame=False)).verdict == ("real",)
    # the mirror off to the right, its right bar beyond the picture too: a corner closes two sides
    corner = pitched_mirror_scene(20.0, **near, center_x_m=0.75)
    assert verdicts_of(corner).verdict == ("reflected",)
    assert verdicts_of(corner, dataclasses.replace(CFG, framed_picture_corner=False)).verdict == ("real",)
    assert verdicts_of(pitched_mirror_scene(20.0, **near, center_x_m=0.75, with_frame=False)).verdict == ("real",)
    # farther right, the reflection's box lies mostly beyond the depth camera's view (it sees 43 %
    # of it): a corner closes the region only for a box the depth sees at least half of
    beyond = pitched_mirror_scene(20.0, **near, center_x_m=1.0)
    assert verdicts_of(beyond).verdict == ("real",)
    assert verdicts_of(beyond, dataclasses.replace(CFG, framed_min_seen_fraction=0.0)).verdict == ("reflected",)


def test_a_tall_near_mirror_cut_off_above_and_below_is_closed_by_its_side_bars() -> None:
    # the glass 1.3 m ahead reaches 0.6 m above the camera and 5 cm above the floor: beyond the top
    # and the bottom of the picture, so only the side bars are in view (seed 4646's h07)
    tall = dict(mirror_z_m=1.3, glass_y_m=(-0.6, 1.75), person_z_m=1.9)
    scene = pitched_mirror_scene(20.0, **tall)
    middle = scene.depth_mm[:, scene.depth_mm.shape[1] // 2]
    assert middle[0] > 4000 and 0 < middle[-1] < 2100  # through the glass: the wall, the floor
    v = verdicts_of(scene)
    assert v.verdict == ("reflected",) and v.plane_index[0] == -1
    assert verdicts_of(scene, dataclasses.replace(CFG, framed_picture_opposite=False)).verdict == ("real",)
    # the same person in the open room: their floor runs on to the sides of the picture too
    assert verdicts_of(pitched_mirror_scene(20.0, **tall, with_frame=False)).verdict == ("real",)
    # a second, larger box of the image, listed first: it looks past the image's body (onto the
    # reflected floor) and is judged after it, closed by the borders as the image is
    larger = scene.boxes[0] + np.array([-60.0, -40.0, 60.0, 40.0], np.float32)
    both = verdicts_of(dataclasses.replace(scene, boxes=np.stack([larger, scene.boxes[0]])))
    assert both.verdict == ("reflected", "reflected") and both.point_m[0, 2] > both.point_m[1, 2] + 0.2


def beyond_range_mirror_scene(with_floor: bool) -> Scene:
    """A free-standing mirror 2.5 m ahead (a 0.6 x 1.2 m glass in a 5 cm frame) whose image, a
    person at 5.5 m before a wall at 6 m, lies beyond the sensor's 4.5 m: no depth. With the floor,
    the glass shows its far edge at 4.3-4.5 m. The box: the image's, reaching over the left bar."""
    room = [wall_z(6.0, (-4.0, 4.0), (-1.5, 1.2))] + ([floor_y(1.2, (-4.0, 4.0), (0.5, 6.0))] if with_floor else [])
    (x, e, y0, y1) = (0.3, 0.05, -0.3, 0.9)
    frame = [wall_z(2.5, (-x - e, x + e), (y0 - e, y0), "other"), wall_z(2.5, (-x - e, x + e), (y1, y1 + e), "other"),
             wall_z(2.5, (-x - e, -x), (y0, y1), "other"), wall_z(2.5, (x, x + e), (y0, y1), "other")]
    scene = build_scene(room + frame, [[0], [1]] if with_floor else [[0]], [(0.0, 0.35, 5.5)])
    depth_mm = np.where(scene.depth_mm > 4500, 0, scene.depth_mm).astype(np.uint16)
    corners = np.array([[x_m, y_m, 2.5] for x_m in (-x - e, 0.15) for y_m in (-0.15, 0.75)])
    box = color_box(corners, scene.color_intrinsics, scene.color_from_depth)[None]
    return dataclasses.replace(scene, depth_mm=depth_mm, boxes=box)


def test_a_free_standing_mirror_showing_a_room_beyond_the_range_is_closed_by_its_frame() -> None:
    # the box's only depth is the left bar (its reference point); the glass returns nothing
    scene = beyond_range_mirror_scene(with_floor=True)
    assert verdicts_of(scene, dataclasses.replace(CFG, framed_beyond_range=False)).verdict == ("real",)
    v = verdicts_of(scene)
    assert v.verdict == ("reflected",) and v.plane_index[0] == -1
    assert np.isnan(v.margin_m[0]) and np.isnan(v.point_m[0]).all()
    # a glass that returns nothing at all is left alone: a body too near the camera looks the same
    assert verdicts_of(beyond_range_mirror_scene(with_floor=False)).verdict == ("real",)


def test_a_head_too_near_to_return_depth_is_not_a_mirror_beyond_the_range() -> None:
    # a head 0.45 m from the camera (under the sensor's 0.5 m) before a chair and the room: its
    # blob without depth is closed in by nearer surfaces at once, none of it at the far limit
    head_m, quads = (0.0, 0.05, 0.45), [wall_z(3.0, (-4.0, 4.0), (-1.5, 1.2)), floor_y(1.2, (-4.0, 4.0), (0.5, 3.0))]
    quads += [*cuboid((0.3, 0.6, 2.2), (0.5, 1.2, 0.5)), *cuboid(head_m, (0.2, 0.25, 0.2))]
    scene = build_scene(quads, [[0], [1]], [])
    box = color_box(cuboid_corners(head_m, (0.26, 0.3, 0.2)), scene.color_intrinsics, scene.color_from_depth)
    scene = dataclasses.replace(scene, depth_mm=np.where(scene.depth_mm < 500, 0, scene.depth_mm).astype(np.uint16),
                                boxes=box[None])
    v = verdicts_of(scene)
    assert v.verdict == ("real",) and v.point_m[0, 2] > 1.5  # the chair
    assert verdicts_of(scene, dataclasses.replace(CFG, framed_beyond_range_far_fraction=0.0)).verdict == ("reflected",)


def test_a_mirror_cut_off_by_the_top_of_the_picture_is_closed_by_the_border() -> None:
    scene = framed_mirror_scene(with_frame=True, hole_y_m=0.6, center_m=(0.0, -1.0))
    assert verdicts_of(scene).verdict == ("reflected",)
    assert verdicts_of(scene, NO_BORDER).verdict == ("real",)


def test_a_person_seen_through_a_doorway_cut_off_by_the_top_of_the_picture_is_real() -> None:
    # the doorway's jambs close the region on the left and right and the top of the picture cuts it
    # off, but the floor of the next room runs on through the door to the bottom of the picture
    jambs = [wall_z(4.0, (-4.0, -1.4), (-3.0, 1.2)), wall_z(4.0, (-0.4, 4.0), (-3.0, 1.2))]  # to the top
    quads = [*jambs, floor_y(1.2, (-4.0, 4.0), (0.5, 8.0)), wall_z(8.0, (-6.0, 6.0), (-6.0, 3.0), "other")]
    scene = build_scene(quads, [[0, 1]], [(-0.9, 0.35, 5.0)])
    assert verdicts_of(scene, dataclasses.replace(CFG, opening_check=False)).verdict == ("reflected",)  # behind the wall
    v = verdicts_of(scene)
    assert v.verdict == ("real",) and v.plane_index[0] == 0  # the opening check, and no frame


def test_a_person_at_the_side_of_the_picture_in_the_open_room_is_real() -> None:
    v = verdicts_of(framed_mirror_scene(with_frame=False, hole_x_m=0.35, center_m=(1.6, 0.0)))
    assert v.verdict == ("real",) and v.plane_index[0] == 0


def test_the_same_person_standing_in_the_open_room_is_real() -> None:
    v = verdicts_of(framed_mirror_scene(with_frame=False))  # the background is the room: no frame
    assert v.verdict == ("real",) and v.plane_index[0] == 0


@pytest.mark.parametrize("kernel", [True, False])
def test_a_reflection_seen_past_the_real_person_in_front_looks_past_them(kernel: bool) -> None:
    # a wide mirror in the wall at z 3; the real person at z 2.2 stands in front of it and hides part
    # of their own reflection (z 4): the reflection's box holds more of the real person than needed
    # to make them its near mode. The real person's box owns that surface; the reflection looks past.
    wall = [wall_z(3.0, (-3.0, 3.0), (-1.5, -1.0)), wall_z(3.0, (-3.0, 3.0), (0.9, 1.5)),
            wall_z(3.0, (-3.0, -1.5), (-1.0, 0.9)), wall_z(3.0, (1.0, 3.0), (-1.0, 0.9))]
    virtual_room = [wall_z(6.5, (-6.0, 6.0), (-3.0, 3.0), "other")]
    scene = build_scene(wall + virtual_room, [[0, 1, 2, 3]], [(-0.5, 0.2, 2.2), (-0.4, 0.2, 4.0)])
    v = verdicts_of(scene, kernel=kernel)
    assert v.verdict == ("real", "reflected")
    assert v.point_m[1][2] == pytest.approx(3.85, abs=0.01)
    alone = verdicts_of(scene, dataclasses.replace(CFG, claim_overlaps=False, mode_min_width_m=0.0), kernel=kernel)
    assert alone.verdict == ("real", "real") and alone.point_m[1][2] == pytest.approx(2.05, abs=0.01)
    # the real person's share of that box is a 6 cm sliver: the width rule alone passes over it too
    thin = verdicts_of(scene, dataclasses.replace(CFG, claim_overlaps=False), kernel=kernel)
    assert thin.verdict == ("real", "reflected")


@pytest.mark.parametrize("kernel", [True, False])
def test_a_real_persons_loose_box_that_holds_their_whole_body_takes_it_from_a_reflection_box(kernel: bool) -> None:
    # the real person 1.5 m before a mirror in the wall at 3 m hides most of their reflection; the
    # detector's box of the real person is loose (40 px each side), so the body is a smaller share
    # of its pixels than of the reflection's box, which keeps it as its point and is judged real
    # with it. Both real, the real person's box holding the whole body: the reflection's box looks
    # past it, and the frame is judged again.
    scene, real, reflection = mirror_room(real_person=(-0.25, 0.2, 1.5), wall_z_m=3.0)
    boxes = scene.boxes.copy()
    boxes[real] += np.array([-40.0, -40.0, 40.0, 40.0], np.float32)
    scene = dataclasses.replace(scene, boxes=boxes)
    v = verdicts_of(scene, kernel=kernel)
    assert v.verdict[real] == "real" and v.verdict[reflection] == "reflected"
    assert v.point_m[reflection][2] == pytest.approx(4.35, abs=0.01)
    kept = verdicts_of(scene, dataclasses.replace(CFG, claim_handover=False), kernel=kernel)
    assert kept.verdict[reflection] == "real" and kept.point_m[reflection][2] == pytest.approx(1.35, abs=0.01)


@pytest.mark.parametrize("kernel", [True, False])
def test_a_second_box_of_an_image_that_looked_past_it_onto_the_frame_takes_its_point_back(kernel: bool) -> None:
    # the detector's second box over the image's left half and the mirror's left bar: the image's
    # box owns the body, the second box looks past it and finds only a speck of the bar, in front
    # of every wall; it takes back the body and is closed in by the frame (seed 5151's h04)
    scene = framed_mirror_scene(with_frame=True)
    corners = np.array([[x, y, 2.5] for x in (-0.36, 0.02) for y in (-0.3, 0.5)])
    second = color_box(corners, scene.color_intrinsics, scene.color_from_depth).astype(np.float32)
    scene = dataclasses.replace(scene, boxes=np.stack([scene.boxes[0], second]))
    v = verdicts_of(scene, kernel=kernel)
    assert v.verdict == ("reflected", "reflected") and v.point_m[1][2] == pytest.approx(3.85, abs=0.01)
    kept = verdicts_of(scene, dataclasses.replace(CFG, claim_take_back=False), kernel=kernel)
    assert kept.verdict == ("reflected", "real") and kept.point_m[1][2] == pytest.approx(2.5, abs=0.01)


def test_l_shaped_room_person_in_the_other_arm_is_real() -> None:
    # arm 1: x -3..1, z 0..6 (the camera's); arm 2 opens to the right at its far end: x 1..5,
    # z 3..6. Arm 1's right wall x = 1 (z 0..3) is seen; a person in arm 2 at x 1.4, z 5.5 is
    # behind that wall's infinite plane, but the line of sight passes beyond the wall's end.
    quads = [
        wall_z(6.0, (-3.0, 5.0), (-1.5, 1.5)),  # far wall, shared by both arms
        wall_x(1.0, (0.0, 3.0), (-1.5, 1.5)),  # arm 1's right wall
        wall_x(-3.0, (0.0, 6.0), (-1.5, 1.5)),  # arm 1's left wall
    ]
    scene = build_scene(quads, [[0], [1], [2]], [(1.4, 0.2, 5.5)])
    assert scene.planes[1].signed_distance_m(np.array([1.4, 0.2, 5.35])) == pytest.approx(-0.4)
    v = verdicts_of(scene)
    assert v.verdict == ("real",) and v.verdict_infinite == ("reflected",)
    assert v.plane_index[0] == 0 and v.margin_m[0] == pytest.approx(0.65, abs=0.01)


def test_reflection_box_overlapping_the_wall_around_a_small_mirror() -> None:
    # the mirror (x -0.1..0.1, y -0.3..0.3) is narrower than the reflected person's box, so the
    # box also holds wall pixels, nearer than the reflection: plane inliers must not win the mode
    wall = [
        wall_z(3.0, (-3.0, 3.0), (-1.5, -0.3)), wall_z(3.0, (-3.0, 3.0), (0.3, 1.5)),
        wall_z(3.0, (-3.0, -0.1), (-0.3, 0.3)), wall_z(3.0, (0.1, 3.0), (-0.3, 0.3)),
        wall_z(7.0, (-6.0, 6.0), (-3.0, 3.0), "other"),
    ]
    scene = build_scene(wall, [[0, 1, 2, 3]], [(0.0, 0.0, 4.5)])
    v = verdicts_of(scene)
    assert v.verdict == ("reflected",)
    assert v.point_m[0][2] == pytest.approx(4.35, abs=0.01)
    # without the plane-inlier exclusion the wall around the mirror is the near mode
    plain = verdicts_of(scene, dataclasses.replace(CFG, exclude_plane_pixels=False))
    assert plain.verdict == ("real",) and plain.point_m[0][2] == pytest.approx(3.0, abs=0.01)


def test_mirror_above_a_strip_of_wall_counts_with_full_height_walls() -> None:
    # the mirror fills the view above a 20 cm strip of wall (a vanity mirror over a backsplash):
    # the wall's inlier rectangle is the strip, which the line of sight passes far above
    quads = [wall_z(3.0, (-4.0, 4.0), (0.5, 0.7)), wall_z(6.5, (-8.0, 8.0), (-5.0, 5.0), "other")]
    scene = build_scene(quads, [[0]], [(0.0, -0.3, 4.5)])
    v = verdicts_of(scene)
    assert v.verdict == ("reflected",) and v.margin_m[0] == pytest.approx(-1.35, abs=0.01)
    rectangle = verdicts_of(scene, dataclasses.replace(CFG, walls_full_height=False))
    assert rectangle.verdict == ("real",) and rectangle.verdict_infinite == ("reflected",)


def test_real_person_standing_against_the_wall_is_not_reflected() -> None:
    # back 5 cm from the wall: the near face is 0.35 m in front, far beyond the margin
    scene = build_scene([wall_z(3.0, (-3.0, 3.0), (-1.5, 1.5))], [[0]], [(0.0, 0.1, 2.8)])
    v = verdicts_of(scene)
    assert v.verdict == ("real",) and v.margin_m[0] == pytest.approx(0.35, abs=0.01)


# --- the reference point ---------------------------------------------------------------------

def test_near_mode_ignores_background_seen_through_legs_and_arms() -> None:
    # a person of thin parts (two legs, two arms, a narrow torso) at z 2, a wall at z 4 behind;
    # most of the box is the wall, but the person is the first strong mode
    parts = [((-0.15, 0.5, 2.0), (0.1, 0.8, 0.2)), ((0.15, 0.5, 2.0), (0.1, 0.8, 0.2)),
             ((0.0, -0.3, 2.0), (0.2, 0.8, 0.2)), ((-0.28, -0.35, 2.0), (0.06, 0.6, 0.1)),
             ((0.28, -0.35, 2.0), (0.06, 0.6, 0.1))]
    quads = [wall_z(4.0, (-4.0, 4.0), (-3.0, 3.0))]
    for center, size in parts:
        quads += cuboid(center, size)
    depth, color = Intrinsics.kinect2_depth(), Intrinsics.kinect2_color()
    color_from_depth = Transform.kinect2_color_from_depth()
    depth_mm, _ = render(quads, depth)
    registration = registration_for(depth, color, color_from_depth)
    box = color_box(np.array([[-0.31, -0.75, 1.9], [0.31, 0.9, 1.9]]), color, color_from_depth)
    points, _ = registration.box_points(depth_mm, box)
    background = np.abs(points[:, 2] - 4.0) < 0.01
    assert background.mean() > 0.5  # the wall really is most of the box
    assert np.median(points[:, 2]) == pytest.approx(4.0, abs=0.01)  # a plain median fails
    point = reference_point(points, CFG)
    assert point is not None and point[2] == pytest.approx(1.9, abs=0.02)
    assert abs(point[0]) < 0.1


def test_a_thin_bar_in_front_is_passed_over_for_the_person_behind() -> None:
    # a box at the edge of a mirror: the frame's upright bar (5 cm wide) at 1.3 m, as many points as
    # the reflected person (45 cm wide) at 4 m; the nearest strong mode is the bar
    rng = np.random.default_rng(3)
    bar = np.column_stack([rng.uniform(0.25, 0.30, 500), rng.uniform(-0.8, 0.8, 500), rng.normal(1.3, 0.005, 500)])
    person = np.column_stack([rng.uniform(-0.2, 0.25, 500), rng.uniform(-0.8, 0.8, 500), rng.normal(4.0, 0.02, 500)])
    point = reference_point(np.vstack([bar, person]), CFG)
    assert point is not None and point[2] == pytest.approx(4.0, abs=0.05)
    off = reference_point(np.vstack([bar, person]), dataclasses.replace(CFG, mode_min_width_m=0.0))
    assert off is not None and off[2] == pytest.approx(1.3, abs=0.05)
    alone = reference_point(bar, CFG)  # no wider mode behind it: the bar, not `unknown`
    assert alone is not None and alone[2] == pytest.approx(1.3, abs=0.05)
    # the person behind spread over half a metre of depth (a reflection seen at an angle): each of
    # their 5 cm bins holds a tenth of them, under 0.6 of the bar's one bin; behind the bar they are
    # the strong mode of what is left
    deep = np.column_stack([rng.uniform(-0.2, 0.25, 500), rng.uniform(-0.8, 0.8, 500), rng.uniform(3.5, 4.0, 500)])
    point = reference_point(np.vstack([bar, deep]), CFG)
    assert point is not None and 3.5 < point[2] < 4.0


def test_the_kernel_and_numpy_pass_a_bar_alike_and_not_at_the_side_of_the_picture() -> None:
    # depth camera = color camera: a box's pixels are its depth pixels. A mirror frame's bar (12 px,
    # 4 cm at 1.3 m) in front of a reflection spread over 3.6-4.6 m (the image seen at an angle: each
    # 5 cm bin holds under 0.6 of the bar's one): behind the bar, the reflection is the strong mode. At the picture's side
    # (the box runs past the field of view) a thin strip may be all of a person: it stays.
    k = Intrinsics.kinect2_depth()
    registration = registration_for(k, k, Transform.identity())
    depth = np.zeros((k.height, k.width), np.uint16)
    rows = slice(100, 300)
    for c0 in (200, 0):
        depth[:] = 0
        depth[rows, c0:c0 + 60] = np.linspace(3600, 4600, 60, dtype=np.uint16)[None, :]
        depth[rows, c0 + 30:c0 + 42] = 1300
        box = np.array([max(c0 - 0.5, 0.0), 99.5, c0 + 59.5, 299.5])
        walls = WallSet.from_planes((), CFG)
        fast, _ = _kernel_point(depth, box, None, walls, registration, CFG)
        slow, _ = _numpy_point(depth, box, None, walls, registration, CFG)
        np.testing.assert_allclose(fast, slow, atol=1e-5)
        if c0:
            assert 3.6 < fast[2] < 4.6
        else:
            assert fast[2] == pytest.approx(1.3, abs=0.01)


def test_a_plane_leaves_out_only_the_points_within_its_extent() -> None:
    # a wall at z 3 seen from x -1.0 to -0.2 (its fitted extent); a surface 5 cm behind its line
    # at x 0.8..1.2, past the extent by more than the tolerance (a reflection behind a wardrobe door
    # near the wall's line, a person in line with a wall that has ended): not the wall's, in the
    # kernel and in numpy; along the infinite plane (the old band test) it vanishes
    k = Intrinsics.kinect2_depth()
    registration = registration_for(k, k, Transform.identity())
    depth = np.zeros((k.height, k.width), np.uint16)
    z_m = 3.05
    c0, c1 = (int(k.fx * x / z_m + k.cx) for x in (0.8, 1.2))
    depth[150:250, c0:c1] = int(z_m * 1000)
    extent = np.array([[-1.0, -1.0, 3.0], [-0.2, -1.0, 3.0], [-0.2, 1.0, 3.0], [-1.0, 1.0, 3.0]])
    wall = Plane("wall", np.array([0.0, 0.0, -1.0]), 3.0, extent.mean(axis=0), 5000, 0.005,
                 np.zeros(depth.shape, bool), extent)
    box = np.array([c0 - 0.5, 149.5, c1 - 0.5, 249.5])
    infinite = dataclasses.replace(CFG, plane_band_in_extent=False)
    for cfg, kept in ((CFG, True), (infinite, False)):
        walls = WallSet.from_planes((wall,), cfg)
        fast, _ = _kernel_point(depth, box, None, walls, registration, cfg)
        slow, _ = _numpy_point(depth, box, None, walls, registration, cfg)
        np.testing.assert_allclose(fast, slow, atol=1e-5)
        if kept:
            assert fast[2] == pytest.approx(z_m, abs=0.01)
        else:
            assert np.isnan(fast).all()
    # inside the extent the band still takes the wall's own unmasked pixels
    c0, c1 = (int(k.fx * x / z_m + k.cx) for x in (-0.8, -0.4))
    depth[:] = 0
    depth[150:250, c0:c1] = int(z_m * 1000)
    fast, _ = _kernel_point(depth, np.array([c0 - 0.5, 149.5, c1 - 0.5, 249.5]), None,
                            WallSet.from_planes((wall,), CFG), registration, CFG)
    assert np.isnan(fast).all()


def test_reference_point_degenerate_inputs() -> None:
    assert reference_point(np.zeros((0, 3)), CFG) is None
    assert reference_point(np.full((100, 3), np.nan), CFG) is None
    few = np.tile([0.0, 0.0, 2.0], (CFG.min_points - 1, 1))
    assert reference_point(few, CFG) is None
    with_nan = np.vstack([np.tile([0.1, 0.2, 2.0], (50, 1)), np.full((10, 3), np.nan)])
    np.testing.assert_allclose(reference_point(with_nan, CFG), [0.1, 0.2, 2.0], atol=1e-6)


def test_too_few_points_nan_boxes_and_empty_depth_are_unknown() -> None:
    scene, real, reflection = mirror_room()
    boxes = np.vstack([
        scene.boxes,
        [[5000, 5000, 5100, 5200]],  # outside the color image
        [[np.nan, 10, 50, 60]],  # nan
        [[700, 400, 701, 401]],  # one color pixel: a depth pixel or none, < min_points
        [[800, 600, 700, 500]],  # x1 < x0
    ])
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    v = classify_frame(scene.depth_mm, boxes, scene.planes, registration, CFG)
    assert v.verdict == ("real", "reflected", "unknown", "unknown", "unknown", "unknown")
    assert np.isnan(v.margin_m[2:]).all() and np.isnan(v.point_m[2:]).all()
    assert list(v.plane_index[2:]) == [-1] * 4
    empty = classify_frame(np.zeros_like(scene.depth_mm), scene.boxes, scene.planes, registration, CFG)
    assert empty.verdict == ("unknown", "unknown")


def test_reflection_in_a_mirror_that_returns_no_depth_is_reflected_when_the_layout_says_wall() -> None:
    scene, real, reflection = mirror_room()
    depth_mm = scene.depth_mm.copy()
    depth_mm[depth_mm > 3050] = 0  # the mirror returns nothing
    whole_wall, _ = render([wall_z(3.0, (-3.0, 3.0), (-1.5, 1.5))], scene.depth_intrinsics)
    wall = (whole_wall > 0) & ~((depth_mm > 0) & (depth_mm < 2900))  # the U-Net: a wall mirror is wall
    layout = np.stack([wall, np.zeros_like(wall), np.zeros_like(wall)]).astype(np.float32)
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    v = classify_frame(depth_mm, scene.boxes, scene.planes, registration, CFG, layout=layout)
    assert v.verdict[real] == "real" and v.verdict[reflection] == "reflected"
    assert np.isnan(v.margin_m[reflection]) and np.isnan(v.point_m[reflection]).all()
    assert v.pair_index[reflection] == -1 and v.plane_index[reflection] == 0  # the wall holding it
    no_image = dataclasses.replace(CFG, mirror_image_check=False)  # the check below would take it
    without_layout = classify_frame(depth_mm, scene.boxes, scene.planes, registration, no_image)
    assert without_layout.verdict[reflection] == "unknown"
    # half-size layout heat maps work the same (windows are scaled)
    half = layout[:, ::2, ::2]
    assert classify_frame(depth_mm, scene.boxes, scene.planes, registration, CFG, layout=half).verdict == v.verdict
    off = dataclasses.replace(no_image, no_depth_on_wall_fraction=0.0)
    assert classify_frame(depth_mm, scene.boxes, scene.planes, registration, off, layout=layout).verdict[reflection] == "unknown"


def test_a_person_beyond_range_before_a_far_wall_beyond_range_is_unknown_not_reflected() -> None:
    # an L-shaped room: a side wall on the left, seen and fitted; to the right the other arm, whose
    # far wall (6 m) and the person in front of it (5 m) lie beyond the sensor's range. The layout
    # calls that region wall, and the person's box has no depth: the no-depth-on-wall rule would
    # take it for a mirror, but no fitted wall holds the box
    quads = [wall_x(-1.5, (0.5, 4.0), (-1.5, 1.5)), wall_z(4.0, (-1.5, 0.0), (-1.5, 1.5)),
             wall_z(6.0, (0.0, 4.0), (-1.5, 1.5))]
    scene = build_scene(quads, [[0], [1]], [(-0.6, 0.2, 2.0), (1.2, 0.2, 5.0)])
    depth_mm = scene.depth_mm.copy()
    depth_mm[depth_mm > 4500] = 0  # the sensor's range
    layout_wall = (scene.depth_mm > 0) & ((depth_mm == 0) | (depth_mm > 3900))  # walls, the far one too
    layout = np.stack([layout_wall, np.zeros_like(layout_wall), np.zeros_like(layout_wall)]).astype(np.float32)
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    v = classify_frame(depth_mm, scene.boxes, scene.planes, registration, CFG, layout=layout)
    assert v.verdict == ("real", "unknown")
    # the same far wall, fitted (as if within range around the box), holds the box: reflected
    far = build_scene(quads, [[0], [1], [2]], [(-0.6, 0.2, 2.0), (1.2, 0.2, 5.0)]).planes[2]
    held = classify_frame(depth_mm, scene.boxes, (*scene.planes, far), registration, CFG, layout=layout)
    assert held.verdict == ("real", "reflected") and held.plane_index[1] == 2


def test_no_depth_mirror_with_an_occluder_in_front_of_the_reflection() -> None:
    # as above, plus a vase between the camera and the reflection: the reflection's box then has
    # some depth, all of it the vase's (in front of the wall); the box is still mostly mirror
    x0, x1, y0, y1 = -1.5, 0.5, -1.0, 0.6
    quads = [wall_z(3.0, (-3.0, 3.0), (-1.5, y0)), wall_z(3.0, (-3.0, 3.0), (y1, 1.5)),
             wall_z(3.0, (-3.0, x0), (y0, y1)), wall_z(3.0, (x1, 3.0), (y0, y1)),
             wall_z(6.5, (-6.0, 6.0), (-3.0, 3.0), "other")] + cuboid((-0.44, 0.15, 2.2), (0.12, 0.25, 0.12))
    scene = build_scene(quads, [[0, 1, 2, 3]], [(-0.9, 0.2, 1.5), (-0.9, 0.2, 4.5)])
    depth_mm = scene.depth_mm.copy()
    depth_mm[depth_mm > 3050] = 0
    whole_wall, _ = render([wall_z(3.0, (-3.0, 3.0), (-1.5, 1.5))], scene.depth_intrinsics)
    wall = (whole_wall > 0) & ~((depth_mm > 0) & (depth_mm < 2900))
    layout = np.stack([wall, np.zeros_like(wall), np.zeros_like(wall)]).astype(np.float32)
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    plain = classify_frame(depth_mm, scene.boxes, scene.planes, registration, CFG)
    assert plain.verdict == ("real", "real")  # without the layout the vase decides
    assert plain.point_m[1][2] == pytest.approx(2.14, abs=0.02)
    v = classify_frame(depth_mm, scene.boxes, scene.planes, registration, CFG, layout=layout)
    assert v.verdict == ("real", "reflected") and np.isnan(v.margin_m[1])


# --- judge: rules and margins ----------------------------------------------------------------

def wall_plane(normal, offset, corners) -> Plane:
    return Plane("wall", np.asarray(normal, float), float(offset), np.mean(corners, axis=0), 100,
                 0.0, np.zeros((2, 2), bool), np.asarray(corners, float))


def test_margin_follows_depth_squared() -> None:
    cfg = ClassifyConfig(margin_base_m=0.05, margin_per_m2=0.01)
    np.testing.assert_allclose(behind_margin_m(np.array([0.0, 2.0, 5.0]), cfg), [0.05, 0.09, 0.30])
    # a point 0.2 m behind a wall: reflected at 2 m depth, not at 5 m (noise grows)
    near = wall_plane([0, 0, -1], 1.8, [[-1, -1, 1.8], [1, -1, 1.8], [1, 1, 1.8], [-1, 1, 1.8]])
    far = wall_plane([0, 0, -1], 4.8, [[-3, -3, 4.8], [3, -3, 4.8], [3, 3, 4.8], [-3, 3, 4.8]])
    for plane, z, expected in ((near, 2.0, True), (far, 5.0, False)):
        walls = WallSet.from_planes((plane,), cfg)
        j = judge(np.array([[0.0, 0.0, z]]), walls, cfg)
        assert bool(j.reflected[0]) is expected
        assert j.margin_m[0] == pytest.approx(-0.2)


def test_plane_without_extent_counts_as_infinite() -> None:
    plane = wall_plane([0, 0, -1], 3.0, np.full((4, 3), np.nan))
    walls = WallSet.from_planes((plane,), CFG)
    assert not walls.has_extent[0]
    j = judge(np.array([[5.0, 0.0, 4.0]]), walls, CFG)
    assert j.reflected[0] and j.reflected_infinite[0]


def test_no_wall_planes_gives_unknown() -> None:
    scene, _, _ = mirror_room()
    floor = dataclasses.replace(scene.planes[0], label="floor")
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    v = classify_frame(scene.depth_mm, scene.boxes, (floor,), registration, CFG)
    assert v.verdict == ("unknown", "unknown")


def random_rotation(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_mask_pixels_in_windows_counts_the_union_once() -> None:
    """The kernel behind planes_in_boxes against a painted union: overlapping windows, windows
    past the image's edges, empty ones."""
    rng = np.random.default_rng(1)
    for _ in range(500):
        mask = rng.random((40, 50)) < rng.random()
        windows = []
        for _ in range(int(rng.integers(0, 6))):
            r0, c0 = int(rng.integers(-5, 40)), int(rng.integers(-5, 50))
            windows.append((r0, int(rng.integers(r0, 46)), c0, int(rng.integers(c0, 56))))
        union = np.zeros(mask.shape, bool)
        for r0, r1, c0, c1 in windows:
            union[max(r0, 0):max(r1, 0), max(c0, 0):max(c1, 0)] = True
        counted = mask_pixels_in_windows(mask.view(np.uint8), np.array(windows, np.int64).reshape(-1, 4))
        assert counted == np.count_nonzero(mask & union)


def test_judge_kernel_and_numpy_reference_agree() -> None:
    """The numba judge and the numpy one: same deciding walls, same margins, on points all around
    an L-shaped room (inside and outside extents, behind and in front, both rules)."""
    planes = (
        wall_plane([0, 0, -1], 3.0, [[-3, -1.5, 3], [0.5, -1.5, 3], [0.5, 1.5, 3], [-3, 1.5, 3]]),
        wall_plane([-1, 0, 0], 0.5, [[0.5, -1.5, 3], [0.5, -1.5, 6], [0.5, 1.5, 6], [0.5, 1.5, 3]]),
        wall_plane([0, 0, -1], 6.0, [[0.5, -1.5, 6], [4, -1.5, 6], [4, 1.5, 6], [0.5, 1.5, 6]]),
        wall_plane([1, 0, 0], 3.0, np.full((4, 3), np.nan)),  # no extent: infinite for both rules
        dataclasses.replace(wall_plane([0, -1, 0], 1.2, [[-3, 1.2, 0], [4, 1.2, 0], [4, 1.2, 6], [-3, 1.2, 6]]),
                            label="floor"),
    )
    rng = np.random.default_rng(5)
    points = np.column_stack([rng.uniform(-4, 5, 2000), rng.uniform(-1.5, 1.5, 2000), rng.uniform(0.3, 8, 2000)])
    for rule in ("extent", "infinite"):
        cfg = dataclasses.replace(CFG, rule=rule)
        walls = WallSet.from_planes(planes, cfg)
        fast, slow = judge(points, walls, cfg, kernel=True), judge(points, walls, cfg, kernel=False)
        for field in ("deciding", "deciding_infinite", "reflected", "reflected_infinite"):
            np.testing.assert_array_equal(getattr(fast, field), getattr(slow, field), err_msg=field)
        for field in ("margin_m", "margin_infinite_m"):
            np.testing.assert_allclose(getattr(fast, field), getattr(slow, field), rtol=0, atol=1e-12,
                                       err_msg=field)
        assert 0 < fast.reflected.sum() < len(points)
        if rule == "extent":  # the extents decide some points (else this compares the paper's rule twice)
            assert (fast.deciding != fast.deciding_infinite).sum() > 100


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), x=st.floats(-2.5, 2.5), z=st.floats(1.0, 6.0))
def test_verdicts_do_not_change_when_the_scene_rotates_about_the_camera(seed: int, x: float, z: float) -> None:
    planes = (
        wall_plane([0, 0, -1], 3.0, [[-3, -1.5, 3], [0.5, -1.5, 3], [0.5, 1.5, 3], [-3, 1.5, 3]]),
        wall_plane([-1, 0, 0], 0.5, [[0.5, -1.5, 3], [0.5, -1.5, 6], [0.5, 1.5, 6], [0.5, 1.5, 3]]),
        wall_plane([0, 0, -1], 6.0, [[0.5, -1.5, 6], [4, -1.5, 6], [4, 1.5, 6], [0.5, 1.5, 6]]),
        dataclasses.replace(wall_plane([0, -1, 0], 1.2, [[-3, 1.2, 0], [4, 1.2, 0], [4, 1.2, 6], [-3, 1.2, 6]]),
                            label="floor"),  # gives "up", which must rotate with the scene
    )
    point = np.array([[x, 0.2, z]])
    rotation = random_rotation(seed)
    rotated = tuple(dataclasses.replace(p, normal=rotation @ p.normal, extent_m=p.extent_m @ rotation.T)
                    for p in planes)
    # the margin grows with the depth z, which a rotation about the camera changes: hold it fixed
    cfg = dataclasses.replace(CFG, margin_per_m2=0.0)
    walls = WallSet.from_planes(planes, cfg)
    a = judge(point, walls, cfg)
    # on an extent's edge (hypothesis finds them) float rounding may legitimately differ: skip
    for nudge in ([1e-6, 0, 0], [-1e-6, 0, 0], [0, 0, 1e-6], [0, 0, -1e-6]):
        if not np.allclose(judge(point + nudge, walls, cfg).margin_m, a.margin_m, atol=1e-5, equal_nan=True):
            return
    b = judge(point @ rotation.T, WallSet.from_planes(rotated, cfg), cfg)
    np.testing.assert_allclose(a.margin_m, b.margin_m, atol=1e-9)
    np.testing.assert_allclose(a.margin_infinite_m, b.margin_infinite_m, atol=1e-9)
    if np.all(np.abs(a.margin_m + cfg.margin_base_m) > 1e-6):  # not on the margin either
        assert a.reflected[0] == b.reflected[0]
        assert a.reflected_infinite[0] == b.reflected_infinite[0]


# --- tracker ---------------------------------------------------------------------------------

def test_tracker_keeps_ids_across_frames_and_starts_new_ones() -> None:
    tracker = Tracker(min_iou=0.3, max_age_frames=2)
    a = np.array([[100, 100, 200, 400]], float)
    b = np.array([[600, 100, 700, 400]], float)
    ids0 = tracker.update(0, np.vstack([a, b]))
    ids1 = tracker.update(1, np.vstack([b + 10, a + 10]))  # order swapped, both moved a bit
    assert list(ids1) == [ids0[1], ids0[0]]
    ids2 = tracker.update(2, np.vstack([a + 20, [[1000, 100, 1100, 400]]]))
    assert ids2[0] == ids0[0] and ids2[1] not in ids0
    ids6 = tracker.update(6, b)  # b unseen for 5 frames > max_age: a new track
    assert ids6[0] not in (*ids0, *ids2)


def one_verdict(verdict: str, infinite: str | None = None) -> Verdicts:
    return dataclasses.replace(unknown_verdicts(1), verdict=(verdict,), verdict_infinite=(infinite or verdict,))


def test_smoothing_votes_away_a_single_flipped_frame() -> None:
    box = np.array([[100, 100, 200, 400]], float)
    sequence = ["reflected"] * 4 + ["real"] + ["reflected"] * 2
    for window, expected_fifth in ((5, "reflected"), (0, "real")):
        tracker = Tracker(smooth_window=window)
        out, smoothed = [], []
        for i, verdict in enumerate(sequence):
            ids = tracker.update(i, box)
            judged = tracker.judge(ids, one_verdict(verdict, "real"))
            out.append(judged.verdict[0])
            smoothed.append(bool(judged.smoothed[0]))
            assert judged.verdict_infinite == ("real",)  # the paper's rule stays per frame
        assert out[4] == expected_fifth
        assert out[:4] == ["reflected"] * 4
        assert smoothed == [i == 4 and window > 1 for i in range(len(sequence))]  # marked where it overrode


def test_the_centred_vote_has_no_lag_at_a_tracks_start_and_keeps_the_frames_in_order() -> None:
    # a reflection's track whose first two frames were judged real (the person half in the mirror):
    # the trailing vote keeps the third real too; the centred one sees the frames ahead
    from stages.classify.tracker import CentredVote

    box = np.array([[100, 100, 200, 400]], float)
    scene = mirror_room()[0]

    def run(sequence: list[str]) -> tuple[list[str], list[Frame]]:
        trailing, centred, vote = Tracker(smooth_window=5), Tracker(smooth_window=5, vote=False), CentredVote(2)
        lagging, out = [], []
        for i, verdict in enumerate(sequence):
            lagging.append(trailing.judge(trailing.update(i, box), one_verdict(verdict)).verdict[0])
            ids = centred.update(i, box)
            out += vote.push(scene_frame(scene, i, verdicts=centred.judge(ids, one_verdict(verdict))), ids)
        return lagging, out + vote.flush()

    lagging, out = run(["real", "real"] + ["reflected"] * 6)
    assert lagging == ["real"] * 3 + ["reflected"] * 5
    assert [f.index for f in out] == list(range(8))
    assert [f.verdicts.verdict[0] for f in out] == ["real"] * 2 + ["reflected"] * 6
    assert not any(f.verdicts.smoothed[0] for f in out)
    _, out = run(["reflected"] * 2 + ["real"] + ["reflected"] * 2)  # one flipped frame, voted away
    assert [f.verdicts.verdict[0] for f in out] == ["reflected"] * 5
    assert [bool(f.verdicts.smoothed[0]) for f in out] == [False, False, True, False, False]


def test_the_stage_with_the_centred_vote_gives_every_frame_once_in_order() -> None:
    scene, real, reflection = mirror_room()
    frames = [scene_frame(scene, i) for i in range(6)] + [scene_frame(scene, 3, depth_mm=None)]
    frames += [scene_frame(scene, i, recording="other") for i in range(3)]
    out = list(classify(iter(frames), dataclasses.replace(CFG, smooth_centred=True)))
    assert [(f.recording, f.index) for f in out] == [(f.recording, f.index) for f in frames]
    for frame in out:
        if frame.problems:
            assert frame.verdicts.verdict == ("unknown", "unknown")
        else:
            assert frame.verdicts.verdict[real] == "real" and frame.verdicts.verdict[reflection] == "reflected"
    assert list(out[-1].verdicts.track_id) == [0, 1]  # tracks restart with a new recording


def test_smoothing_that_turns_a_paired_reflection_drops_its_pair() -> None:
    # two tracks side by side: a real person and a box judged their reflection in one frame only
    boxes = np.array([[100, 100, 200, 400], [600, 100, 700, 400]], float)
    tracker = Tracker(smooth_window=5)
    for i in range(4):
        tracker.judge(tracker.update(i, boxes), dataclasses.replace(unknown_verdicts(2), verdict=("real", "real"),
                                                                     verdict_infinite=("real", "real")))
    flipped = dataclasses.replace(unknown_verdicts(2), verdict=("real", "reflected"), verdict_infinite=("real", "real"),
                                  pair_index=np.array([-1, 0], np.int32))
    out = tracker.judge(tracker.update(4, boxes), flipped)
    assert out.verdict == ("real", "real") and out.smoothed.tolist() == [False, True]
    assert out.pair_index.tolist() == [-1, -1]  # no longer a reflection: no pair


def test_track_fill_carries_the_last_known_verdict_of_each_rule_and_marks_it() -> None:
    box = np.array([[100, 100, 200, 400]], float)
    sequence = [("unknown", "unknown"), ("reflected", "reflected"), ("real", "reflected"),
                ("unknown", "unknown"), ("unknown", "unknown")]
    for fill in (True, False):
        tracker = Tracker(fill_unknown=fill)
        out = [tracker.judge(tracker.update(i, box), one_verdict(*pair)) for i, pair in enumerate(sequence)]
        assert out[0].verdict == ("unknown",) and not out[0].from_track[0]  # nothing known yet
        assert [v.verdict[0] for v in out[1:3]] == ["reflected", "real"]
        assert not any(v.from_track[0] for v in out[1:3])
        for v in out[3:]:
            assert v.verdict == (("real",) if fill else ("unknown",))
            assert v.verdict_infinite == (("reflected",) if fill else ("unknown",))
            assert bool(v.from_track[0]) is fill
            assert np.isnan(v.margin_m[0]) and v.plane_index[0] == -1  # no measurement is invented
    other = np.array([[900, 100, 1000, 400]], float)  # a new track has no history to fill from
    tracker = Tracker(fill_unknown=True)
    tracker.judge(tracker.update(0, box), one_verdict("reflected"))
    assert tracker.judge(tracker.update(1, other), one_verdict("unknown")).verdict == ("unknown",)


# --- the stage -------------------------------------------------------------------------------

def scene_frame(scene: Scene, index: int, recording: str = "rec", **changes) -> Frame:
    frame = Frame(
        recording=recording, household="home", index=index, stamp_ns=index * 100, depth_stamp_ns=index * 100,
        depth_mm=scene.depth_mm, color=None, depth_intrinsics=scene.depth_intrinsics,
        color_intrinsics=scene.color_intrinsics, color_from_depth=scene.color_from_depth,
        detections=Detections(scene.boxes, np.full(len(scene.boxes), 0.9, np.float32),
                              ("person",) * len(scene.boxes)),
        planes=scene.planes, timings_ms={"detect": 1.0},
    )
    return dataclasses.replace(frame, **changes)


def test_classify_stage_verdicts_tracks_timings_and_unknown_frames() -> None:
    scene, real, reflection = mirror_room()
    frames = [
        scene_frame(scene, 0),
        scene_frame(scene, 1),
        scene_frame(scene, 2, depth_mm=None),
        scene_frame(scene, 3, planes=None),
        scene_frame(scene, 4, detections=None),
        scene_frame(scene, 0, recording="other"),
    ]
    out = list(classify(iter(frames), ClassifyConfig()))
    assert len(out) == len(frames)
    assert out[0].verdicts.verdict == ("real", "reflected")
    assert list(out[1].verdicts.track_id) == list(out[0].verdicts.track_id)
    assert len(set(out[0].verdicts.track_id)) == 2
    assert out[0].verdicts.pair_index[reflection] == real
    assert out[2].verdicts.verdict == ("unknown", "unknown")
    assert out[2].problems == ("classify: no depth, verdicts unknown",)
    assert out[3].verdicts.verdict == ("unknown", "unknown")
    assert out[3].problems == ("classify: no layout planes, verdicts unknown",)
    assert np.isnan(out[3].verdicts.margin_m).all()
    assert len(out[4].verdicts.verdict) == 0
    assert list(out[5].verdicts.track_id) == [0, 1]  # tracks restart with a new recording
    for frame in out:
        assert frame.timings_ms["classify"] >= 0 and frame.timings_ms["detect"] == 1.0


def test_classify_stage_fills_unknown_from_the_track_where_the_depth_sees_nobody() -> None:
    scene, _, _ = mirror_room()
    blind = np.zeros_like(scene.depth_mm)  # the frame has depth, but none where the people are
    frames = [scene_frame(scene, 0), scene_frame(scene, 1, depth_mm=blind), scene_frame(scene, 2, depth_mm=None)]
    for fill in (True, False):
        out = list(classify(iter(frames), ClassifyConfig(track_fill=fill)))
        assert out[0].verdicts.verdict == ("real", "reflected") and not out[0].verdicts.from_track.any()
        expected = ("real", "reflected") if fill else ("unknown", "unknown")
        assert out[1].verdicts.verdict == expected and out[1].verdicts.verdict_infinite == expected
        assert list(out[1].verdicts.from_track) == [fill, fill]
        assert np.isnan(out[1].verdicts.point_m).all()
        assert out[2].verdicts.verdict == ("unknown", "unknown")  # a frame without depth is not judged
        assert not out[2].verdicts.from_track.any()


def test_classify_stage_prefers_a_tracks_verdict_to_a_mirror_image_and_infers_one_without_it() -> None:
    # what the depth saw of a person in earlier frames beats a coincidence of boxes: the mirror-image
    # check explains only boxes whose track has no verdict yet
    scene, real, reflection = mirror_room()
    no_mirror_depth = np.where(scene.depth_mm > 3050, 0, scene.depth_mm).astype(np.uint16)
    seen_then_not = [scene_frame(scene, 0), scene_frame(scene, 1, depth_mm=no_mirror_depth)]
    out = list(classify(iter(seen_then_not), ClassifyConfig()))
    assert out[1].verdicts.verdict == ("real", "reflected")
    assert out[1].verdicts.from_track[reflection] and np.isnan(out[1].verdicts.point_m[reflection]).all()
    never_seen = list(classify(iter([scene_frame(scene, 0, depth_mm=no_mirror_depth)]), ClassifyConfig()))
    v = never_seen[0].verdicts
    assert v.verdict == ("real", "reflected") and not v.from_track.any() and v.pair_index[reflection] == real
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    none = np.zeros(2, bool)
    judged = classify_frame(no_mirror_depth, scene.boxes, scene.planes, registration, CFG, image_candidates=none)
    assert judged.verdict == ("real", "unknown")


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="rule must be 'extent' or 'infinite'"):
        ClassifyConfig(rule="paper")  # type: ignore[arg-type]


# --- planes that are people ------------------------------------------------------------------

def torso_wall_scene() -> Scene:
    """A wall at z 4; person A at z 2 in front of person B at z 3 (B half hidden behind A); the
    layout called A's front face wall (as a reused layout does where a person now covers pixels
    that had no depth when it was segmented), so the planes stage fitted a "wall" to A's torso."""
    scene = build_scene([wall_z(4.0, (-3.0, 3.0), (-1.5, 1.5))], [[0], [1]],
                        [(0.0, 0.1, 2.0), (0.5, 0.1, 3.0)])
    wall, torso = scene.planes
    return dataclasses.replace(scene, planes=(wall, dataclasses.replace(torso, label="wall")))


def test_wall_plane_fitted_to_a_persons_torso_is_dropped_and_the_person_behind_stays_real() -> None:
    scene = torso_wall_scene()
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    assert planes_in_boxes(scene.planes, scene.boxes, registration, CFG, scene.depth_mm.shape) == {1}
    assert planes_in_boxes(scene.planes, scene.boxes[:0], registration, CFG, scene.depth_mm.shape) == set()
    off = dataclasses.replace(CFG, max_wall_in_boxes_fraction=0.0)
    assert planes_in_boxes(scene.planes, scene.boxes, registration, off, scene.depth_mm.shape) == set()
    # without the check, B (1 m behind A's torso "wall") is flagged; with it, both are real,
    # judged against the true wall, and A's own torso pixels give A's reference point
    before = verdicts_of(scene, off)
    assert before.verdict[1] == "reflected" and before.plane_index[1] == 1
    after = verdicts_of(scene)
    assert after.verdict == ("real", "real")
    assert list(after.plane_index) == [0, 0]
    assert after.point_m[0][2] == pytest.approx(1.85, abs=0.02)  # A's front face
    assert after.margin_m[1] > 1.0  # B's box's near mode, in front of the true wall


def test_wall_partly_inside_a_box_is_kept() -> None:
    # the mirror room's wall is mostly outside the two boxes: still judged against
    scene, real, reflection = mirror_room(real_person=(-0.9, 0.2, 1.5), wall_z_m=3.0)
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    assert planes_in_boxes(scene.planes, scene.boxes, registration, CFG, scene.depth_mm.shape) == set()
    strict = dataclasses.replace(CFG, max_wall_in_boxes_fraction=0.01)  # a wall with >= 1 % in boxes
    assert planes_in_boxes(scene.planes, scene.boxes, registration, strict, scene.depth_mm.shape) == {0}
    assert verdicts_of(scene, strict).verdict == ("unknown", "unknown")  # no wall left


def test_a_box_without_depth_where_a_real_persons_mirror_image_falls_is_that_image() -> None:
    # the mirror returns no depth and there is no layout: nothing of the box says "mirror", but the
    # real person's point mirrored across the wall projects into it, at the size of their box
    scene, real, reflection = mirror_room()
    depth_mm = scene.depth_mm.copy()
    depth_mm[depth_mm > 3050] = 0
    registration = registration_for(scene.depth_intrinsics, scene.color_intrinsics, scene.color_from_depth)
    v = classify_frame(depth_mm, scene.boxes, scene.planes, registration, CFG)
    assert v.verdict[real] == "real" and v.verdict[reflection] == "reflected"
    assert v.pair_index[reflection] == real and v.plane_index[reflection] == 0
    in_front_m = 3.0 - float(v.point_m[real, 2])  # the wall is z = 3 m
    assert v.margin_m[reflection] == pytest.approx(-in_front_m, abs=0.01)
    np.testing.assert_allclose(v.point_m[reflection], v.point_m[real] * [1, 1, 0] + [0, 0, 3.0 + in_front_m],
                               atol=0.01)
    assert v.verdict_infinite[reflection] == "unknown"  # the paper's rule has no such inference
    off = dataclasses.replace(CFG, mirror_image_check=False)
    assert classify_frame(depth_mm, scene.boxes, scene.planes, registration, off).verdict[reflection] == "unknown"
    # a box without depth one box width to the side of where the image falls is not it
    shifted = scene.boxes.copy()
    shifted[reflection, [0, 2]] += scene.boxes[reflection, 2] - scene.boxes[reflection, 0]
    assert classify_frame(depth_mm, shifted, scene.planes, registration, CFG).verdict[reflection] == "unknown"
    # nor a box reaching 0.6 of the image's height above it (IoU 1 / 1.6): a mirror keeps heights
    # (not below: the real person's box runs past the picture's bottom, so the image's is unknown there)
    taller = scene.boxes.copy()
    taller[reflection, 1] -= 0.6 * (scene.boxes[reflection, 3] - scene.boxes[reflection, 1])
    assert classify_frame(depth_mm, taller, scene.planes, registration, CFG).verdict[reflection] == "unknown"
    unchecked = dataclasses.replace(CFG, mirror_image_max_overhang=float("inf"))
    assert classify_frame(depth_mm, taller, scene.planes, registration, unchecked).verdict[reflection] == "reflected"


def test_a_mirror_image_beyond_the_depth_cameras_view_at_the_color_images_side_is_reflected() -> None:
    # the color camera sees wider than the depth camera: a real person's image in a mirror on the
    # right-hand wall falls at the color image's right edge, where no depth pixel projects. The
    # line of sight to it meets the wall where the depth camera does not see, so the wall's fitted
    # extent (what the depth saw) cannot rule the crossing out
    side_wall = wall_x(1.9, (0.5, 5.0), (-1.5, 1.5))
    person, image = (1.3, 0.2, 3.0), (2.5, 0.2, 3.0)
    scene = build_scene([side_wall], [[0]], [person, image])
    color = scene.color_intrinsics
    boxes = scene.boxes.copy()
    boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0, color.width)  # the detector's box stops at the edge
    assert boxes[1, 2] == color.width
    registration = registration_for(scene.depth_intrinsics, color, scene.color_from_depth)
    assert len(registration.box_points(scene.depth_mm, boxes[1])[0]) == 0  # no depth pixel falls in it
    v = classify_frame(scene.depth_mm, boxes, scene.planes, registration, CFG)
    assert v.verdict == ("real", "reflected") and v.pair_index[1] == 0
    assert v.point_m[1, 0] == pytest.approx(2 * 1.9 - v.point_m[0, 0], abs=0.02)


def test_a_second_larger_box_of_an_image_in_a_wardrobe_mirror_is_a_reflection_too() -> None:
    # the wardrobe door of the first test, the image at z 4 in its mirror (the reflected room beyond
    # 4.2 m returns nothing), and a second, larger box of the same image that takes in the door
    # around the mirror (a detector's duplicate): the door is its near mode; without the door's
    # pixels its nearest surface is the image, which the tight box owns. Looking past that "person
    # in front" would leave nothing but the door, and the larger box real; the owner is an image
    # judged in the mirror, so the surface is the larger box's too, whichever box comes first
    door = panel(2.5, (-0.6, 0.6), (-1.0, 1.0), ((-0.3, 0.3), (-0.7, 0.7)))
    scene = beyond_range(clutter_scene(door, (0.0, 0.1, 4.0)), 4.2)
    tight = scene.boxes[0]
    middle, half = (tight[:2] + tight[2:]) / 2, (tight[2:] - tight[:2]) / 2
    larger = np.concatenate([middle - half * [3.0, 1.4], middle + half * [3.0, 1.4]])
    alone = verdicts_of(dataclasses.replace(scene, boxes=larger[None]), NO_FRAME)
    assert alone.verdict == ("real",) and alone.point_m[0, 2] == pytest.approx(2.5, abs=0.05)  # the door
    for boxes in (np.stack([tight, larger]), np.stack([larger, tight])):
        v = verdicts_of(dataclasses.replace(scene, boxes=boxes), CLUTTER)
        assert v.verdict == ("reflected", "reflected")
        assert v.point_m[:, 2] == pytest.approx([3.85, 3.85], abs=0.05)  # the image's front
