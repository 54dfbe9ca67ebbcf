"""Rerun recordings of crash runs: replay one run, compare several, log a live graph.

Entity paths follow the ROS topics (`/vehicles/<id>/footprint`, `/crash_analysis/impacts`), time
series live under `/plots/<quantity>_<unit>/<vehicle>` (speeds and delta-V in km/h, yaw rate in
rad/s). Two timelines: `ros2_timestamp` (header stamps, as Rerun's MCAP importer names it) and
`sim_time` (duration from the run's start). A comparison recording holds every run under
`/runs/<run>/...` and overlays their plots under `/plots/<quantity>_<unit>/<run>/<vehicle>`, all
on `sim_time`. The metric grid and a comparison's legend live under `/scene` (viz/scene.py draws
them). See docs/rerun.md.

No rclpy here; the ROS node calls `LiveRerunLogger`.
"""

from collections.abc import Mapping, Sequence
import colorsys
from dataclasses import dataclass
import hashlib
import os
from pathlib import Path
import re
import shutil
import subprocess
import tempfile
from typing import Any, Literal
import uuid

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from crash_analysis.ros.topics import IMPACTS_TOPIC
from crash_analysis.viz.live_impact import impact_report, KMH_PER_MPS
from crash_analysis.viz.run_data import (
    footprint_corners_m,
    ImpactMarker,
    RunData,
    VehicleTrack,
)
from crash_analysis.viz.scene import (
    behind_tail_m,
    below_outline_m,
    Bounds,
    clear_of_segments,
    Color,
    grid_spacing_m,
    label_size,
    LabelSize,
    log_grid,
    log_legend,
    metres_per_px,
    SCENE_ROOT,
    Segment,
    view_extent_m,
)
from crash_analysis.viz.viewer import rerun_executable, telemetry_off_env


APPLICATION_ID = 'crash_analysis'
TIMELINE_STAMP = 'ros2_timestamp'
TIMELINE_SIM = 'sim_time'
RUNS_PREFIX = '/runs'
PLOTS_PREFIX = '/plots'
IMPACTS_PATH = IMPACTS_TOPIC  # entity paths follow the topics
# The plots: entity name (quantity and unit) and view title. Speeds and delta-V are km/h, as in
# the command-line tables and the log lines; the messages carry m/s.
PLOTS = (
    ('speed_kmh', 'Speed (km/h)'),
    ('yaw_rate_rad_s', 'Yaw rate (rad/s)'),
    ('delta_v_kmh', 'Delta-V (km/h)'),
)
# The impact instant on every plot: `/plots/<quantity>/_impact` (no run or vehicle key starts
# with '_', see entity_key), a dotted vertical line of this many points.
IMPACT_SERIES = '_impact'
IMPACT_SERIES_POINTS = 40

# Fixed colours, by the vehicle's position in the run's (sorted) track list.
VEHICLE_COLORS: tuple[Color, ...] = (
    (0, 150, 255),  # azure
    (255, 120, 0),  # orange
    (60, 200, 80),  # green
    (220, 60, 220),  # magenta
)
# In a comparison each run gets a hue family (its vehicles are shades of it): azure, orange,
# green, magenta, red, teal; yellow is the impulse's.
RUN_HUES_DEG = (205.0, 28.0, 125.0, 300.0, 355.0, 175.0)
IMPULSE_COLOR = (255, 230, 40)
DEFAULT_SCENE_BOUNDS_M: Bounds = (-10.0, 10.0, -10.0, 10.0)  # no vehicles yet (a live view)
CONTACT_PLANE_COLOR = (235, 235, 235)

# Rerun's 2-D views draw y down; REP 103 wants y left = up on screen for a top view. A static
# y-flip at each scene root draws the world with y up while every logged value stays in world
# coordinates.
Y_UP = rr.Transform3D(scale=[1.0, -1.0, 1.0])
SCENE_ROOTS = ('/vehicles', '/crash_analysis', SCENE_ROOT)


_Corner = Literal['LeftBottom', 'LeftTop', 'RightBottom', 'RightTop']  # a plot legend's place
_RECORDING_NAMESPACE = uuid.UUID('6c1f3c52-5d0e-4a43-9b7e-1b7a6a0e2f10')


@dataclass(frozen=True)
class RecordingStyle:
    """How a run is drawn: arrow scales, line widths, scene bounds."""

    velocity_arrow_s: float = 0.2  # velocity arrow = displacement over this time, m per m/s
    impulse_arrow_m_per_ns: float = 2.5e-4  # 10 kN*s -> 2.5 m
    contact_plane_half_length_m: float = 1.5
    footprint_radius_m: float = 0.07
    contact_footprint_radius_m: float = 0.1  # the outlines at the instant of contact, bold
    trajectory_radius_m: float = 0.03
    trail_alpha: int = 60  # the footprint ghosts, faint
    scene_margin_m: float = 2.0
    scene_bounds_m: Bounds | None = None
    # The scene view's size in pixels in the default layout of a 1600x900 window: labels are
    # laid out in metres at this scale.
    scene_view_px: tuple[float, float] = (940.0, 600.0)
    seconds_before_impact_in_view: float = 0.5
    trail_period_s: float = 0.25  # footprint ghosts, from just before the first impact to rest
    trail_max_outlines: int = 60


@dataclass(frozen=True)
class RunLook:
    """How one run is told apart in a recording.

    `colors`: one per vehicle, in track order; `accent`: the run's own colour (impulse label,
    event text; None = the defaults); `tag`: the run's name in labels and series names ('' for
    a run alone); `row`, `rows`: this run's place in the stack of impulse labels of an overlay;
    `label_vehicles`: write the vehicles' names in the scene.
    """

    colors: tuple[Color, ...] = VEHICLE_COLORS
    accent: Color | None = None
    tag: str = ''
    row: int = 0
    rows: int = 1
    label_vehicles: bool = True


# --- identities, colours, paths --------------------------------------------------------------


def entity_key(name: str) -> str:
    """Return `name` as one safe entity-path part (letters, digits, '_', '-', '.')."""
    key = re.sub(r'[^A-Za-z0-9_.-]+', '_', name).strip('_')
    return key or 'run'


def run_digest(run: RunData) -> str:
    """Return a SHA-256 hex digest of a run's name, parameters, tracks and impacts."""
    h = hashlib.sha256(run.name.encode())
    for k in sorted(run.properties):
        h.update(f'{k}={run.properties[k]}\n'.encode())
    for t in run.tracks:
        h.update(t.vehicle_id.encode())
        for a in (t.stamp_ns, t.position_m, t.yaw_rad, t.velocity_mps, t.yaw_rate_rad_s):
            h.update(np.ascontiguousarray(a).tobytes())
    for i in run.impacts:
        h.update(
            repr(
                (
                    i.stamp_ns,
                    i.vehicle_ids,
                    i.point_m.tolist(),
                    i.impulse_ns.tolist(),
                    i.model,
                    i.regime,
                    i.restitution,
                )
            ).encode()
        )
    return h.hexdigest()


def recording_id_for(run: RunData) -> str:
    """Return the run's recording id: a UUID derived from its name and content."""
    return str(uuid.uuid5(_RECORDING_NAMESPACE, f'{run.name}/{run_digest(run)}'))


def comparison_recording_id(runs: Sequence[RunData]) -> str:
    """Return the comparison recording's id, derived from the runs' ids."""
    return str(
        uuid.uuid5(
            _RECORDING_NAMESPACE, 'comparison/' + '/'.join(recording_id_for(r) for r in runs)
        )
    )


def vehicle_color(index: int) -> Color:
    """Return the fixed colour of the index-th vehicle of a run shown alone."""
    return VEHICLE_COLORS[index % len(VEHICLE_COLORS)]


def _hue_color(hue_deg: float, lightness: float) -> Color:
    r, g, b = colorsys.hls_to_rgb(hue_deg / 360.0, lightness, 1.0)
    return (round(255 * r), round(255 * g), round(255 * b))


def run_colors(run_index: int, n_vehicles: int) -> tuple[Color, ...]:
    """Return the vehicles' colours of the run_index-th run of a comparison: shades of its hue.

    The first vehicle is the lightest, the last the deepest, all bright enough for the scene's
    dark background.
    """
    hue = RUN_HUES_DEG[run_index % len(RUN_HUES_DEG)]
    lightness = np.linspace(0.75, 0.45, n_vehicles) if n_vehicles > 1 else [0.6]
    return tuple(_hue_color(hue, float(light)) for light in lightness)


def run_accent(run_index: int) -> Color:
    """Return the run_index-th run's own colour in a comparison: its hue at mid lightness."""
    return _hue_color(RUN_HUES_DEG[run_index % len(RUN_HUES_DEG)], 0.6)


# --- time columns ----------------------------------------------------------------------------


def _time_columns(
    stamp_ns: np.ndarray, start_ns: int, *, with_stamp: bool = True
) -> list[rr.TimeColumn]:
    stamp_ns = np.asarray(stamp_ns, np.int64)
    cols = [rr.TimeColumn(TIMELINE_SIM, duration=(stamp_ns - start_ns).astype('timedelta64[ns]'))]
    if with_stamp:
        cols.insert(0, rr.TimeColumn(TIMELINE_STAMP, timestamp=stamp_ns.astype('datetime64[ns]')))
    return cols


def set_time(
    rec: rr.RecordingStream, stamp_ns: int, start_ns: int, *, with_stamp: bool = True
) -> None:
    """Set the stream's sim-time (and, with_stamp, stamp) timelines for one row."""
    if with_stamp:
        rec.set_time(TIMELINE_STAMP, timestamp=np.datetime64(int(stamp_ns), 'ns'))
    rec.set_time(TIMELINE_SIM, duration=np.timedelta64(int(stamp_ns - start_ns), 'ns'))


# --- logging a run ---------------------------------------------------------------------------


def _one_per_row(n: int) -> np.ndarray:
    return np.ones(n, dtype=np.int32)


def trail_indices(
    track: VehicleTrack, first_impact_ns: int | None, *, style: RecordingStyle = RecordingStyle()
) -> np.ndarray:
    """Return the sample indices of the footprint trail: every `trail_period_s`, bounded."""
    stamps = track.stamp_ns
    if stamps.size == 0:
        return np.zeros(0, np.int64)
    t0 = (
        int(stamps[0])
        if first_impact_ns is None
        else max(int(stamps[0]), first_impact_ns - int(style.seconds_before_impact_in_view * 1e9))
    )
    period = max(
        int(style.trail_period_s * 1e9),
        (int(stamps[-1]) - t0) // max(style.trail_max_outlines - 1, 1),
    )
    wanted = np.arange(t0, int(stamps[-1]) + 1, period, dtype=np.int64)
    idx = np.unique(np.clip(np.searchsorted(stamps, wanted), 0, stamps.size - 1))
    return np.union1d(idx, [stamps.size - 1])


def contact_outlines_m(track: VehicleTrack, impacts: Sequence[ImpactMarker]) -> np.ndarray:
    """Return the vehicle's outlines at the instants of its impacts, shape (K, 5, 2), m.

    The pose is interpolated between the samples around each contact instant.
    """
    stamps = np.array([i.stamp_ns for i in impacts if track.vehicle_id in i.vehicle_ids], np.int64)
    if stamps.size == 0 or track.stamp_ns.size == 0:
        return np.zeros((0, 5, 2))
    t = track.stamp_ns.astype(np.float64)
    position = np.stack([np.interp(stamps, t, track.position_m[:, k]) for k in (0, 1)], axis=1)
    poses = VehicleTrack(
        track.vehicle_id,
        track.length_m,
        track.width_m,
        track.cg_to_front_m,
        track.cg_to_left_m,
        stamps,
        position,
        np.interp(stamps, t, np.unwrap(track.yaw_rad)),
        np.zeros((stamps.size, 2)),
        np.zeros(stamps.size),
    )
    return footprint_corners_m(poses)


def contact_color(color: Color) -> Color:
    """Return the colour of a vehicle's outline at contact: its colour, half-way to white."""
    r, g, b = color
    return (round((r + 255) / 2), round((g + 255) / 2), round((b + 255) / 2))


def impulse_arrow(imp: ImpactMarker, style: RecordingStyle) -> Segment:
    """Return the impulse arrow as drawn: at the impulse point, on vehicle 2, scaled to m."""
    return Segment(imp.stamp_ns, imp.point_m, imp.impulse_ns * style.impulse_arrow_m_per_ns)


def contact_plane(imp: ImpactMarker, style: RecordingStyle) -> Segment:
    """Return the contact plane's trace as drawn: through the impulse point, along the tangent."""
    tangent = np.array([-imp.normal[1], imp.normal[0]]) * style.contact_plane_half_length_m
    return Segment(imp.stamp_ns, imp.point_m - tangent, 2.0 * tangent)


def impact_lines(imp: ImpactMarker, style: RecordingStyle) -> list[Segment]:
    """Return the lines an impact draws, which labels keep off: impulse arrow, contact plane."""
    return [impulse_arrow(imp, style), contact_plane(imp, style)]


def _log_track(
    rec: rr.RecordingStream,
    track: VehicleTrack,
    start_ns: int,
    *,
    prefix: str,
    color: Color,
    label: str,
    style: RecordingStyle,
    with_stamp: bool,
    impacts: Sequence[ImpactMarker],
    avoid: Sequence[Segment],
    scale_m_per_px: float,
) -> None:
    base = f'{prefix}/vehicles/{entity_key(track.vehicle_id)}'
    n = track.stamp_ns.shape[0]
    if n == 0:
        return
    times = _time_columns(track.stamp_ns, start_ns, with_stamp=with_stamp)
    rec.log(
        f'{base}/footprint',
        rr.LineStrips2D.from_fields(
            colors=[color], radii=style.footprint_radius_m, draw_order=30.0
        ),
        static=True,
    )
    corners = footprint_corners_m(track)
    rec.send_columns(
        f'{base}/footprint',
        indexes=times,
        columns=rr.LineStrips2D.columns(strips=corners).partition(_one_per_row(n)),
    )
    if label:
        # Under the outline, and moved off the impacts' lines once they are drawn.
        anchors = clear_of_segments(
            below_outline_m(corners), track.stamp_ns, label_size(label, scale_m_per_px), avoid
        )
        rec.log(
            f'{base}/label',
            rr.Points2D.from_fields(
                colors=[color], radii=0.0, labels=[label], show_labels=True, draw_order=33.0
            ),
            static=True,
        )
        rec.send_columns(
            f'{base}/label', indexes=times, columns=rr.Points2D.columns(positions=anchors)
        )
    rec.log(
        f'{base}/cg',
        rr.Points2D.from_fields(colors=[color], radii=0.12, draw_order=31.0),
        static=True,
    )
    rec.send_columns(
        f'{base}/cg', indexes=times, columns=rr.Points2D.columns(positions=track.position_m)
    )
    rec.log(
        f'{base}/velocity',
        rr.Arrows2D.from_fields(colors=[color], radii=0.06, draw_order=32.0),
        static=True,
    )
    rec.send_columns(
        f'{base}/velocity',
        indexes=times,
        columns=rr.Arrows2D.columns(
            origins=track.position_m, vectors=track.velocity_mps * style.velocity_arrow_s
        ),
    )
    rec.log(
        f'{base}/trajectory',
        rr.LineStrips2D(
            [track.position_m], colors=[color], radii=style.trajectory_radius_m, draw_order=10.0
        ),
        static=True,
    )
    first_impact_ns = min((i.stamp_ns for i in impacts), default=None)
    trail = trail_indices(track, first_impact_ns, style=style)
    rec.log(
        f'{base}/footprint_trail',
        rr.LineStrips2D(
            corners[trail],
            colors=[(*color, style.trail_alpha)],
            radii=style.trajectory_radius_m,
            draw_order=5.0,
        ),
        static=True,
    )
    at_contact = contact_outlines_m(track, impacts)
    if at_contact.size:
        rec.log(
            f'{base}/footprint_at_contact',
            rr.LineStrips2D(
                at_contact,
                colors=[contact_color(color)],
                radii=style.contact_footprint_radius_m,
                draw_order=28.0,
            ),
            static=True,
        )


def _log_series(
    rec: rr.RecordingStream,
    path: str,
    stamp_ns: np.ndarray,
    start_ns: int,
    values: np.ndarray,
    *,
    color: Color,
    name: str,
    with_stamp: bool,
) -> None:
    rec.log(path, rr.SeriesLines(colors=[color], names=[name], widths=[2.0]), static=True)
    rec.send_columns(
        path,
        indexes=_time_columns(stamp_ns, start_ns, with_stamp=with_stamp),
        columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)),
    )


def total_delta_v_mps(vehicle_id: str, impacts: Sequence[ImpactMarker]) -> float:
    """Return the vehicle's |delta-V| summed over its impacts, m/s."""
    return sum(
        float(i.delta_v_magnitude_mps[i.vehicle_ids.index(vehicle_id)])
        for i in impacts
        if vehicle_id in i.vehicle_ids
    )


def cumulative_delta_v_mps(track: VehicleTrack, impacts: Sequence[ImpactMarker]) -> np.ndarray:
    """Return |delta-V| summed over the impacts already happened at each sample, m/s, (N,)."""
    out = np.zeros(track.stamp_ns.shape[0])
    for imp in impacts:
        if track.vehicle_id in imp.vehicle_ids:
            k = imp.vehicle_ids.index(track.vehicle_id)
            out[track.stamp_ns >= imp.stamp_ns] += imp.delta_v_magnitude_mps[k]
    return out


def plot_values(track: VehicleTrack, impacts: Sequence[ImpactMarker]) -> dict[str, np.ndarray]:
    """Return a vehicle's plotted series by plot (see PLOTS): km/h, rad/s, km/h; each (N,)."""
    return {
        'speed_kmh': track.speed_mps * KMH_PER_MPS,
        'yaw_rate_rad_s': track.yaw_rate_rad_s,
        'delta_v_kmh': cumulative_delta_v_mps(track, impacts) * KMH_PER_MPS,
    }


def value_range(values: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """Return (low, high) of the values and zero, never empty: a plot's span."""
    finite = np.asarray(values, np.float64)
    finite = finite[np.isfinite(finite)]
    lo, hi = min(0.0, float(finite.min(initial=0.0))), max(0.0, float(finite.max(initial=0.0)))
    return (lo, hi) if hi > lo else (lo, lo + 1.0)


def log_impact_instants(
    rec: rr.RecordingStream,
    stamp_ns: Sequence[int] | np.ndarray,
    start_ns: int,
    ranges: Mapping[str, tuple[float, float]],
    *,
    with_stamp: bool = True,
) -> None:
    """Mark impact instants on each plot: a dotted vertical line over the plot's (low, high).

    `ranges`: the span of each plot by its entity name (PLOTS); the marks go to
    `/plots/<quantity>/_impact`, a series named `impact` in the impulse's yellow.
    """
    stamps = np.unique(np.asarray(stamp_ns, np.int64))
    if stamps.size == 0:
        return
    times = np.repeat(stamps, IMPACT_SERIES_POINTS)
    for quantity, (lo, hi) in ranges.items():
        path = f'{PLOTS_PREFIX}/{quantity}/{IMPACT_SERIES}'
        rec.log(
            path,
            rr.SeriesPoints(
                colors=[IMPULSE_COLOR], names=['impact'], markers=['circle'], marker_sizes=[1.0]
            ),
            static=True,
        )
        rec.send_columns(
            path,
            indexes=_time_columns(times, start_ns, with_stamp=with_stamp),
            columns=rr.Scalars.columns(
                scalars=np.tile(np.linspace(lo, hi, IMPACT_SERIES_POINTS), stamps.size)
            ),
        )


def _tagged(tag: str, text: str) -> str:
    return f'{tag}: {text}' if tag else text


def impact_texts(imp: ImpactMarker, index: int = 0, *, tag: str = '') -> tuple[str, str]:
    """Return the impact's event rows: `impact_report`'s headline (tagged) and its details.

    Two rows, each one line: the 0.41 text log shows a body's first line only.
    """
    headline, model, after = impact_report(imp, index)
    return _tagged(tag, headline), _tagged(tag, f'{model}; {after}')


def impulse_label(imp: ImpactMarker, *, tag: str = '') -> str:
    """Return the impulse arrow's label, e.g. `P 27.4 kN*s` (`R0.05: P ...` with a tag)."""
    return _tagged(tag, f'P {float(np.hypot(*imp.impulse_ns)) / 1e3:.1f} kN*s')


def impulse_label_anchor_m(
    imp: ImpactMarker,
    *,
    text: str,
    look: RunLook,
    style: RecordingStyle,
    avoid: Sequence[Segment],
    scale_m_per_px: float,
) -> np.ndarray:
    """Return where the impulse label goes, (2,) m: behind the arrow's tail, off `avoid`.

    In an overlay the runs' labels stack downwards in `look.row` order; the stack as a whole
    sits behind the tail and is kept off every run's impact lines (`impact_lines`).
    """
    one = label_size(text, scale_m_per_px)
    step = one.height_m + one.gap_m
    stack = LabelSize(one.width_m, look.rows * step - one.gap_m, one.gap_m)
    base = behind_tail_m(impulse_arrow(imp, style), stack)
    base = clear_of_segments(base[None, :], np.array([imp.stamp_ns]), stack, avoid)[0]
    return np.asarray(base - np.array([0.0, look.row * step]))


def log_impact_marks(
    rec: rr.RecordingStream,
    base: str,
    imp: ImpactMarker,
    index: int,
    *,
    style: RecordingStyle,
    label_anchor_m: np.ndarray,
    look: RunLook = RunLook(),
) -> None:
    """Log one impact's event text (INFO), impulse arrow, contact plane, point and label.

    The stream's time is already set to the contact instant.
    """
    headline, details = impact_texts(imp, index, tag=look.tag)
    rec.log(base, rr.TextLog(headline, level='INFO', color=look.accent))
    rec.log(base, rr.TextLog(details, level='DEBUG', color=look.accent))
    arrow = impulse_arrow(imp, style)
    rec.log(
        f'{base}/impulse',
        rr.Arrows2D(
            origins=[arrow.origin_m],
            vectors=[arrow.vector_m],
            colors=[IMPULSE_COLOR],
            radii=0.09,
            draw_order=40.0,
        ),
    )
    plane = contact_plane(imp, style)
    rec.log(
        f'{base}/contact_plane',
        rr.LineStrips2D(
            [[plane.origin_m, plane.origin_m + plane.vector_m]],
            colors=[CONTACT_PLANE_COLOR],
            radii=0.05,
            draw_order=39.0,
        ),
    )
    rec.log(
        f'{base}/contact_point',
        rr.Points2D([imp.point_m], colors=[IMPULSE_COLOR], radii=0.15, draw_order=41.0),
    )
    rec.log(
        f'{base}/impulse_label',
        rr.Points2D(
            [label_anchor_m],
            colors=[look.accent or IMPULSE_COLOR],
            radii=0.0,
            labels=[impulse_label(imp, tag=look.tag)],
            show_labels=True,
            draw_order=42.0,
        ),
    )


def log_run(
    rec: rr.RecordingStream,
    run: RunData,
    *,
    prefix: str = '',
    plot_group: str = '',
    look: RunLook = RunLook(),
    style: RecordingStyle = RecordingStyle(),
    with_stamp: bool = True,
    avoid: Sequence[Segment] | None = None,
    scale_m_per_px: float | None = None,
) -> None:
    """Log a whole run into `rec`.

    The scene goes under `prefix` (`{prefix}/vehicles/<id>/...`, `{prefix}/crash_analysis/...`),
    the series to `/plots/<quantity>{plot_group}/<id>`; the caller logs the y-flip transform,
    the grid and the impact instants on the plots. Labels keep off the `avoid` lines (default:
    the run's own `impact_lines`), laid out at `scale_m_per_px` (default: the run's view).
    """
    if scale_m_per_px is None:
        scale_m_per_px = metres_per_px(scene_bounds_m([run], style=style), style.scene_view_px)
    if avoid is None:
        avoid = [line for i in run.impacts for line in impact_lines(i, style)]
    colors = {t.vehicle_id: look.colors[i % len(look.colors)] for i, t in enumerate(run.tracks)}
    for track in run.tracks:
        vid = track.vehicle_id
        _log_track(
            rec,
            track,
            run.start_ns,
            prefix=prefix,
            color=colors[vid],
            label=vid if look.label_vehicles else '',
            style=style,
            with_stamp=with_stamp,
            impacts=run.impacts,
            avoid=avoid,
            scale_m_per_px=scale_m_per_px,
        )
        for quantity, values in plot_values(track, run.impacts).items():
            _log_series(
                rec,
                f'{PLOTS_PREFIX}/{quantity}{plot_group}/{entity_key(vid)}',
                track.stamp_ns,
                run.start_ns,
                values,
                color=colors[vid],
                name=f'{vid} {look.tag}' if look.tag else vid,
                with_stamp=with_stamp,
            )
    base = f'{prefix}{IMPACTS_PATH}'
    for index, imp in enumerate(run.impacts):
        set_time(rec, imp.stamp_ns, run.start_ns, with_stamp=with_stamp)
        text = impulse_label(imp, tag=look.tag)
        anchor = impulse_label_anchor_m(
            imp, text=text, look=look, style=style, avoid=avoid, scale_m_per_px=scale_m_per_px
        )
        log_impact_marks(rec, base, imp, index, style=style, label_anchor_m=anchor, look=look)


def plot_ranges(runs: Sequence[RunData]) -> dict[str, tuple[float, float]]:
    """Return each plot's (low, high) over every vehicle of `runs`, by entity name (PLOTS)."""
    values: dict[str, list[np.ndarray]] = {quantity: [] for quantity, _ in PLOTS}
    for run in runs:
        for track in run.tracks:
            for quantity, v in plot_values(track, run.impacts).items():
                values[quantity].append(v)
    return {q: value_range(np.concatenate(v) if v else np.zeros(0)) for q, v in values.items()}


# --- blueprint -------------------------------------------------------------------------------


def scene_bounds_m(runs: Sequence[RunData], *, style: RecordingStyle = RecordingStyle()) -> Bounds:
    """Return (x_min, x_max, y_min, y_max), m, around the vehicles from just before impact."""
    if style.scene_bounds_m is not None:
        return style.scene_bounds_m
    points = []
    for run in runs:
        t0 = min((i.stamp_ns for i in run.impacts), default=None)
        for track in run.tracks:
            keep = np.ones(track.stamp_ns.shape[0], bool)
            if t0 is not None:
                keep = track.stamp_ns >= t0 - int(style.seconds_before_impact_in_view * 1e9)
            if not keep.any():
                keep[:] = True
            points.append(footprint_corners_m(track, np.flatnonzero(keep)).reshape(-1, 2))
    if not points:
        return DEFAULT_SCENE_BOUNDS_M
    xy = np.concatenate(points)
    lo, hi = xy.min(0) - style.scene_margin_m, xy.max(0) + style.scene_margin_m
    return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))


def default_blueprint(
    runs: Sequence[RunData] = (),
    *,
    style: RecordingStyle = RecordingStyle(),
    collapse_panels: bool = False,
) -> rrb.Blueprint:
    """Return the default layout: 2-D scene, speed / yaw-rate / delta-V plots, impact log.

    The same blueprint serves run and comparison recordings (one blueprint per application
    id in the viewer): the scene takes `/vehicles`, `/crash_analysis`, `/scene` and `/runs`,
    each plot everything below `/plots/<quantity>`.
    """
    x0, x1, y0, y1 = scene_bounds_m(runs, style=style)
    minor_m, major_m = grid_spacing_m(view_extent_m((x0, x1, y0, y1), style.scene_view_px))
    # The scene is drawn with y up (REP 103) by a y-flip at the scene roots, so in the view's
    # own coordinates the world's y range is mirrored.
    bounds = rrb.VisualBounds2D(x_range=[x0, x1], y_range=[-y1, -y0])
    scene = rrb.Spatial2DView(
        name=f'Scene (world frame, m; grid {minor_m:g} m, major lines {major_m:g} m)',
        origin='/',
        contents=[f'+ {root}/**' for root in (*SCENE_ROOTS, RUNS_PREFIX)],
        visual_bounds=bounds,
        background=(24, 24, 28),
        # The grid and the legend are backdrop: no hover box, no selection.
        overrides={SCENE_ROOT: rrb.EntityBehavior(interactive=False)},
    )
    # Plots open on the crash: from just before the first impact (sim_time) to the end.
    impact_sim_ns = [min(i.stamp_ns for i in r.impacts) - r.start_ns for r in runs if r.impacts]
    axis = None
    if impact_sim_ns:
        t0 = max(0, min(impact_sim_ns) - int(style.seconds_before_impact_in_view * 1e9))
        axis = rrb.TimeAxis(
            view_range=rr.TimeRange(
                start=rr.TimeRangeBoundary.absolute(nanos=t0), end=rr.TimeRangeBoundary.infinite()
            )
        )

    def plot(quantity: str, name: str, corner: _Corner) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            name=name,
            origin=f'{PLOTS_PREFIX}/{quantity}',
            axis_x=axis,
            plot_legend=rrb.PlotLegend(corner=corner),
        )

    corners: tuple[_Corner, ...] = ('RightTop', 'RightBottom', 'LeftTop')
    plots = rrb.Vertical(
        *(plot(quantity, name, c) for (quantity, name), c in zip(PLOTS, corners, strict=True))
    )
    # The entity path is left out: the text names its run, and the body gets the width.
    events = rrb.TextLogView(
        name='Impacts',
        origin='/',
        contents=[f'+ {IMPACTS_PATH}', f'+ {RUNS_PREFIX}/**'],
        columns=rrb.TextLogColumns(
            timeline_columns=[rrb.encodings.TimelineColumn(TIMELINE_SIM)],
            text_log_columns=[
                rrb.encodings.TextLogColumn('EntityPath', visible=False),
                rrb.encodings.TextLogColumn('LogLevel'),
                rrb.encodings.TextLogColumn('Body'),
            ],
        ),
    )
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(scene, plots, column_shares=[3, 2]), events, row_shares=[4, 1]
        ),
        # 'following' opens the viewer at the end of the run: rest positions, the impact's
        # arrows (latest-at keeps them) and the footprint trail tell the whole crash at once.
        rrb.TimePanel(
            timeline=TIMELINE_SIM,
            play_state='following',
            state='collapsed' if collapse_panels else 'expanded',
        ),
        rrb.BlueprintPanel(state='collapsed' if collapse_panels else 'expanded'),
        rrb.SelectionPanel(state='collapsed'),
        auto_views=False,
    )


# --- building recordings ---------------------------------------------------------------------


def new_stream(recording_id: str) -> rr.RecordingStream:
    """Return a recording stream of the package's application with this recording id."""
    # send_properties=False: the automatic properties carry the wall-clock start time, which
    # would make two builds of one run differ; we send name and start time ourselves.
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


def _send_properties(
    rec: rr.RecordingStream, name: str, start_ns: int, properties: Mapping[str, str]
) -> None:
    rec.send_recording_name(name)
    rec.send_recording_start_time_nanos(int(start_ns))
    if properties:
        values: dict[str, Any] = {entity_key(k): str(v) for k, v in sorted(properties.items())}
        rec.send_property('run', rr.AnyValues(**values))


def log_scene_grid(
    rec: rr.RecordingStream, runs: Sequence[RunData], *, style: RecordingStyle
) -> float:
    """Log the metric grid under the default view of `runs`; return that view's m per pixel."""
    view = view_extent_m(scene_bounds_m(runs, style=style), style.scene_view_px)
    scale = metres_per_px(view, style.scene_view_px)
    x0, x1, y0, y1 = view
    # Beyond the view by half its size on each side, for a user who zooms out.
    dx, dy = (x1 - x0) / 2, (y1 - y0) / 2
    log_grid(rec, view, grid_bounds_m=(x0 - dx, x1 + dx, y0 - dy, y1 + dy), metres_per_px=scale)
    return scale


def write_run_rrd(
    run: RunData,
    path: str | os.PathLike[str],
    *,
    blueprint: rrb.Blueprint | None = None,
    style: RecordingStyle = RecordingStyle(),
) -> Path:
    """Write one run as one recording (id from `recording_id_for`) to an `.rrd` file."""
    rec = new_stream(recording_id_for(run))
    rec.save(os.fspath(path), default_blueprint=blueprint or default_blueprint([run], style=style))
    _send_properties(rec, run.name, run.start_ns, run.properties)
    for root in SCENE_ROOTS:
        rec.log(root, Y_UP, static=True)
    scale = log_scene_grid(rec, [run], style=style)
    log_run(rec, run, style=style, scale_m_per_px=scale)
    log_impact_instants(rec, [i.stamp_ns for i in run.impacts], run.start_ns, plot_ranges([run]))
    rec.flush()
    rec.disconnect()
    return Path(path)


def write_comparison_rrd(
    runs: Sequence[RunData],
    path: str | os.PathLike[str],
    *,
    blueprint: rrb.Blueprint | None = None,
    style: RecordingStyle = RecordingStyle(),
) -> Path:
    """Write the comparison recording: every run under /runs/<run>, plots overlaid, sim_time.

    Run k is drawn in shades of its own hue (`run_colors`); only the first run's vehicles are
    named in the scene, and a legend at the view's top-left names every run's vehicles.
    """
    rec = new_stream(comparison_recording_id(runs))
    rec.save(os.fspath(path), default_blueprint=blueprint or default_blueprint(runs, style=style))
    props = {f'{entity_key(r.name)}.{k}': v for r in runs for k, v in r.properties.items()}
    props['runs'] = ', '.join(r.name for r in runs)
    _send_properties(
        rec,
        'comparison: ' + ' | '.join(r.name for r in runs),
        min(r.start_ns for r in runs),
        props,
    )
    for root in (RUNS_PREFIX, SCENE_ROOT):
        rec.log(root, Y_UP, static=True)
    scale = log_scene_grid(rec, runs, style=style)
    avoid = [line for r in runs for i in r.impacts for line in impact_lines(i, style)]
    legend = []
    for k, run in enumerate(runs):
        key = entity_key(run.name)
        look = RunLook(
            colors=run_colors(k, len(run.tracks)),
            accent=run_accent(k),
            tag=run.name,
            row=k,
            rows=len(runs),
            label_vehicles=k == 0,
        )
        log_run(
            rec,
            run,
            prefix=f'{RUNS_PREFIX}/{key}',
            plot_group=f'/{key}',
            look=look,
            style=style,
            with_stamp=False,
            avoid=avoid,
            scale_m_per_px=scale,
        )
        for track, color in zip(run.tracks, look.colors, strict=True):
            dv_kmh = total_delta_v_mps(track.vehicle_id, run.impacts) * KMH_PER_MPS
            legend.append((f'{track.vehicle_id} {run.name}: delta-V {dv_kmh:.1f} km/h', color))
    log_legend(
        rec,
        legend,
        view_extent_m(scene_bounds_m(runs, style=style), style.scene_view_px),
        metres_per_px=scale,
    )
    # On sim_time only: each impact at its time from its own run's start.
    sim_ns = [i.stamp_ns - r.start_ns for r in runs for i in r.impacts]
    log_impact_instants(rec, sim_ns, 0, plot_ranges(runs), with_stamp=False)
    rec.flush()
    rec.disconnect()
    return Path(path)


@dataclass(frozen=True)
class BuiltRecording:
    """One recording as `.rrd` bytes (it includes the default blueprint)."""

    name: str
    recording_id: str
    kind: str  # 'run' | 'comparison'
    rrd: bytes


def build_recording(
    runs: Sequence[RunData],
    *,
    compare: bool | None = None,
    style: RecordingStyle = RecordingStyle(),
    blueprint: rrb.Blueprint | None = None,
    runs_too: bool = True,
) -> list[BuiltRecording]:
    """Build one recording per run and, for several runs (or `compare=True`), a comparison.

    All recordings share `application_id` 'crash_analysis' and one default blueprint whose
    scene bounds cover every run. `runs_too=False` builds the comparison alone.
    """
    if not runs:
        raise ValueError('build_recording needs at least one run, got none')
    names = [entity_key(r.name) for r in runs]
    if len(set(names)) != len(names):
        raise ValueError(f'run names must be distinct as entity paths, got {names}')
    compare = _compares(runs, compare)
    blueprint = blueprint or default_blueprint(runs, style=style)
    if not (runs_too or compare):
        raise ValueError('nothing to build: runs_too=False needs the comparison')
    out = []
    with tempfile.TemporaryDirectory(prefix='crash_analysis_rrd_') as tmp:
        for k, run in enumerate(runs if runs_too else ()):
            p = write_run_rrd(run, Path(tmp) / f'{k}.rrd', blueprint=blueprint, style=style)
            out.append(BuiltRecording(run.name, recording_id_for(run), 'run', p.read_bytes()))
        if compare:
            p = write_comparison_rrd(
                runs, Path(tmp) / 'comparison.rrd', blueprint=blueprint, style=style
            )
            out.append(
                BuiltRecording(
                    'comparison', comparison_recording_id(runs), 'comparison', p.read_bytes()
                )
            )
    return out


def _compares(runs: Sequence[RunData], compare: bool | None) -> bool:
    return len(runs) > 1 if compare is None else compare


def rrd_file_paths(
    runs: Sequence[RunData], directory: str | os.PathLike[str], *, compare: bool | None = None
) -> list[Path]:
    """Return the files `save_rrd_files` writes for `runs` into `directory`."""
    names = (['comparison'] if _compares(runs, compare) else []) + [r.name for r in runs]
    return [_rrd_file_path(directory, name) for name in names]


def _rrd_file_path(directory: str | os.PathLike[str], name: str) -> Path:
    return Path(directory) / f'{entity_key(name)}.rrd'


def merge_rrd(
    inputs: Sequence[str | os.PathLike[str]],
    output: str | os.PathLike[str],
    *,
    env: Mapping[str, str] | None = None,
) -> Path:
    """Merge `.rrd` files into one file with several recordings (`rerun rrd merge`).

    Plain concatenation does not work in 0.41: each file ends in a footer with a CRC.
    """
    result = subprocess.run(
        [
            rerun_executable(),
            'rrd',
            'merge',
            *(os.fspath(f) for f in inputs),
            '-o',
            os.fspath(output),
        ],
        env=dict(env) if env is not None else telemetry_off_env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    if result.returncode != 0:
        raise RuntimeError(f'rerun rrd merge failed ({result.returncode}): {result.stderr}')
    return Path(output)


def save_rrd(
    runs: Sequence[RunData],
    path: str | os.PathLike[str],
    *,
    compare: bool | None = None,
    style: RecordingStyle = RecordingStyle(),
    blueprint: rrb.Blueprint | None = None,
    runs_too: bool = True,
    overwrite: bool = True,
) -> Path:
    """Write the recordings of `runs` (see `build_recording`) into one `.rrd` file.

    Several recordings are merged with `rerun rrd merge` (the comparison first). Which of them
    the viewer shows first is its choice; the recording list (left panel) switches.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f'{path} exists; refusing to overwrite')
    built = build_recording(
        runs, compare=compare, style=style, blueprint=blueprint, runs_too=runs_too
    )
    if len(built) == 1:
        path.write_bytes(built[0].rrd)
        return path
    ordered = sorted(built, key=lambda b: b.kind != 'comparison')
    with tempfile.TemporaryDirectory(prefix='crash_analysis_rrd_') as tmp:
        parts = []
        for k, b in enumerate(ordered):
            part = Path(tmp) / f'{k}.rrd'
            part.write_bytes(b.rrd)
            parts.append(part)
        merged = Path(tmp) / 'merged.rrd'
        merge_rrd(parts, merged)
        shutil.move(merged, path)
    return path


def save_rrd_files(
    runs: Sequence[RunData],
    directory: str | os.PathLike[str],
    *,
    compare: bool | None = None,
    style: RecordingStyle = RecordingStyle(),
    blueprint: rrb.Blueprint | None = None,
) -> list[Path]:
    """Write one `.rrd` per recording into `directory`: `comparison.rrd`, `<run>.rrd`, ...

    The 0.41 viewer, given one merged file on its command line, listed only one of its
    recordings in my tests; given one file per recording it lists them all.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    built = sorted(
        build_recording(runs, compare=compare, style=style, blueprint=blueprint),
        key=lambda b: b.kind != 'comparison',
    )
    paths = []
    for b in built:
        path = _rrd_file_path(directory, b.name)
        path.write_bytes(b.rrd)
        paths.append(path)
    return paths
