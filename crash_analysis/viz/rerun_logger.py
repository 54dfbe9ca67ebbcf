"""Rerun recordings of crash runs: replay one run, compare several, log a live graph.

Entity paths follow the ROS topics (`/vehicles/<id>/footprint`, `/crash_analysis/impacts`), time
series live under `/plots/<quantity>_<unit>/<vehicle>` (speeds and delta-V in km/h, yaw rate in
rad/s). Two timelines: `ros2_timestamp` (header stamps, as Rerun's MCAP importer names it) and
`sim_time` (duration from the run's start). A comparison recording holds every run under
`/runs/<run>/...` and overlays their plots under `/plots/<quantity>_<unit>/<run>/<vehicle>`, all
on `sim_time`. The metric grid and a comparison's legend live under `/scene` (viz/scene.py draws
them). This module holds the recordings' identities, the default blueprint and the builders; the
drawing of one run is viz/run_drawing.py's. See docs/rerun.md.

No rclpy here; the ROS node calls `LiveRerunLogger`.
"""

from collections.abc import Mapping, Sequence
import colorsys
import dataclasses
from dataclasses import dataclass
import hashlib
import os
from pathlib import Path
import shutil
import subprocess
import tempfile
from typing import Any, Literal
import uuid

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from crash_analysis.core.units import KMH_PER_MPS
from crash_analysis.viz.run_data import RunData
from crash_analysis.viz.run_drawing import (
    DEFAULT_STYLE,
    entity_key,
    impact_lines,
    IMPACTS_PATH,
    log_impact_instants,
    log_run,
    plot_ranges,
    PLOTS,
    PLOTS_PREFIX,
    RecordingStyle,
    RunLook,
    scene_bounds_m,
    TIMELINE_SIM,
    total_delta_v_mps,
    VEHICLE_COLORS,
)
from crash_analysis.viz.run_marks import end_pose, end_summary
from crash_analysis.viz.scene import (
    Color,
    grid_spacing_m,
    log_grid,
    log_legend,
    metres_per_px,
    SCENE_ROOT,
    view_extent_m,
)
from crash_analysis.viz.viewer import rerun_executable, telemetry_off_env


APPLICATION_ID = 'crash_analysis'
RUNS_PREFIX = '/runs'
# In a comparison each run gets a hue family (its vehicles are shades of it): azure, orange,
# green, magenta, red, teal; yellow is the impulse's.
RUN_HUES_DEG = (205.0, 28.0, 125.0, 300.0, 355.0, 175.0)

# Rerun's 2-D views draw y down; REP 103 wants y left = up on screen for a top view. A static
# y-flip at each scene root draws the world with y up while every logged value stays in world
# coordinates.
Y_UP = rr.Transform3D(scale=[1.0, -1.0, 1.0])
SCENE_ROOTS = ('/vehicles', '/crash_analysis', SCENE_ROOT)


_Corner = Literal['LeftBottom', 'LeftTop', 'RightBottom', 'RightTop']  # a plot legend's place
_RECORDING_NAMESPACE = uuid.UUID('6c1f3c52-5d0e-4a43-9b7e-1b7a6a0e2f10')


# --- identities, colours, paths --------------------------------------------------------------


def run_digest(run: RunData) -> str:
    """Return a SHA-256 hex digest of a run's name, parameters, tracks and impacts.

    The tracks' chassis and the run's run-out settings count too: the tyre marks depend on them.
    """
    h = hashlib.sha256(run.name.encode())
    for k in sorted(run.properties):
        h.update(f'{k}={run.properties[k]}\n'.encode())
    h.update(repr(run.runout).encode())
    for t in run.tracks:
        h.update(t.vehicle_id.encode())
        values = (getattr(t, f.name) for f in dataclasses.fields(t))
        h.update(repr([v for v in values if not isinstance(v, np.ndarray)]).encode())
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


# --- blueprint -------------------------------------------------------------------------------


def default_blueprint(
    runs: Sequence[RunData] = (),
    *,
    style: RecordingStyle = DEFAULT_STYLE,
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
    style: RecordingStyle = DEFAULT_STYLE,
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
    style: RecordingStyle = DEFAULT_STYLE,
) -> Path:
    """Write the comparison recording: every run under /runs/<run>, plots overlaid, sim_time.

    Run k is drawn in shades of its own hue (`run_colors`); only the first run's vehicles are
    named in the scene, and a legend at the view's top-left names every run's vehicles with
    their delta-V and where they ended (`end_summary`).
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
            label_rest=False,  # the legend says where every run's vehicles ended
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
            text = f'{track.vehicle_id} {run.name}: delta-V {dv_kmh:.1f} km/h'
            if track.stamp_ns.size:
                text += f', {end_summary(end_pose(track))}'
            legend.append((text, color))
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
    style: RecordingStyle = DEFAULT_STYLE,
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
    style: RecordingStyle = DEFAULT_STYLE,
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
    style: RecordingStyle = DEFAULT_STYLE,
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
