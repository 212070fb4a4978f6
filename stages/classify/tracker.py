"""A simple tracker: greedy box-IoU association across frames; verdicts along a track.

Greedy matching on IoU (highest pairs first) is enough for a fixed camera watching a few people;
it needs no scipy. State lives in the `Tracker` object, one per recording.

Along a track, `Tracker.judge` can smooth verdicts (majority of the last n known ones) and fill an
`unknown` verdict from the track's known ones: a person, or a reflection, who walks out of the depth
camera's field of view (the color camera sees wider) or onto no-return pixels stays what they were
judged to be while the depth saw them. The fill counts only earlier frames; a filled verdict is
marked (`Verdicts.from_track`) and keeps no margin, plane or point. `CentredVote` smooths with the
frames after as well, holding frames back (recordings are reprocessed, not streamed).
"""

from __future__ import annotations

import dataclasses
from collections import Counter, deque
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from recordings.frame import Frame, Verdict, Verdicts


def box_iou(a: npt.NDArray[np.floating], b: npt.NDArray[np.floating]) -> npt.NDArray[np.float64]:
    """(N, 4) and (M, 4) boxes x0 y0 x1 y1 -> (N, M) intersection over union (0 for nan boxes)."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)  # NxM
    area_a = np.clip(a[:, 2] - a[:, 0], 0, None) * np.clip(a[:, 3] - a[:, 1], 0, None)
    area_b = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    union = area_a[:, None] + area_b[None, :] - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        iou = np.where(union > 0, inter / union, 0.0)
    return np.nan_to_num(iou, nan=0.0)


@dataclass(slots=True)
class _Track:
    track_id: int
    box: npt.NDArray[np.float64]  # (4,)
    last_frame: int
    verdicts: deque[Verdict] = field(default_factory=deque)  # last known, configured rule
    verdicts_infinite: deque[Verdict] = field(default_factory=deque)  # last known, paper's rule


class Tracker:
    """Assigns track ids to each frame's boxes; call `reset()` between recordings."""

    def __init__(
        self, min_iou: float = 0.3, max_age_frames: int = 5, smooth_window: int = 0, fill_unknown: bool = False,
        vote: bool = True,
    ):
        self.min_iou = min_iou
        self.max_age_frames = max_age_frames
        self.smooth_window = smooth_window
        self.fill_unknown = fill_unknown
        self.vote = vote  # False: the window still serves the fill; a CentredVote smooths later
        self._tracks: list[_Track] = []
        self._next_id = 0

    def reset(self) -> None:
        self._tracks, self._next_id = [], 0

    def update(
        self, frame_index: int, boxes: npt.NDArray[np.floating]
    ) -> npt.NDArray[np.int32]:
        """(N, 4) boxes of frame `frame_index` -> (N,) track ids (new ids for new people)."""
        boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
        self._tracks = [t for t in self._tracks
                        if frame_index - t.last_frame <= self.max_age_frames]
        ids = np.full(len(boxes), -1, np.int32)
        if self._tracks and len(boxes):
            iou = box_iou(np.stack([t.box for t in self._tracks]), boxes)  # TxN
            order = np.argsort(-iou, axis=None)
            used_t, used_d = set(), set()
            for flat in order:
                ti, di = divmod(int(flat), len(boxes))
                if iou[ti, di] < self.min_iou:
                    break
                if ti in used_t or di in used_d:
                    continue
                used_t.add(ti)
                used_d.add(di)
                track = self._tracks[ti]
                track.box, track.last_frame = boxes[di], frame_index
                ids[di] = track.track_id
        for di in np.nonzero(ids < 0)[0]:
            if not np.isfinite(boxes[di]).all():
                continue
            window = max(self.smooth_window, 1)
            track = _Track(self._next_id, boxes[di], frame_index, deque(maxlen=window), deque(maxlen=window))
            self._tracks.append(track)
            ids[di] = track.track_id
            self._next_id += 1
        return ids

    def judged_before(self, track_ids: npt.NDArray[np.int32]) -> npt.NDArray[np.bool_]:
        """(N,) whether each detection's track holds a known verdict from an earlier frame."""
        by_id = {t.track_id: t for t in self._tracks}
        return np.array([bool(by_id[t].verdicts) if t in by_id else False for t in track_ids.tolist()], bool)

    def judge(self, track_ids: npt.NDArray[np.int32], verdicts: Verdicts) -> Verdicts:
        """Record this frame's known verdicts (both rules) on their tracks, then per detection:
        with smooth_window > 1 the majority of its track's last known verdicts (ties keep this
        frame's), marked in `smoothed` where it differs from this frame's; with fill_unknown, an
        `unknown` takes that majority (the last known verdict when not smoothing) and is marked in
        `from_track`. A pair whose reflection or real person the smoothing turned is dropped.
        Returns verdicts with `track_id` set."""
        by_id = {t.track_id: t for t in self._tracks}
        verdict, infinite = list(verdicts.verdict), list(verdicts.verdict_infinite)
        from_track, smoothed = verdicts.from_track.copy(), verdicts.smoothed.copy()
        for i, track_id in enumerate(track_ids.tolist()):
            track = by_id.get(track_id)
            if track is None:
                continue
            if verdict[i] != "unknown":
                track.verdicts.append(verdict[i])
                if self.vote and self.smooth_window > 1:
                    majority = _majority(track.verdicts, verdict[i])
                    smoothed[i] = majority != verdict[i]
                    verdict[i] = majority
            elif self.fill_unknown and track.verdicts:
                verdict[i] = _majority(track.verdicts, track.verdicts[-1])
                from_track[i] = True
            if infinite[i] != "unknown":
                track.verdicts_infinite.append(infinite[i])
            elif self.fill_unknown and track.verdicts_infinite:
                infinite[i] = _majority(track.verdicts_infinite, track.verdicts_infinite[-1])
        return dataclasses.replace(
            verdicts, verdict=tuple(verdict), verdict_infinite=tuple(infinite),
            pair_index=_kept_pairs(verdicts.pair_index, verdict), track_id=np.asarray(track_ids, np.int32),
            from_track=from_track, smoothed=smoothed,
        )


def _kept_pairs(pair_index: npt.NDArray[np.int32], verdict: list[Verdict]) -> npt.NDArray[np.int32]:
    """pair_index less the pairs whose reflection or real person a vote turned (a pair is a
    reflection and the real person it mirrors)."""
    pair = pair_index.copy()
    for i, partner in enumerate(pair.tolist()):
        if partner >= 0 and (verdict[i] != "reflected" or verdict[partner] != "real"):
            pair[i] = -1
    return pair


class CentredVote:
    """Offline smoothing along tracks: each frame's own verdicts (not those filled from the track)
    become the majority of their track's own verdicts within `half` frames either side (ties keep
    this frame's), marked in `smoothed`. Frames are held back until `half` frames later have come
    (or `flush`); they come out in order."""

    def __init__(self, half: int):
        self.half = half
        self._pending: deque[tuple[npt.NDArray[np.int32] | None, Frame]] = deque()
        self._own: dict[int, dict[int, Verdict]] = {}  # track id -> frame index -> own verdict

    def push(self, frame: Frame, track_ids: npt.NDArray[np.int32] | None) -> list[Frame]:
        """Hold this frame (its `verdicts` this frame's, track ids set); returns the frames whose
        window is complete now, voted."""
        assert frame.verdicts is not None
        if track_ids is not None:
            for i, track_id in enumerate(track_ids.tolist()):
                if frame.verdicts.verdict[i] != "unknown" and not frame.verdicts.from_track[i]:
                    self._own.setdefault(track_id, {})[frame.index] = frame.verdicts.verdict[i]
        self._pending.append((track_ids, frame))
        ready = []
        while self._pending and self._pending[0][1].index <= frame.index - self.half:
            ready.append(self._voted(*self._pending.popleft()))
        return ready

    def flush(self) -> list[Frame]:
        """Every frame still held, voted on what has come; the vote starts afresh (a new recording)."""
        ready = [self._voted(*entry) for entry in self._pending]
        self._pending.clear()
        self._own.clear()
        return ready

    def _voted(self, track_ids: npt.NDArray[np.int32] | None, frame: Frame) -> Frame:
        verdicts = frame.verdicts
        assert verdicts is not None
        if track_ids is None:
            return frame
        verdict, smoothed = list(verdicts.verdict), verdicts.smoothed.copy()
        for i, track_id in enumerate(track_ids.tolist()):
            own = self._own.get(track_id, {})
            if frame.index not in own or verdicts.from_track[i]:
                continue
            window = [v for k, v in own.items() if abs(k - frame.index) <= self.half]
            majority = _majority(window, verdict[i])
            smoothed[i] = majority != verdict[i]
            verdict[i] = majority
        for track_id, own in list(self._own.items()):  # what no later frame's window reaches
            for k in [k for k in own if k < frame.index - self.half]:
                del own[k]
            if not own:
                del self._own[track_id]
        voted = dataclasses.replace(verdicts, verdict=tuple(verdict), smoothed=smoothed,
                                    pair_index=_kept_pairs(verdicts.pair_index, verdict))
        return dataclasses.replace(frame, verdicts=voted)


def _majority(history: Iterable[Verdict], tie: Verdict) -> Verdict:
    """The most common verdict in `history`; `tie` when two are equally common."""
    (top, top_count), *rest = Counter(history).most_common()
    return top if not rest or rest[0][1] < top_count else tie
