"""Live Rerun logging of a running solver: states and impacts as they come, to a viewer or .rrd."""

from collections import deque
from collections.abc import Mapping
import math
import os
import subprocess
from typing import Any
import uuid

import numpy as np
import rerun as rr

from crash_analysis.core.units import KMH_PER_MPS
from crash_analysis.viz.rerun_logger import (
    default_blueprint,
    new_stream,
    SCENE_ROOTS,
    vehicle_color,
    Y_UP,
)
from crash_analysis.viz.run_data import (
    DEFAULT_LENGTH_M,
    DEFAULT_WIDTH_M,
    footprint_corners_m,
    ImpactMarker,
    VehicleTrack,
)
from crash_analysis.viz.run_drawing import (
    contact_color,
    contact_outlines_m,
    DEFAULT_SCENE_BOUNDS_M,
    entity_key,
    impact_lines,
    IMPACTS_PATH,
    impulse_label,
    impulse_label_anchor_m,
    log_impact_instants,
    log_impact_marks,
    PLOTS,
    PLOTS_PREFIX,
    RecordingStyle,
    RunLook,
    set_time,
    value_range,
)
from crash_analysis.viz.scene import (
    below_outline_m,
    Bounds,
    clear_of_segments,
    label_size,
    log_grid,
    metres_per_px,
    Segment,
    view_extent_m,
)
from crash_analysis.viz.viewer import (
    connect_host,
    rerun_executable,
    telemetry_off_env,
    VIEWER_BIND,
)


HISTORY_SAMPLES = 64  # raw states kept per vehicle, to place the outline at a contact instant
GRID_STEP_M = 20.0  # the live grid grows by whole steps of this as the vehicles move


class LiveRerunLogger:
    """Log vehicle states and impacts incrementally while a graph runs.

    Exactly one sink: `url` (a running viewer, `rr.connect_grpc`), `rrd_path` (`rr.save`),
    `spawn=True` (start a viewer listening on `viewer_bind`:`viewer_port`, loopback by default,
    with `memory_limit`: when reached the viewer drops the oldest data) or `serve=True` (an
    in-process gRPC server holding at most `server_memory_limit`, on `grpc_port`).
    States are decimated per vehicle to at most `max_rate_hz`; impacts are never dropped.
    """

    def __init__(
        self,
        run_name: str,
        *,
        url: str | None = None,
        rrd_path: str | os.PathLike[str] | None = None,
        spawn: bool = False,
        serve: bool = False,
        memory_limit: str = '1GiB',
        server_memory_limit: str = '512MiB',
        grpc_port: int | None = None,
        viewer_port: int = 9876,
        viewer_bind: str = VIEWER_BIND,
        max_rate_hz: float = 30.0,
        start_ns: int | None = None,
        properties: Mapping[str, str] | None = None,
        style: RecordingStyle = RecordingStyle(),  # noqa: B008 - a frozen value
        scene_bounds_m: tuple[float, float, float, float] | None = None,
        recording_id: str | None = None,
    ) -> None:
        if sum((url is not None, rrd_path is not None, spawn, serve)) != 1:
            raise ValueError(
                'give exactly one sink: url, rrd_path, spawn or serve; got '
                f'url={url!r}, rrd_path={rrd_path!r}, spawn={spawn}, serve={serve}'
            )
        if not max_rate_hz > 0:
            raise ValueError(f'max_rate_hz must be > 0, got {max_rate_hz}')
        self.run_name = run_name
        self.style = (
            style
            if scene_bounds_m is None
            else RecordingStyle(**{**style.__dict__, 'scene_bounds_m': scene_bounds_m})
        )
        self._min_period_ns = int(1e9 / max_rate_hz)
        self._start_ns = start_ns
        self._last_ns: dict[str, int] = {}
        self._footprints: dict[str, tuple[float, float, float | None, float | None]] = {}
        self._colors: dict[str, tuple[int, int, int]] = {}
        self._impacts = 0
        self._delta_v_mps: dict[str, float] = {}
        # (stamp_ns, x, y, yaw) of the latest raw states, decimated or not.
        self._history: dict[str, deque[tuple[int, float, float, float]]] = {}
        self._avoid: list[Segment] = []  # the lines of the impacts so far, labels keep off
        self._at_contact: dict[str, list[np.ndarray]] = {}
        self._ranges: dict[str, tuple[float, float]] = {q: (0.0, 1.0) for q, _ in PLOTS}
        self._grid_bounds: Bounds | None = None
        # Labels are laid out for the view the blueprint opens on (its default without bounds).
        self._view_m = view_extent_m(
            self.style.scene_bounds_m or DEFAULT_SCENE_BOUNDS_M, self.style.scene_view_px
        )
        self._scale_m_per_px = metres_per_px(self._view_m, self.style.scene_view_px)
        self.states_logged = 0
        self.states_dropped = 0
        self.serve_url: str | None = None
        self.viewer_process: subprocess.Popen[bytes] | None = None
        # A fresh id per session unless given: two live sessions of one scenario must not merge
        # into one recording in a viewer that stays open.
        rid = recording_id or str(uuid.uuid4())
        self.recording_id = rid
        self._rec = new_stream(rid)
        blueprint = default_blueprint(style=self.style)
        if rrd_path is not None:
            self._rec.save(os.fspath(rrd_path), default_blueprint=blueprint)
        elif url is not None:
            self._rec.connect_grpc(url, default_blueprint=blueprint)
        elif spawn:
            # Started here rather than by rr.spawn so that the viewer gets the telemetry-off
            # environment and the rerun next to this interpreter.
            self.viewer_process = subprocess.Popen(
                [
                    rerun_executable(),
                    '--bind',
                    viewer_bind,
                    '--port',
                    str(viewer_port),
                    '--memory-limit',
                    memory_limit,
                    '--expect-data-soon',
                ],
                env=telemetry_off_env(),
                start_new_session=True,
            )
            self._rec.connect_grpc(
                f'rerun+http://{connect_host(viewer_bind)}:{viewer_port}/proxy',
                default_blueprint=blueprint,
            )
        else:
            self.serve_url = self._rec.serve_grpc(
                grpc_port=grpc_port,
                default_blueprint=blueprint,
                server_memory_limit=server_memory_limit,
            )
        self._rec.send_recording_name(run_name)
        if properties:
            values: dict[str, Any] = {entity_key(k): str(v) for k, v in sorted(properties.items())}
            self._rec.send_property('run', rr.AnyValues(**values))
        for root in SCENE_ROOTS:
            self._rec.log(root, Y_UP, static=True)
        if self.style.scene_bounds_m is not None:
            x0, x1, y0, y1 = self._view_m
            self._cover(np.array([[x0, y0], [x1, y1]]))

    @property
    def recording(self) -> rr.RecordingStream:
        """Return the underlying recording stream."""
        return self._rec

    def _color(self, vehicle_id: str) -> tuple[int, int, int]:
        if vehicle_id not in self._colors:
            self._colors[vehicle_id] = vehicle_color(len(self._colors))
            key = entity_key(vehicle_id)
            color = self._colors[vehicle_id]
            self._rec.log(
                f'/vehicles/{key}/footprint',
                rr.LineStrips2D.from_fields(
                    colors=[color], radii=self.style.footprint_radius_m, draw_order=30.0
                ),
                static=True,
            )
            self._rec.log(
                f'/vehicles/{key}/label',
                rr.Points2D.from_fields(
                    colors=[color],
                    radii=0.0,
                    labels=[vehicle_id],
                    show_labels=True,
                    draw_order=33.0,
                ),
                static=True,
            )
            self._rec.log(
                f'/vehicles/{key}/cg',
                rr.Points2D.from_fields(colors=[color], radii=0.12),
                static=True,
            )
            self._rec.log(
                f'/vehicles/{key}/velocity',
                rr.Arrows2D.from_fields(colors=[color], radii=0.06),
                static=True,
            )
            for quantity, _ in PLOTS:
                self._rec.log(
                    f'{PLOTS_PREFIX}/{quantity}/{key}',
                    rr.SeriesLines(colors=[color], names=[vehicle_id], widths=[2.0]),
                    static=True,
                )
        return self._colors[vehicle_id]

    def _cover(self, points_m: np.ndarray) -> None:
        """Grow the grid (static, re-logged) to cover these points (K, 2), m, with room."""
        lo, hi = points_m.min(axis=0), points_m.max(axis=0)
        if self._grid_bounds is not None:
            x0, x1, y0, y1 = self._grid_bounds
            if x0 <= lo[0] and hi[0] <= x1 and y0 <= lo[1] and hi[1] <= y1:
                return
            lo, hi = np.minimum(lo, (x0, y0)), np.maximum(hi, (x1, y1))
        step = GRID_STEP_M
        bounds = (
            math.floor(lo[0] / step - 1) * step,
            math.ceil(hi[0] / step + 1) * step,
            math.floor(lo[1] / step - 1) * step,
            math.ceil(hi[1] / step + 1) * step,
        )
        self._grid_bounds = bounds
        # Labelled along the edges of the view when it is known, else of the grid.
        log_grid(
            self._rec,
            self._view_m if self.style.scene_bounds_m is not None else bounds,
            grid_bounds_m=bounds,
            metres_per_px=self._scale_m_per_px,
        )

    def set_footprint(
        self,
        vehicle_id: str,
        *,
        length_m: float,
        width_m: float,
        cg_to_front_m: float | None = None,
        cg_to_left_m: float | None = None,
    ) -> None:
        """Set the rectangle drawn for `vehicle_id` (m; None offsets = centred CG)."""
        if not (length_m > 0 and width_m > 0):
            raise ValueError(
                f'footprint of {vehicle_id!r} must be positive, got '
                f'length {length_m} m, width {width_m} m'
            )
        self._footprints[vehicle_id] = (length_m, width_m, cg_to_front_m, cg_to_left_m)
        self._color(vehicle_id)

    def log_state(
        self,
        vehicle_id: str,
        stamp_ns: int,
        x: float,
        y: float,
        yaw: float,
        vx: float,
        vy: float,
        yaw_rate: float,
    ) -> bool:
        """Log one state (m, rad, m/s, rad/s, world frame); return False if decimated away."""
        history = self._history.setdefault(vehicle_id, deque(maxlen=HISTORY_SAMPLES))
        history.append((int(stamp_ns), float(x), float(y), float(yaw)))
        last = self._last_ns.get(vehicle_id)
        if last is not None and 0 <= stamp_ns - last < self._min_period_ns:
            self.states_dropped += 1
            return False
        self._last_ns[vehicle_id] = stamp_ns
        if self._start_ns is None:
            self._start_ns = int(stamp_ns)
        self._color(vehicle_id)
        track = self._track(vehicle_id, [(int(stamp_ns), x, y, yaw)])
        corners = footprint_corners_m(track)
        self._cover(corners[0])
        key = entity_key(vehicle_id)
        rec = self._rec
        set_time(rec, stamp_ns, self._start_ns)
        rec.log(f'/vehicles/{key}/footprint', rr.LineStrips2D.from_fields(strips=corners))
        anchor = clear_of_segments(
            below_outline_m(corners),
            track.stamp_ns,
            label_size(vehicle_id, self._scale_m_per_px),
            self._avoid,
        )
        rec.log(f'/vehicles/{key}/label', rr.Points2D.from_fields(positions=anchor))
        rec.log(f'/vehicles/{key}/cg', rr.Points2D.from_fields(positions=[[x, y]]))
        rec.log(
            f'/vehicles/{key}/velocity',
            rr.Arrows2D.from_fields(
                origins=[[x, y]],
                vectors=[[vx * self.style.velocity_arrow_s, vy * self.style.velocity_arrow_s]],
            ),
        )
        speed_kmh = math.hypot(vx, vy) * KMH_PER_MPS
        delta_v_kmh = self._delta_v_mps.get(vehicle_id, 0.0) * KMH_PER_MPS
        for quantity, value in (
            ('speed_kmh', speed_kmh),
            ('yaw_rate_rad_s', yaw_rate),
            ('delta_v_kmh', delta_v_kmh),
        ):
            rec.log(f'{PLOTS_PREFIX}/{quantity}/{key}', rr.Scalars(float(value)))
            self._ranges[quantity] = value_range([*self._ranges[quantity], value])
        self.states_logged += 1
        return True

    def _track(
        self, vehicle_id: str, states: list[tuple[int, float, float, float]]
    ) -> VehicleTrack:
        """Return `states` (stamp_ns, x, y, yaw) of a vehicle as a track with its footprint."""
        length, width, front, left = self._footprints.get(
            vehicle_id, (DEFAULT_LENGTH_M, DEFAULT_WIDTH_M, None, None)
        )
        rows = np.array(states, dtype=float).reshape(-1, 4)
        n = rows.shape[0]
        return VehicleTrack(
            vehicle_id,
            length,
            width,
            front,
            left,
            np.array([s[0] for s in states], np.int64),
            rows[:, 1:3],
            rows[:, 3],
            np.zeros((n, 2)),
            np.zeros(n),
        )

    def log_impact(self, marker: ImpactMarker) -> None:
        """Log an impact (never decimated): event text, arrow, contact plane, labels, delta-V.

        Also the vehicles' outlines at the contact instant (from the latest raw states) and the
        impact instant on the plots.
        """
        if self._start_ns is None:
            self._start_ns = int(marker.stamp_ns)
        rec = self._rec
        self._avoid += impact_lines(marker, self.style)
        set_time(rec, marker.stamp_ns, self._start_ns)
        anchor = impulse_label_anchor_m(
            marker,
            text=impulse_label(marker),
            look=RunLook(),
            style=self.style,
            avoid=self._avoid,
            scale_m_per_px=self._scale_m_per_px,
        )
        log_impact_marks(
            rec, IMPACTS_PATH, marker, self._impacts, style=self.style, label_anchor_m=anchor
        )
        for k, vid in enumerate(marker.vehicle_ids):
            self._delta_v_mps[vid] = self._delta_v_mps.get(vid, 0.0) + float(
                marker.delta_v_magnitude_mps[k]
            )
            delta_v_kmh = self._delta_v_mps[vid] * KMH_PER_MPS
            rec.log(f'{PLOTS_PREFIX}/delta_v_kmh/{entity_key(vid)}', rr.Scalars(delta_v_kmh))
            speeds_mps = np.linalg.norm(
                [marker.pre_velocity_mps[k], marker.post_velocity_mps[k]], axis=1
            )
            for quantity, values in (
                ('speed_kmh', speeds_mps * KMH_PER_MPS),
                ('yaw_rate_rad_s', [marker.pre_yaw_rate_rad_s[k], marker.post_yaw_rate_rad_s[k]]),
                ('delta_v_kmh', [delta_v_kmh]),
            ):
                self._ranges[quantity] = value_range([*self._ranges[quantity], *values])
            self._log_outline_at_contact(vid, marker)
        log_impact_instants(rec, [marker.stamp_ns], self._start_ns, self._ranges)
        self._impacts += 1

    def _log_outline_at_contact(self, vehicle_id: str, marker: ImpactMarker) -> None:
        """Add the vehicle's outline at the contact instant to its static contact outlines."""
        color = self._color(vehicle_id)
        history = self._history.get(vehicle_id)
        if not history:
            return
        # Sorted: a replay that loops jumps back in time.
        outline = contact_outlines_m(self._track(vehicle_id, sorted(history)), [marker])
        self._at_contact.setdefault(vehicle_id, []).extend(outline)
        self._rec.log(
            f'/vehicles/{entity_key(vehicle_id)}/footprint_at_contact',
            rr.LineStrips2D(
                self._at_contact[vehicle_id],
                colors=[contact_color(color)],
                radii=self.style.contact_footprint_radius_m,
                draw_order=28.0,
            ),
            static=True,
        )

    def close(self) -> None:
        """Flush and disconnect (an `.rrd` gets its footer)."""
        self._rec.flush()
        self._rec.disconnect()

    def __enter__(self) -> 'LiveRerunLogger':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
