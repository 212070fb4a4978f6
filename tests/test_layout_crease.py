"""The ceiling-crease refinement: a net's ceiling edge a few rows off moves onto the crease in depth."""

from __future__ import annotations

import numpy as np
import pytest

from recordings.frame import LABEL_CEILING, LABEL_WALL, Intrinsics, labels_from_heatmaps
from stages.layout.boxroom import Room, render
from stages.layout.crease import CreaseConfig, refine_ceiling_crease

K = Intrinsics.kinect2_depth()


def small_room() -> tuple[np.ndarray, np.ndarray]:
    """Noisy depth and true labels of a 4 x 3.5 x 2.5 m room, camera level at 1.6 m facing the far
    wall (3.2 m): the ceiling fills the top ~100 rows."""
    camera_from_room = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # right, down, forward
    room = Room((4.0, 3.5, 2.5), (), camera_from_room, np.array([2.0, 0.3, 1.6]))
    depth_mm, labels, _ = render(room, K, np.random.default_rng(3))
    return depth_mm, labels


def heatmaps_of(labels: np.ndarray) -> np.ndarray:
    """Confident heat maps that give `labels` back (other: every map low)."""
    heat = np.full((3, *labels.shape), 0.05, np.float32)
    for channel in range(3):
        heat[channel][labels == channel + 1] = 0.9
    heat[:, labels == 0] = 0.1
    return heat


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
