"""The 2-D scene besides the vehicles: grid, labels clear of lines, legend, tyre marks, rest.

Every position is in the world frame (REP 103, m); entity paths passed in must lie under a scene
root that carries the y-up transform (`/vehicles`, `/crash_analysis`, `/scene`, `/runs`). Labels
are sized in screen pixels by the viewer, so laying them out in metres needs the scene's scale,
`metres_per_px`.
"""

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
import rerun as rr

from crash_analysis.core.contact import Footprint
from crash_analysis.viz.run_data import footprint_corners_m, VehicleTrack


Color = tuple[int, int, int]
Bounds = tuple[float, float, float, float]  # x_min, x_max, y_min, y_max, m

SCENE_ROOT = '/scene'  # what the scene shows besides the runs: grid, legend
GRID_PATH = f'{SCENE_ROOT}/grid'
LEGEND_PATH = f'{SCENE_ROOT}/legend'
# (minor, major) grid spacings, m, finest first; the first with at most MAX_GRID_LINES minor
# lines across the scene is drawn.
GRID_SPACINGS_M = ((1.0, 5.0), (2.0, 10.0), (5.0, 25.0), (10.0, 50.0), (20.0, 100.0))
MAX_GRID_LINES = 120
GRID_MINOR_COLOR = (255, 255, 255, 16)
GRID_MAJOR_COLOR = (255, 255, 255, 46)
GRID_LABEL_COLOR = (160, 160, 170)
GRID_LABEL_ROOM = 'y -1000 m'  # as wide as the grid's labels along the left edge
TYRE_WIDTH_M = 0.2  # a tyre mark is drawn as wide as a car tyre's tread

# A label as the 0.41 viewer draws it (re_view_spatial ui.rs): centred under its anchor, 5 px
# below it, the text's height plus 4 px padding on each side; about 7 px per character.
_LABEL_GAP_PX = 5.0
_LABEL_HEIGHT_PX = 24.0
_LABEL_CHAR_PX = 7.0
_LABEL_PAD_PX = 12.0
LABEL_MARGIN_M = 0.3  # the least room between a label's box and an arrow
# The paper's crash in the default layout of a 1600x900 window: 0.026 m per pixel.
TYPICAL_METRES_PER_PX = 0.03


@dataclass(frozen=True)
class LabelSize:
    """A label's box in world metres: width, height and gap below its anchor."""

    width_m: float
    height_m: float
    gap_m: float


def label_size(text: str, metres_per_px: float) -> LabelSize:
    """Return the box the viewer draws for `text` at `metres_per_px`, m."""
    return LabelSize(
        (_LABEL_CHAR_PX * len(text) + _LABEL_PAD_PX) * metres_per_px,
        _LABEL_HEIGHT_PX * metres_per_px,
        _LABEL_GAP_PX * metres_per_px,
    )


def metres_per_px(bounds_m: Bounds, view_px: tuple[float, float]) -> float:
    """Return the scale, m per pixel, at which a view of `view_px` pixels shows `bounds_m`."""
    x0, x1, y0, y1 = bounds_m
    return max((x1 - x0) / view_px[0], (y1 - y0) / view_px[1])


def view_extent_m(bounds_m: Bounds, view_px: tuple[float, float]) -> Bounds:
    """Return what a view of `view_px` pixels fitted to `bounds_m` shows, m.

    That is the bounds widened about their centre to the view's aspect ratio.
    """
    x0, x1, y0, y1 = bounds_m
    scale = metres_per_px(bounds_m, view_px)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    half_w, half_h = scale * view_px[0] / 2, scale * view_px[1] / 2
    return (cx - half_w, cx + half_w, cy - half_h, cy + half_h)


# --- grid ------------------------------------------------------------------------------------


def grid_spacing_m(bounds_m: Bounds) -> tuple[float, float]:
    """Return the (minor, major) grid spacing, m, for a scene of these bounds."""
    x0, x1, y0, y1 = bounds_m
    span = max(x1 - x0, y1 - y0)
    for minor, major in GRID_SPACINGS_M:
        if span / minor <= MAX_GRID_LINES:
            return minor, major
    return GRID_SPACINGS_M[-1]


def grid_lines_m(
    bounds_m: Bounds, minor_m: float, major_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Return the (minor, major) grid lines over `bounds_m` rounded out to `major_m`.

    Each is an array of segments, shape (K, 2, 2), m; a major line is not repeated as minor.
    """
    lo_x, hi_x, lo_y, hi_y = bounds_m
    x0, y0 = (math.floor(v / major_m) * major_m for v in (lo_x, lo_y))
    x1, y1 = (math.ceil(v / major_m) * major_m for v in (hi_x, hi_y))
    minor: list[list[list[float]]] = []
    major: list[list[list[float]]] = []
    for lo, hi, other_lo, other_hi, vertical in ((x0, x1, y0, y1, True), (y0, y1, x0, x1, False)):
        for step in range(round((hi - lo) / minor_m) + 1):
            v = lo + step * minor_m
            seg = [[v, other_lo], [v, other_hi]] if vertical else [[other_lo, v], [other_hi, v]]
            is_major = abs(v / major_m - round(v / major_m)) < 1e-9
            (major if is_major else minor).append(seg)
    return np.array(minor).reshape(-1, 2, 2), np.array(major).reshape(-1, 2, 2)


def log_grid(
    rec: rr.RecordingStream,
    view_bounds_m: Bounds,
    *,
    grid_bounds_m: Bounds,
    metres_per_px: float,
    entity_path: str = GRID_PATH,
) -> None:
    """Log a static metric grid over `grid_bounds_m`: faint minor lines, brighter major ones.

    The spacing suits the view (`grid_spacing_m` of `view_bounds_m`); the major lines are
    labelled (`x 10 m`, `y -5 m`) inside the view's bottom and left edges.
    """
    minor_m, major_m = grid_spacing_m(view_bounds_m)
    minor, major = grid_lines_m(grid_bounds_m, minor_m, major_m)
    # Negative radii are screen points: the grid stays a hairline at any zoom.
    rec.log(
        f'{entity_path}/minor',
        rr.LineStrips2D(minor, colors=[GRID_MINOR_COLOR], radii=-0.5, draw_order=0.0),
        static=True,
    )
    rec.log(
        f'{entity_path}/major',
        rr.LineStrips2D(major, colors=[GRID_MAJOR_COLOR], radii=-0.75, draw_order=0.5),
        static=True,
    )
    vx0, vx1, vy0, vy1 = view_bounds_m
    row = label_size('', metres_per_px)
    anchors, texts = [], []
    for (a, b), (c, d) in major:
        if a == c and vx0 < a < vx1:  # vertical, x = a: labelled at the bottom edge
            anchors.append((a, vy0 + row.height_m + row.gap_m))
            texts.append(f'x {a:g} m')
        elif b == d and vy0 < b < vy1:  # horizontal, y = b: labelled at the left edge
            text = f'y {b:g} m'
            anchors.append((vx0 + label_size(text, metres_per_px).width_m / 2, b))
            texts.append(text)
    rec.log(
        f'{entity_path}/labels',
        rr.Points2D(
            np.array(anchors).reshape(-1, 2),
            radii=0.0,
            colors=[GRID_LABEL_COLOR],
            labels=texts,
            show_labels=True,
            draw_order=0.5,
        ),
        static=True,
    )


# --- labels clear of the impact's lines ------------------------------------------------------


@dataclass(frozen=True)
class Segment:
    """A line drawn from a time on (an impulse arrow, a contact plane), world frame, m.

    From `origin_m` (2,) to `origin_m + vector_m`; an arrow's head is at the far end.
    """

    stamp_ns: int
    origin_m: np.ndarray
    vector_m: np.ndarray


def _boxes_crossed(
    anchors_m: np.ndarray, size: LabelSize, segment: Segment, margin_m: float
) -> np.ndarray:
    """Return which label boxes (anchors (N, 2)) the segment crosses, (N,) bool."""
    ends = np.stack([segment.origin_m, segment.origin_m + segment.vector_m])
    half_w = size.width_m / 2 + margin_m
    top = anchors_m[:, 1] - size.gap_m + margin_m  # the box hangs below its anchor (y up)
    bottom = top - size.height_m - 2 * margin_m
    # Only boxes within reach of the segment's bounding box need the closer look (most samples
    # of a long run are far from the impact).
    near = (anchors_m[:, 0] >= ends[:, 0].min() - half_w) & (top >= ends[:, 1].min())
    near &= (anchors_m[:, 0] <= ends[:, 0].max() + half_w) & (bottom <= ends[:, 1].max())
    out = np.zeros(anchors_m.shape[0], bool)
    if not near.any():
        return out
    # Points along the segment no further apart than the margin the boxes are grown by.
    length = float(np.hypot(*segment.vector_m))
    steps = np.linspace(0.0, 1.0, max(2, math.ceil(length / max(margin_m, 1e-3)) + 1))
    shaft = segment.origin_m[None, :] + steps[:, None] * segment.vector_m[None, :]  # (J, 2)
    dx = np.abs(shaft[None, :, 0] - anchors_m[near, None, 0])
    y = shaft[None, :, 1]
    inside = (dx <= half_w) & (y <= top[near, None]) & (y >= bottom[near, None])
    out[near] = inside.any(axis=1)
    return out


def clear_of_segments(
    anchors_m: np.ndarray,
    stamp_ns: np.ndarray,
    size: LabelSize,
    segments: Sequence[Segment],
    *,
    margin_m: float = LABEL_MARGIN_M,
    max_rows: int = 12,
) -> np.ndarray:
    """Return label anchors (N, 2), m, moved up or down until no shown segment crosses a label.

    A label at `stamp_ns` (N,) meets the segments shown by then (their `stamp_ns` or earlier);
    one they cross moves by the least whole number of label heights (down first at a tie), at
    most `max_rows`.
    """
    out = np.array(anchors_m, dtype=float, copy=True)
    stamp_ns = np.asarray(stamp_ns)

    def hits(points: np.ndarray, rows: np.ndarray) -> np.ndarray:
        hit = np.zeros(points.shape[0], bool)
        for segment in segments:
            shown = stamp_ns[rows] >= segment.stamp_ns
            if shown.any():
                hit[shown] |= _boxes_crossed(points[shown], size, segment, margin_m)
        return hit

    todo = np.flatnonzero(hits(out, np.arange(out.shape[0])))
    base = out[todo].copy()
    step = size.height_m + size.gap_m
    for k in range(1, max_rows + 1):
        for sign in (-1.0, 1.0):
            if todo.size == 0:
                return out
            moved = base + np.array([0.0, sign * k * step])
            ok = ~hits(moved, todo)
            out[todo[ok]] = moved[ok]
            todo, base = todo[~ok], base[~ok]
    return out


def behind_tail_m(
    arrow: Segment, size: LabelSize, *, margin_m: float = LABEL_MARGIN_M
) -> np.ndarray:
    """Return the anchor (2,) of a label set just behind the arrow's tail, in its line, m.

    The label's box is centred on the arrow's line, on the far side of the tail from the head,
    as close as it can be while the box, grown by `margin_m`, leaves the tail out.
    """
    length = float(np.hypot(*arrow.vector_m))
    if length == 0.0:
        return np.asarray(arrow.origin_m, float)
    ux, uy = arrow.vector_m / length
    half_w, half_h = size.width_m / 2 + margin_m, size.height_m / 2 + margin_m
    reach = 1.01 * min(
        half_w / abs(ux) if ux else math.inf,
        half_h / abs(uy) if uy else math.inf,
    )
    centre = arrow.origin_m - reach * np.array([ux, uy])
    return np.array([centre[0], centre[1] + size.height_m / 2 + size.gap_m])


def below_outline_m(corners_m: np.ndarray) -> np.ndarray:
    """Return a label anchor under each outline (corners (N, 5, 2)): lowest y, mean x; (N, 2)."""
    return np.stack([corners_m[:, :4, 0].mean(axis=1), corners_m[:, :, 1].min(axis=1)], axis=1)


# --- legend ----------------------------------------------------------------------------------


def log_legend(
    rec: rr.RecordingStream,
    rows: Sequence[tuple[str, Color]],
    view_bounds_m: Bounds,
    *,
    metres_per_px: float,
    entity_path: str = LEGEND_PATH,
) -> None:
    """Log a static legend: one coloured label per row, stacked from the view's top-left.

    It starts right of the grid's labels along the left edge.
    """
    if not rows:
        return
    x0, _, _, y1 = view_bounds_m
    width = max(label_size(text, metres_per_px).width_m for text, _ in rows)
    row = label_size('', metres_per_px)
    step = row.height_m + row.gap_m
    left = x0 + label_size(GRID_LABEL_ROOM, metres_per_px).width_m + step  # right of grid labels
    anchors = [(left + width / 2, y1 - step * k) for k in range(len(rows))]
    rec.log(
        entity_path,
        rr.Points2D(
            anchors,
            radii=0.0,
            colors=[c for _, c in rows],
            labels=[t for t, _ in rows],
            show_labels=True,
            draw_order=50.0,
        ),
        static=True,
    )


# --- tyre marks and rest positions -----------------------------------------------------------


def _check_wheels(wheel_positions_m: np.ndarray, sliding: np.ndarray) -> None:
    shape = getattr(wheel_positions_m, 'shape', None)
    if not (isinstance(wheel_positions_m, np.ndarray) and len(shape or ()) == 3):
        raise ValueError(f'wheel_positions_m must be an array of shape (T, 4, 2), got {shape}')
    t = wheel_positions_m.shape[0]
    if wheel_positions_m.shape != (t, 4, 2):
        raise ValueError(f'wheel_positions_m must have shape (T, 4, 2), got {shape}')
    if getattr(sliding, 'shape', None) != (t, 4) or sliding.dtype != np.bool_:
        got = (getattr(sliding, 'shape', None), getattr(sliding, 'dtype', None))
        raise ValueError(f'sliding must be a bool array of shape ({t}, 4), got {got}')


def tyre_mark_strips_m(wheel_positions_m: np.ndarray, sliding: np.ndarray) -> list[np.ndarray]:
    """Return each sliding stretch of each wheel's path as a polyline (K, 2), m.

    A wheel sliding at sample i leaves a mark from sample i to sample i + 1; consecutive sliding
    samples make one mark. A wheel sliding only at the last sample leaves none.
    """
    _check_wheels(wheel_positions_m, sliding)
    strips = []
    for wheel in range(4):
        slides = np.concatenate([[False], sliding[:, wheel], [False]]).astype(np.int8)
        starts = np.flatnonzero(np.diff(slides) == 1)
        ends = np.flatnonzero(np.diff(slides) == -1)  # one past the last sliding sample
        for a, b in zip(starts, ends, strict=True):
            strip = wheel_positions_m[a : b + 1, wheel]
            if strip.shape[0] >= 2:
                strips.append(strip)
    return strips


def log_tyre_marks(
    rec: rr.RecordingStream,
    entity_path: str,
    wheel_positions_m: np.ndarray,
    sliding: np.ndarray,
    colour: Color,
) -> None:
    """Log one vehicle's wheel paths (faint) and tyre marks (dark, a tyre wide), static.

    `wheel_positions_m`: (T, 4, 2) world positions of the wheels FL, FR, RL, RR over time;
    `sliding`: (T, 4) bool, the wheel slides (leaves a mark) from that sample to the next.
    Paths go to `{entity_path}/paths` (one strip per wheel, labelled FL ... RR), marks to
    `{entity_path}/marks`.
    """
    marks = tyre_mark_strips_m(wheel_positions_m, sliding)
    r, g, b = colour
    rec.log(
        f'{entity_path}/paths',
        rr.LineStrips2D(
            [wheel_positions_m[:, w] for w in range(4)],
            colors=[(r, g, b, 70)],
            radii=0.02,
            draw_order=6.0,
        ),
        static=True,
    )
    rec.log(
        f'{entity_path}/marks',
        rr.LineStrips2D(
            marks,
            colors=[(round(r * 0.45), round(g * 0.45), round(b * 0.45))],
            radii=TYRE_WIDTH_M / 2,
            draw_order=7.0,
        ),
        static=True,
    )


def footprint_outline_m(
    footprint: Footprint, position_m: np.ndarray, yaw_rad: float
) -> np.ndarray:
    """Return a footprint's closed outline at one pose, world frame, shape (5, 2), m."""
    pose = VehicleTrack(
        '',
        footprint.length_m,
        footprint.width_m,
        footprint.cg_to_front_m,
        footprint.cg_to_left_m,
        np.zeros(1, np.int64),
        np.asarray(position_m, float).reshape(1, 2),
        np.array([yaw_rad], float),
        np.zeros((1, 2)),
        np.zeros(1),
    )
    return np.asarray(footprint_corners_m(pose)[0])


def rest_label(name: str, position_m: np.ndarray, yaw_rad: float) -> str:
    """Return the rest pose's label, e.g. `audi at rest (12.3, -4.5) m, 37 deg` (yaw CCW)."""
    x, y = (float(v) for v in position_m)
    yaw_deg = math.degrees(math.remainder(yaw_rad, math.tau))
    return f'{name} at rest ({x:.1f}, {y:.1f}) m, {yaw_deg:.0f} deg'


def log_rest_position(
    rec: rr.RecordingStream,
    entity_path: str,
    position_m: np.ndarray,
    yaw_rad: float,
    text: str,
    *,
    colour: Color = (235, 235, 235),
    footprint: Footprint | None = None,
    avoid: Sequence[Segment] = (),
    metres_per_px: float = TYPICAL_METRES_PER_PX,
) -> None:
    """Log a vehicle's rest pose, static: CG, heading arrow (1.5 m), outline if given, label.

    `position_m`: (2,) CG, world frame; `yaw_rad`: heading, CCW from world x; `text`: the label
    (`rest_label`'s, say; '' for none). The label sits above the outline (or the CG), clear of
    the vehicle's own label under it, moved off the `avoid` lines (the impacts' arrows and
    contact planes), laid out at `metres_per_px`.
    """
    position_m = np.asarray(position_m, float)
    if position_m.shape != (2,) or not np.all(np.isfinite(position_m)):
        raise ValueError(f'position_m must be 2 finite metres, got {position_m!r}')
    if not math.isfinite(yaw_rad):
        raise ValueError(f'yaw_rad must be finite, got {yaw_rad}')
    heading = 1.5 * np.array([math.cos(yaw_rad), math.sin(yaw_rad)])
    rec.log(
        f'{entity_path}/heading',
        rr.Arrows2D(origins=[position_m], vectors=[heading], colors=[colour], radii=0.05),
        static=True,
    )
    top = position_m
    if footprint is not None:
        outline = footprint_outline_m(footprint, position_m, yaw_rad)
        rec.log(
            f'{entity_path}/outline',
            rr.LineStrips2D([outline], colors=[colour], radii=0.06, draw_order=25.0),
            static=True,
        )
        top = np.array([outline[:4, 0].mean(), outline[:, 1].max()])
    rec.log(
        f'{entity_path}/cg',
        rr.Points2D([position_m], colors=[colour], radii=0.12, draw_order=26.0),
        static=True,
    )
    if not text:
        return
    size = label_size(text, metres_per_px)
    anchor = top + np.array([0.0, size.height_m + size.gap_m])
    always = np.array([np.iinfo(np.int64).max])  # static: shown after every arrow
    anchor = clear_of_segments(anchor[None, :], always, size, avoid)[0]
    rec.log(
        f'{entity_path}/label',
        rr.Points2D(
            [anchor],
            colors=[colour],
            radii=0.0,
            labels=[text],
            show_labels=True,
        ),
        static=True,
    )
