"""The ceiling-crease refinement: a net's ceiling edge a few rows off moves onto the crease in depth."""

from __future__ import annotations

import numpy as np
import pytest

from recordings.frame import LABEL_CEILING, LABEL_WALL, Intrinsics, labels_from_heatmaps
from stages.layout.boxroom import Box, Room, render
from stages.layout.crease import CreaseConfig, refine_ceiling_crease
from tests.conftest import heatmaps_of

K = Intrinsics.kinect2_depth()


def small_room() -> tuple[np.ndarray, np.ndarray]:
    """Noisy depth and true labels of a 4 x 3.5 x 2.5 m room, camera level at 1.6 m facing the far
    wall (3.2 m): the ceiling fills the top ~100 rows."""
    camera_from_room = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # right, down, forward
    room = Room((4.0, 3.5, 2.5), (), camera_from_room, np.array([2.0, 0.3, 1.6]))
    depth_mm, labels, _ = render(room, K, np.random.default_rng(3))
    return depth_mm, labels


def with_ceiling_edge_moved(labels: np.ndarray, rows: int) -> np.ndarray:
    """The ceiling's lower edge moved down (rows > 0) or up in every column, as a net gets it wrong."""
    moved = labels.copy()
    for j in range(labels.shape[1]):
        column = labels[:, j]
        if column[0] != LABEL_CEILING:
            continue
        edge = int(np.argmax(column != LABEL_CEILING))
        if rows > 0:
            moved[edge:edge + rows, j] = LABEL_CEILING
        else:
            moved[edge + rows:edge, j] = LABEL_WALL
    return moved


def ceiling_errors(labels: np.ndarray, truth: np.ndarray, depth_mm: np.ndarray) -> int:
    valid = depth_mm > 0
    return int((((labels == LABEL_CEILING) != (truth == LABEL_CEILING)) & valid).sum())


@pytest.mark.parametrize("rows", [3, -3, 5])
def test_a_ceiling_edge_a_few_rows_off_moves_onto_the_crease(rows: int) -> None:
    depth_mm, truth = small_room()
    assert 60 < int(np.argmax(truth[:, 256] != LABEL_CEILING)) < 150  # the scene is what it says
    heat = heatmaps_of(with_ceiling_edge_moved(truth, rows))
    before = ceiling_errors(labels_from_heatmaps(heat), truth, depth_mm)
    changed = refine_ceiling_crease(heat, depth_mm)
    after_labels = labels_from_heatmaps(heat)
    assert changed > 0 and before > 5 * K.width // 2
    assert ceiling_errors(after_labels, truth, depth_mm) < 0.1 * before
    # only the band between ceiling and wall changes: the floor is as it was
    assert np.array_equal(after_labels == 2, truth == 2)


def test_an_edge_farther_than_the_band_is_left_to_the_net() -> None:
    depth_mm, truth = small_room()
    heat = heatmaps_of(with_ceiling_edge_moved(truth, 12))
    original = heat.copy()
    assert refine_ceiling_crease(heat, depth_mm, CreaseConfig(band_px=6)) == 0
    assert np.array_equal(heat, original)


def test_a_frame_without_ceiling_or_without_depth_is_untouched() -> None:
    depth_mm, truth = small_room()
    walls = np.where(truth == LABEL_CEILING, LABEL_WALL, truth).astype(np.uint8)
    heat = heatmaps_of(walls)
    assert refine_ceiling_crease(heat, depth_mm) == 0
    heat = heatmaps_of(with_ceiling_edge_moved(truth, 3))
    assert refine_ceiling_crease(heat, np.zeros_like(depth_mm)) == 0


def test_mismatched_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="do not match"):
        refine_ceiling_crease(np.zeros((3, 10, 12), np.float32), np.zeros((10, 11), np.uint16))


def room_with_soffit() -> tuple[np.ndarray, np.ndarray]:
    """The small room with a soffit (a box along the ceiling, 0.3 m deep, its underside at 2.2 m,
    labelled wall) 1.3-1.7 m in front of the camera: the far part of the ceiling shows under it, a
    band that starts below the top row at an occluding edge, not at a crease."""
    camera_from_room = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    soffit = Box((2.0, 1.8, 2.35), (2.0, 0.2, 0.15), 0.0, LABEL_WALL)
    room = Room((4.0, 3.5, 2.5), (soffit,), camera_from_room, np.array([2.0, 0.3, 1.6]))
    depth_mm, labels, _ = render(room, K, np.random.default_rng(4))
    return depth_mm, labels


def with_ceiling_top_moved(labels: np.ndarray, rows: int) -> np.ndarray:
    """The upper edge of a ceiling band that starts below the top row moved down (rows > 0: what
    lies above reaches lower) or up (the ceiling reaches over it)."""
    moved = labels.copy()
    for j in range(labels.shape[1]):
        column = labels[:, j]
        top = int(np.argmax(column == LABEL_CEILING))
        if top == 0:
            continue
        if rows > 0:
            moved[top:top + rows, j] = column[top - 1]
        else:
            moved[top + rows:top, j] = LABEL_CEILING
    return moved


@pytest.mark.parametrize("rows", [3, -3])
def test_the_upper_edge_of_a_ceiling_seen_under_a_soffit_moves_to_where_depth_leaves_its_plane(rows: int) -> None:
    depth_mm, truth = room_with_soffit()
    band = truth[:, 256] == LABEL_CEILING
    top = int(np.argmax(band))
    assert 60 < top and 15 < band.sum() < 40 and truth[top - 1, 256] == LABEL_WALL  # under the soffit
    moved = with_ceiling_top_moved(truth, rows)
    before = ceiling_errors(moved, truth, depth_mm)
    assert before > 2 * K.width
    heat = heatmaps_of(moved)
    refine_ceiling_crease(heat, depth_mm, CreaseConfig(top_edge=False))  # the crease pass alone
    assert ceiling_errors(labels_from_heatmaps(heat), truth, depth_mm) > 0.8 * before
    heat = heatmaps_of(moved)
    refine_ceiling_crease(heat, depth_mm)
    assert ceiling_errors(labels_from_heatmaps(heat), truth, depth_mm) < 0.1 * before


@pytest.mark.parametrize("rows", [3, -3])
def test_the_lower_edge_of_a_ceiling_seen_under_a_soffit_moves_onto_the_crease(rows: int) -> None:
    depth_mm, truth = room_with_soffit()
    moved = truth.copy()
    for j in range(truth.shape[1]):
        column = truth[:, j]
        if not (column == LABEL_CEILING).any():
            continue
        edge = len(column) - int(np.argmax(column[::-1] == LABEL_CEILING))  # first row below the band
        if rows > 0:
            moved[edge:edge + rows, j] = LABEL_CEILING
        else:
            moved[edge + rows:edge, j] = LABEL_WALL
    before = ceiling_errors(moved, truth, depth_mm)
    heat = heatmaps_of(moved)
    refine_ceiling_crease(heat, depth_mm, CreaseConfig(top_edge=False))
    assert ceiling_errors(labels_from_heatmaps(heat), truth, depth_mm) < 0.1 * before
