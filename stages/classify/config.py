"""The classify stage's configuration (one frozen dataclass, a docstring under each field)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True, slots=True)
class ClassifyConfig:
    """How a detection's 3D point is found and judged against the wall planes."""

    rule: Literal["extent", "infinite"] = "extent"
    """`extent`: a wall counts only if the line of sight to the person crosses it within its
    extent (people in the other arm of an L-shaped room or beyond a door's plane stay real);
    `infinite`: the paper's rule, every wall plane infinite. Both are always computed; this picks
    which one fills `verdict` (the other is `verdict_infinite` = always the paper's)."""
    plane_labels: tuple[str, ...] = ("wall",)
    """Plane labels a person can be behind (mirrors hang on walls). Add e.g. "clutter" when the
    planes stage also fits planar furniture fronts (wardrobe mirrors hang on those); only
    "wall" planes get the full-height extent, others their inliers' rectangle."""
    margin_base_m: float = 0.08
    """Behind-the-wall margin at zero depth: plane fit error plus the person's front surface."""
    margin_per_m2: float = 0.005
    """Growth of the margin with depth z (metres): margin = base + this * z**2, following the
    sensor's depth noise, which grows with the square of the depth."""
    extent_tolerance_m: float = 0.15
    """How far outside a plane's inlier rectangle the line of sight may cross it and still count
    (segmentation and fitting shave a wall's edges). 0.25 m for session 7's 6000-step layout net,
    whose walls were shaved more; 0.15 m since its 12000-step successor (a real person just past a
    side wall's end came within 0.25 m of the wall's fuller extent)."""
    walls_full_height: bool = True
    """Extent rule: a (near-)vertical "wall" plane's extent is its inliers' horizontal span at any
    height (walls stand floor to ceiling, and the wall around a big mirror may show only as a
    strip below it); False: the inliers' in-plane rectangle. Up is the floor's normal (else the
    ceiling's, else the camera's -y)."""
    claim_overlaps: bool = True
    """Two overlapping boxes whose reference points are one surface (within mode_half_width_m in
    depth): the box where it is the larger share of the pixels keeps it; the other looks past it,
    leaving out those pixels of the first box (a reflection seen past the real person in front of the
    mirror, a person behind another). If nothing is left, its first reference point stands. The
    clutter check's second look (without the surface's pixels) looks past an overlapping box's
    person too: a real person in front of a wardrobe door hiding part of its mirror is not what the
    mirror shows (seed 5757's h07, session 12)."""
    claim_handover: bool = True
    """claim_overlaps, a second look: where both boxes were judged real and the box that looked
    past the other holds more of the surface (claim_handover_margin), the surface is its person
    and the other box looks past it instead, and the frame is judged again: a real person's loose
    box holding their whole body, and a reflection's box over part of it that kept the body as its
    point (two boxes of one image: the holder is judged reflected, nothing changes). Session 15,
    tuning sets: 7979 94.5 -> 97.4 % (precision 0.953 -> 0.965), 909 +0.3, 3838 +0.4, 1313 and 4646
    +0.1, the ten others unchanged; real people unchanged on all fifteen. Held-out: 4242 +0.2, 6868
    +0.4, 8484 +0.2, the seven others unchanged, real people unchanged."""
    claim_handover_margin: float = 0.3
    """claim_handover: by this fraction of the surface's pixels in either box."""
    claim_take_back: bool = True
    """claim_overlaps, a second look: a box judged real that looked past a box judged reflected and
    found only a speck there (under min_support_fraction of its window: a bar of the mirror's frame)
    takes back its first reference point, the image's surface, and the frame is judged again: a
    second box of the same image, partly over the first. Session 16: seed 5151 (held out until
    then) 93.5 -> 96.4 % of reflections flagged (a free-standing mirror's image with a second box
    over its left bar), 202 +0.3, 606 and 3434 +0.2, 4242 +0.4, 8484 +0.2, the others unchanged;
    real people unchanged on all 25 sets."""
    min_points: int = 30
    """Fewer valid depth points than this in the box (or in its near mode) -> `unknown`."""
    bin_m: float = 0.05
    """Depth histogram bin width for the near-mode reference point."""
    mode_fraction: float = 0.6
    """A depth mode is strong if its (smoothed) count is at least this fraction of the largest; the
    nearest strong mode is the person. A low fraction lets a small nearer surface win (a mirror's
    frame, a chair back, a wardrobe door's edge); a high one lets the background seen through the legs
    win where it is not a fitted plane (wall and floor pixels are left out before this). Tuning seeds
    101 / 202, reflections flagged: 0.3 -> 58 / 65 %, 0.6 -> 72 / 68 %, 0.85 -> 79 / 70 %; real
    people flagged 0.4 / 0.0 % at 0.3, 0.4 / 0.1 % above. 0.6 is the largest that keeps a person of
    thin parts in front of a wall that fills 59 % of the box (tests/test_classify.py)."""
    mode_min_width_m: float = 0.15
    """A strong mode whose points span less than this across (sqrt(12) x their standard deviation in
    x) is a thin upright bar, a mirror's frame at the edge of the box, not the person: the next
    strong mode is taken, or the thin one when no wider one follows. Seeds 101 / 202 / 505 / 606:
    reflections flagged +2.4 / +4.9 / +4.5 / +0.4 points, real people flagged unchanged (0.10-0.20
    gave within a point of it; requiring the width, with `unknown` when no mode has it, made 3 % more
    detections `unknown`). 0: off. After a thin mode, strength is judged among the points behind
    it (a bar packs its points in one depth bin; a reflection seen at an angle spreads over many, each
    under mode_fraction of the bar's), unless the box runs past the side of the depth image, where a
    person's visible strip may be that thin (session 7, with the layout merge: seeds 101 / 202 / 505 /
    606 flagged +1.0 / +4.0 / +0.3 / +0.4 points, real people flagged unchanged)."""
    mode_half_width_m: float = 0.3
    """Points within this depth of the chosen mode form the person (a body's depth extent)."""
    exclude_plane_pixels: bool = True
    """Leave out box pixels that belong to a fitted plane: its inlier mask, or within
    plane_band_m of it (wall behind a person, floor at the feet, the wall around a mirror, the
    sensor's own glint on a mirror's surface)."""
    plane_band_m: float = 0.1
    """Points this close to any fitted plane (any label) are the plane's, not a person's (a
    person's visible front stands >= ~0.2 m off a wall they lean on). 0: masks only."""
    plane_band_in_extent: bool = True
    """The plane_band_m test holds only inside the plane's extent (grown by
    plane_band_extent_tolerance_m), not along the infinite plane: a reflection seen in a mirror near
    a wall's line can lie on that wall's plane far past where the wall is (behind a wardrobe door at
    a grazing angle), and is no wall. Tuning (reflections flagged): 909 89.1 -> 92.9 % (its h02's
    wardrobe mirror), 202 96.0 -> 97.5, 101 96.6 -> 97.3 (real people 0.8 -> 0.5 %), 808 95.6 -> 95.9,
    1313 95.4 -> 95.6, 606 unchanged, 505 97.0 -> 96.7; precision up on five, down 0.001 on 505.
    Untuned sets: 9001 -4 detections, 7007 +3, 4242 -1, 5151 +1, 6262 +2 (docs/classify_e2e.md)."""
    plane_band_extent_tolerance_m: float = 0.5
    """How far outside a plane's extent the band test still holds (plane_band_in_extent): a wall's
    fitted extent can stop short of a mirror on it (the layout's wall label did not reach it), and
    the glass and wall around the reflection must still go. 0.25 (the judge's extent tolerance):
    101 96.0 % (the wall beside a full-length mirror taken for the person: 4 reflections lost), 909
    93.7; 1.0: 101 97.0, 202 97.2, 909 92.9 %."""
    max_window_pixels: int = 2048
    """A box's depth window is sampled every n-th row and column, with the smallest n that
    keeps it under this many pixels (a near person covers ~50k depth pixels; a few thousand
    give the same mode and median). 0: every pixel."""
    no_depth_on_wall_fraction: float = 0.5
    """A box with little depth of its own (min_support_fraction) whose depth-image area is at
    least this much wall (by the layout) without depth return, and whose corners' lines of sight
    all meet one fitted wall inside its extent (no_depth_wall_tolerance_m), is `reflected`: a mirror that
    returns no depth, which the layout labels wall (a person cannot stand inside a wall); what
    depth it has is an occluder in front. A wall beyond the sensor's range (the far arm of an
    L-shaped room, where a person stands beyond the range too) has no fitted plane: `unknown`.
    0: off (such boxes get `unknown` or the occluder's verdict)."""
    no_depth_wall_tolerance_m: float = 0.05
    """How far outside a wall's extent the lines of sight of a box without depth may meet it and
    still be held by it (no_depth_on_wall_fraction): a mirror's image lies inside the wall around
    the mirror; a person beyond the sensor's range just past a wall's end (the inner corner of an
    L-shaped room) does not."""
    max_wall_in_boxes_fraction: float = 0.9
    """A plane of plane_labels with at least this fraction of its inlier pixels inside the frame's
    person boxes (mapped into the depth image at 3 m) is a person's body, not a wall: dropped
    for this frame (walls and plane-pixel exclusion). A reused layout keeps its wall labels where
    the segmented frame had no depth (a door, a far hall) and a person now stands; the planes
    stage then fits "walls" to torsos. 0: off."""
    opening_check: bool = True
    """Extent rule: a person behind a wall is `real` after all when their surface continues without a
    depth jump (body, feet, the floor they stand on) to the camera's side of that wall: they are seen
    through an opening (an open door, a passage), not in a mirror, whose edge is a depth jump
    (`margin_m` and `plane` still say how far behind which wall). The paper's rule has no such test."""
    opening_step_fraction: float = 0.01
    """Opening check: neighbouring depth pixels belong to one surface when their depths differ by at
    most this fraction of the depth plus opening_step_floor_m (a floor seen at 4.5 m from 2 m up
    changes ~3 cm per pixel row; a mirror's edge jumps by tens of cm)."""
    opening_step_floor_m: float = 0.01
    """See opening_step_fraction."""
    opening_far_step_m: float = 0.15
    """Opening check: a neighbour may also lie farther by up to this much more than the step (the
    floor seen just past the front of a foot or a shin); a step to a nearer surface never may (a
    mirror's edge)."""
    opening_max_pixels: int = 40000
    """Opening check: a walk that visits this many pixels without reaching the camera's side stops
    (the verdict stands)."""
    framed_check: bool = True
    """Extent rule: a person judged `real` against the walls is `reflected` when the region seen
    behind them is closed in on every side by a nearer surface: the walk from their pixels over
    continuing or farther depth (never onto a nearer jump) stays under framed_max_fraction of the
    image and meets nearer pixels (by framed_margin_fraction of the margin) at its top, bottom, left
    and right. That is a mirror's edge, on a wardrobe or a stand as much as on a wall; a real
    person's background is the room, which leads everywhere. The region must hold at least min_support_fraction of the box's area (in depth
    pixels): a speck of a body walled in by nearer furniture is not a mirror's image. Such a verdict
    has plane -1 and margin_m = the frame's mean depth minus the person's."""
    framed_picture_border: bool = True
    """Framed check: the top, left or right border of the picture may close one side of the region
    in place of the frame (a tall or near mirror cut off by the field of view: the frame closes the
    other three sides); the bottom too with framed_picture_bottom. Straight paths from the
    person that meet no jump to a nearer surface rule the frame out before any walk (a real person's
    background leads on over the walls), and a walk that reaches two borders stops: the open room
    (but a bottom corner, framed_picture_corner). Seeds 101 / 202 / 505 / 606: reflections flagged
    +10.7 / 0 / 0 / +21.4 points, real people flagged +2 / 0 / 0 / +1 (a person seen through a
    doorway cut off by the top of the picture with a table in front of their legs; a real person
    whose box reaches into a mirror beside them)."""
    framed_picture_bottom: bool = True
    """Framed check, with framed_picture_border: the bottom border of the picture may close the
    region as well. A free-standing mirror close to a camera pitched down stands with its bottom bar
    below the picture, whose bottom rows see the reflected floor through the glass; a vertical
    mirror maps the floor onto itself, so that floor is at the real floor's depth and only the bars
    and the border close it. (Session 6 kept the bottom open because a person's own floor leads
    there; the floor leads on to the picture's sides as well, and a walk reaching two borders stops.)
    Seed 3535 (looked at, session 12): reflections flagged 52.4 -> 70.2 %; the nine other tuning
    sets unchanged in every figure."""
    framed_picture_corner: bool = True
    """Framed check, with framed_picture_bottom: the bottom and one side of the picture may close
    the region together (the mirror cut off at a bottom corner of the picture: its top bar and one
    side bar close the rest), for a box the depth camera sees enough of (framed_min_seen_fraction).
    Not the top corners: a real person's wall runs on to the top or a side of the picture, and with
    furniture in front and at one side closes like a frame (seed 606: 97 real people flagged with
    any two adjacent borders). Seed 3535: 70.2 -> 89.7 %; the other tuning sets unchanged but 505,
    one real person flagged more (a person half hidden behind another at the picture's bottom right:
    the body in front frames them; docs/classify_e2e.md, session 12)."""
    framed_picture_opposite: bool = True
    """Framed check, with framed_picture_bottom: the top and the bottom of the picture may close the
    region together (a tall free-standing mirror near the camera, cut off above and below: its side
    bars close the rest), for a box the depth camera sees enough of (framed_min_seen_fraction). A
    real person's floor runs on to a side of the picture too. Seed 4646 (held out until session 15,
    a tuning set since): reflections flagged 85.4 -> 96.7 %, real people unchanged; the twelve other
    tuning sets unchanged in every figure but 505 (see framed_min_seen_fraction)."""
    framed_min_seen_fraction: float = 0.5
    """Framed check, framed_picture_corner and framed_picture_opposite: two borders close a region
    only for a box the depth camera sees at least this much of (its depth window over its whole
    area in depth pixels, session 12). A person at the side of the color image, beyond the depth
    camera's narrower view, shows the depth only a strip, whose region is the room at the picture's
    corner (seeds 101 and 3535: 2 and 1 real people flagged). Nor for a box whose reference point
    looked past a real person's (claim_overlaps): that body closes a side like a frame's bar (session
    15: a person half hidden behind another at 505's bottom right corner, and a detector's second
    box of a real person in held-out 1212, each one real person flagged without this)."""
    framed_min_seen_closed_fraction: float = 0.8
    """Framed check: a box the depth camera sees less of than this (its depth window over its whole
    area) runs on past the side of the depth camera's view; a region closed by the frame on every
    side, reaching no border of the picture, is then not its image (an image in that mirror lies
    inside the frame, and the frame is in view): a real person beyond the depth's view beside a
    free-standing mirror, the box's seen part in the glass (seed 5757's h07, 0.74 seen). A region
    that the picture's border closes (the mirror itself runs out of view) still judges. 0: off."""
    framed_beyond_range: bool = True
    """Framed check for a box judged real whose reference point rests on few pixels
    (min_support_fraction: a frame's bar inside the box) and whose depth window mostly returns no
    depth (no_depth_on_wall_fraction): the walk starts from the box's pixels without depth, the
    person put at sensor_range_m, and a region so closed in is a free-standing mirror showing a
    room beyond the sensor's range: `reflected`, plane -1, margin and point null. Seed 7007 (held
    out until session 15, a tuning set since; two households' free-standing mirrors whose images
    lie beyond 4.5 m): reflections flagged 86.8 -> 99.5 %, precision 0.930 -> 0.969, real people
    unchanged; 3434 95.3 -> 97.2 % (precision 0.960 -> 0.967), the twelve other tuning sets
    unchanged in every figure. Synthetic depth stops at 4.5 m; a real Kinect v2 returns farther
    (noisier), and there the framed check proper applies."""
    framed_beyond_range_far_fraction: float = 0.1
    """framed_beyond_range: at least this fraction of the region returns depth (at the sensor's far
    limit: the nearer parts of the room the mirror shows). A body too near the camera to return any
    (under the sensor's 0.5 m) is closed in at once by the nearer surfaces around it."""
    framed_beyond_range_min_m: float = 1.0
    """framed_beyond_range: only for a reference point at least this far; nearer, it is the rim of
    a body too near the camera (the sensor returns nothing under 0.5 m). Seed 5757's h09: a real
    person's rim at 0.51 m flagged without this."""
    sensor_range_m: float = 4.5
    """The depth sensor's range (a Kinect v2's 4.5 m): an image without depth lies beyond it."""
    framed_through_no_depth: bool = True
    """Framed check: pixels without depth belong to the region behind the person (a reflected room
    beyond the sensor's 4.5 m returns nothing, yet lies behind the mirror); the frame is what is
    nearer than the person around both."""
    framed_count_no_depth: bool = True
    """Framed check, with framed_through_no_depth: the region's pixels without depth count towards
    the person's minimal support (min_support_fraction of the box) as well as those with depth, for
    a box whose depth is its own (as framed_picture_opposite: a real person's body in front closes a
    side like a bar). A wide box of an image in a free-standing mirror whose reflected room lies
    beyond the range holds the body in under a fifth of its pixels, the glass's no return in most
    of the rest. Session 16: seed 1212 (held out until then) 95.6 -> 99.6 % of reflections flagged,
    5353 +0.1, the 23 other sets unchanged in every figure (without the own-depth condition 5353
    flagged a real person's second box, which had looked past the person onto the mirror beside)."""
    framed_plug_no_depth: bool = True
    """Framed check, with framed_through_no_depth: a pixel without depth that touches something
    nearer than the frame depth (a dropout in a thin frame bar, the sensor's no-return edge around a
    person standing in front of the mirror) belongs to what it touches, not to the region: the walk
    does not slip out of the frame through it."""
    framed_upright_plane: bool = True
    """Framed check: "in front of the person" is judged against the upright plane through the
    person's point that faces the camera (the room's up from the floor plane), not against one depth:
    on a camera tilted down, an upright frame's bottom bar lies deeper than its top, as deep as the
    reflection when the person stands close to the mirror. Tuning 1313 94.3 -> 95.4 %, 606 91.4 ->
    91.8, 808 95.2 -> 95.6, 909 88.6 -> 89.1, 101 / 202 / 505 unchanged; precision up on five, recall
    unchanged but 101 (-0.001); real people flagged +13 detections over the seven sets, 9 of them
    boxes of a reflection that the matching gives the real person in front of it
    (docs/classify_e2e.md, session 10)."""
    framed_jump_steps: float = 1.0
    """Framed check: a frame pixel is nearer than its neighbour in the region by this many walk
    steps (opening_step_fraction and opening_step_floor_m at that depth). A free-standing mirror's
    bottom bar stands only a few cm in front of the reflected floor just inside it."""
    clutter_check: bool = True
    """With the planes stage's clutter planes (PlanesConfig.fit_clutter): a person judged real whose
    box lies within an upright clutter surface's extent (wardrobe door, cupboard front) and whose
    point, taken again without the surfaces' pixels, is behind it by more than the margin, the line
    of sight crossing it within its extent, is the image in a mirror set in it: `reflected` (plane:
    the surface). Seeds 101 / 202 / 505: reflections flagged +7.4 / +11.1 / +12.0 points, real
    people flagged unchanged; held-out 9001 +1.2."""
    no_depth_in_surface: bool = True
    """Clutter check: a box held by a clutter surface whose reference point lies on that surface
    (the door around the mirror) and whose depth-image area mostly returns no depth
    (no_depth_on_wall_fraction), with too few points off the surface, is `reflected` (plane: the
    surface, margin and point null): a mirror in a door showing a room beyond the sensor's range.
    Likewise a box without any depth of its own (a narrow mirror, the door beside it outside the
    box) that such a surface holds. Tuning seeds 202 / 808: reflections flagged +0.3 / +2.0 points;
    101, 505, 606 and real people unchanged (the first half, session 8)."""
    clutter_extent_tolerance_m: float = 0.05
    """Clutter check: how far outside a surface's extent the line of sight and the box's corners may
    meet it (a person beside a wardrobe is not in its door)."""
    clutter_image_tolerance_m: float = 0.15
    """Clutter check: a box whose depth window (at the surface) lies within the bounding box of the
    surface's pixels in the depth image may meet the surface this far outside its extent (0 or
    under clutter_extent_tolerance_m: off). A door seen at an angle is a trapezoid in the picture: a
    reflection's box, a little larger than the mirror, reaches past the door's far lower corner in
    the plane but not past its pixels; a person beside a door or behind an open panel seen edge-on
    reaches past both (seed 2525's h00). Session 12, tuning sets (reflections flagged): 202 92.9 ->
    98.5 %, 1313 96.6 -> 97.1, 101 96.3 -> 97.3; 606 one real person flagged more (0.3 -> 0.4 %); the
    six others unchanged. 0.15 m everywhere instead: 2525's real people 0.3 -> 0.9 %."""
    framed_margin_fraction: float = 0.75
    """Framed check: the frame stands in front of the person by more than this fraction of the
    behind-the-wall margin (margin_base_m + the sensor's noise at the person's depth): a person
    beside a free-standing mirror has a reflection just behind its frame. Tuning seeds 606 / 808 /
    909: reflections flagged +0.2 / +0.5 / +1.3 points at 0.75 (101, 202, 505 unchanged), real
    people unchanged; at 0.5 the same but 808 +0.6 and one real person's duplicate box more on 505."""
    framed_max_fraction: float = 0.5
    """Framed check: the largest region (fraction of the depth image) that can be a mirror's image
    (a free-standing mirror 1.5 m from the camera fills a third of the picture)."""
    min_support_fraction: float = 0.2
    """A box whose reference point rests on fewer depth pixels than this fraction of its area
    (at that depth) is checked against the layout as above."""
    pair_distance_m: float = 0.5
    """A reflected point mirrored across its plane pairs with a real detection this close."""
    mirror_image_check: bool = True
    """A box still `unknown` (no depth of its own: the color image's sides, beyond the depth
    camera's narrower field of view, or beyond its range) where a real person's mirror image
    across a wall falls is that image: `reflected`, its point the image, its pair that person, its
    margin how far behind the wall the image is. The image is the person's point mirrored across
    the wall (mirror_image_min_front_m in front of it), the line of sight to it meeting the wall
    inside its extent or where the depth camera does not see; it must project into the box, and
    the person's box mirrored at their depth must overlap it by mirror_image_min_iou. Only boxes
    whose track has no verdict yet: a track judged by depth keeps its verdict (track_fill). Tuning
    sets, reflections flagged: 808 95.9 -> 98.2 %, 606 91.8 -> 95.8, 1313 95.6 -> 97.0, 909 92.9 ->
    93.7, 505 96.7 -> 97.6, 101 / 202 unchanged; real people flagged unchanged on all seven
    (docs/classify_e2e.md, session 11)."""
    mirror_image_min_iou: float = 0.3
    """Mirror-image check: IoU of the image's predicted box with the unknown box. The prediction is
    rough (the person's box edges put at their point's depth; a box cut off by an occluder): 0.4
    flagged 808 96.2 % and 1313 95.9 % against 98.2 / 97.0 at 0.3, real people the same."""
    mirror_image_max_overhang: float = 0.5
    """Mirror-image check: the unknown box may reach above or below the image's predicted box by at
    most this fraction of its height (a side the person's box is cut off on is the unknown box's
    own). A mirror in an upright wall keeps heights, and its frame can cut an image short but not
    make it taller than the person it shows; the prediction is rough (an occluder cuts the
    person's box). float("inf"): off."""
    mirror_image_min_front_m: float = 0.3
    """Mirror-image check: the real person stands at least this far in front of the wall."""
    track: bool = True
    """Associate detections across frames (greedy IoU) and fill `track_id`."""
    track_min_iou: float = 0.3
    """Smallest box IoU that continues a track."""
    track_max_age_frames: int = 5
    """A track unseen for more frames than this ends."""
    smooth_window: int = 9
    """Majority vote of the last n known verdicts along a track, this frame's included (0 or 1:
    off; ties keep this frame's; centred on the frame with smooth_centred). Only `verdict`: `verdict_infinite`, the paper's rule, stays per
    frame. Chosen in session 14 on the twelve tuning sets (synthetic recordings at 5 fps), against
    no smoothing: window 5 +30 reflections flagged and 7 real people fewer, window 9 +29 and 16
    fewer (1313 97.1 -> 97.8 % and real people 1.0 -> 0.7 %, 3434 93.1 -> 95.3 % and 2.0 -> 1.6 %,
    808 98.2 -> 99.0 %, 7979 95.4 -> 94.5 %); docs/classify_e2e.md. A window in frames: 9 is 1.8 s at
    5 fps and 0.3 s at a Kinect's 30."""
    smooth_centred: bool = True
    """The smoothing window centred on the frame (the track's known verdicts within smooth_window // 2
    frames either side), for reprocessing recordings: the stage holds frames back that many frames.
    False: the last smooth_window known verdicts (a stream that cannot wait), whose vote lags at a
    track's start and follows a run of wrong frames for longer. Session 16, on the 28 classify sets
    against the trailing window (reflections flagged / real people flagged): better on 19 (4646 96.8
    / 0.3 -> 98.1 / 0.0 %, 5757 97.9 / 0.5 -> 98.8 / 0.1, 3434 97.4 / 1.6 -> 98.5 / 1.3, 909 95.2 ->
    96.2, 5151 96.4 -> 97.4, 6161 98.0 / 0.2 -> 98.4 / 0.0, 4242 95.5 / 0.1 -> 96.1 / 0.0, 6868 97.6
    -> 98.1, 1313 97.9 -> 98.6), real people flagged fewer on 16 and more on none; reflections fewer
    on 4747 (96.6 -> 95.9), 606 (96.4 -> 96.2) and 9595 (99.5 -> 99.4, real 0.3 -> 0.1)."""
    track_fill: bool = True
    """An `unknown` verdict of a tracked detection in a frame that was judged takes its track's
    last known verdict (the majority of the last smooth_window ones when smoothing), for both rules,
    marked in `from_track`: who walks out of the depth camera's view stays what they were judged.
    Tuning seeds 101 / 202 / 505 / 606: reflections flagged +0.7 / +0.3 / +4.8 / +0.6 points, real
    people unchanged."""

    def __post_init__(self) -> None:
        if self.rule not in ("extent", "infinite"):
            raise ValueError(f"ClassifyConfig.rule must be 'extent' or 'infinite', got {self.rule!r}")
        if self.bin_m <= 0 or self.mode_half_width_m <= 0:
            raise ValueError("ClassifyConfig.bin_m and mode_half_width_m must be positive")
        if self.max_window_pixels < 0 or self.min_points < 1:
            raise ValueError("ClassifyConfig.max_window_pixels must be >= 0, min_points >= 1")
