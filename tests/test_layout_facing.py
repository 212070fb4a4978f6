"""The ceiling-facing check: a band the net calls ceiling that depth shows upright becomes wall."""

from __future__ import annotations

import numpy as np
import pytest

from recordings.frame import LABEL_CEILING, LABEL_FLOOR, LABEL_WALL, Intrinsics, labels_from_heatmaps
from stages.layout.boxroom import Room, render
from stages.layout.facing import FacingConfig, relabel_upright_ceiling
from tests.conftest import heatmaps_of

K = Intrinsics.kinect2_depth()


def room_seen_pitched(pitch_deg: float, seed: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Noisy depth and true labels of a 4 x 3.5 x 2.5 m room, the camera at 1.6 m facing the far
    wall (3.2 m) pitched down by `pitch_deg` (negative: up)."""
    t = np.radians(pitch_deg)
    right, down, forward = [1.0, 0.0, 0.0], [0.0, -np.sin(t), -np.cos(t)], [0.0, np.cos(t), -np.sin(t)]
    room = Room((4.0, 3.5, 2.5), (), np.array([right, down, forward]), np.array([2.0, 0.3, 1.6]))
    depth_mm, labels, _ = render(room, K, np.random.default_rng(seed))
    return depth_mm, labels


def test_a_wall_band_at_the_top_called_ceiling_becomes_wall_again() -> None:
    """Pitched down by 20 deg, the top of the picture is the far wall (as a lintel's face above an
    opening is); a net that calls its top 10 rows ceiling is corrected."""
    depth_mm, truth = room_seen_pitched(20.0)
    assert not (truth == LABEL_CEILING).any() and (truth[:10] == LABEL_WALL).mean() > 0.9
    wrong = truth.copy()
    wrong[:10][truth[:10] == LABEL_WALL] = LABEL_CEILING
    heat = heatmaps_of(wrong)
    changed = relabel_upright_ceiling(heat, depth_mm, K)
    labels = labels_from_heatmaps(heat)
    band = (wrong == LABEL_CEILING) & (depth_mm > 0)
    assert changed >= 0.95 * band.sum()
    assert (labels[band] == LABEL_WALL).mean() > 0.95
    assert np.array_equal(labels == LABEL_FLOOR, truth == LABEL_FLOOR)  # nothing else moves


@pytest.mark.parametrize("pitch_deg", [0.0, 10.0])
def test_a_real_ceiling_is_left_alone(pitch_deg: float) -> None:
    depth_mm, truth = room_seen_pitched(pitch_deg)
    assert (truth[:5] == LABEL_CEILING).mean() > 0.9 and (truth == LABEL_FLOOR).any()
    heat = heatmaps_of(truth)
    original = heat.copy()
    assert relabel_upright_ceiling(heat, depth_mm, K) == 0
    assert np.array_equal(heat, original)


def test_without_a_floor_in_view_nothing_changes() -> None:
    depth_mm, truth = room_seen_pitched(20.0)
    wrong = np.where(truth == LABEL_FLOOR, 0, truth).astype(np.uint8)
    wrong[:10][truth[:10] == LABEL_WALL] = LABEL_CEILING
    assert relabel_upright_ceiling(heatmaps_of(wrong), depth_mm, K) == 0
    with_floor = np.where(wrong == 0, truth, wrong).astype(np.uint8)
    assert relabel_upright_ceiling(heatmaps_of(with_floor), depth_mm, K) > 0
    too_few = FacingConfig(min_floor_samples=10**6)
    assert relabel_upright_ceiling(heatmaps_of(with_floor), depth_mm, K, too_few) == 0


def test_mismatched_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="do not match"):
        relabel_upright_ceiling(np.zeros((3, 10, 12), np.float32), np.zeros((10, 11), np.uint16), K)
