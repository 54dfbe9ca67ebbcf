"""A recorded vehicle's tyre marks and rest pose, as a reconstructionist reads them off the road.

The marks are the run-out model's (core.runout.marks) over the recorded motion: each wheel's
path, and where its contact patch slides as a whole (a locked wheel's skid, a yawing car's yaw
marks), on the run's road (`RunData.runout`). The chassis is the vehicle's recorded one
(`properties_from_track`, core.runout's defaults for the values it lacks). Its wheel states are
those after the impact: they apply from the vehicle's first impact on; before it the wheels roll
free and unsteered, as nothing records what the driver did before the crash.
"""

from collections.abc import Mapping, Sequence
import dataclasses
from dataclasses import dataclass
from typing import Any
import warnings

import numpy as np
import rerun as rr

from crash_analysis.core.runout import (
    Chassis,
    chassis_from_properties,
    ChassisArrays,
    REST_SPEED_MPS,
    REST_YAW_RATE_RAD_S,
    Road,
    wheel_marks,
    WheelMarks,
)
from crash_analysis.core.runout.dynamics import OMEGA, STATE_SIZE, VX, VY, WheelSet, X, Y, YAW
from crash_analysis.core.units import KMH_PER_MPS
from crash_analysis.viz.run_data import properties_from_track, VehicleTrack
from crash_analysis.viz.scene import (
    Color,
    log_rest_position,
    log_tyre_marks,
    rest_label,
    Segment,
    TYPICAL_METRES_PER_PX,
)


# Stands in for the mass of a vehicle recorded without one. The marks do not depend on it at the
# default cornering stiffness, which is proportional to the static load: the full-sliding slip
# 3 mu F_z / C is then a ratio of loads, and the slip itself is kinematic.
STAND_IN_MASS_KG = 1500.0
STAND_IN_YAW_INERTIA_KG_M2 = 2500.0


def track_states(track: VehicleTrack) -> np.ndarray:
    """Return the track's samples as run-out states (T, 8): pose, velocity, yaw rate; path 0."""
    states = np.zeros((track.stamp_ns.shape[0], STATE_SIZE))
    states[:, X], states[:, Y] = track.position_m[:, 0], track.position_m[:, 1]
    states[:, YAW] = track.yaw_rad
    states[:, VX], states[:, VY] = track.velocity_mps[:, 0], track.velocity_mps[:, 1]
    states[:, OMEGA] = track.yaw_rate_rad_s
    return states


def marks_chassis(
    track: VehicleTrack, road: Road, parameters: Mapping[str, Any] | None = None
) -> Chassis | None:
    """Return the chassis the vehicle's marks are computed with; None for a fixed vehicle.

    A vehicle recorded without mass gets `STAND_IN_MASS_KG`. Raises ValueError naming a chassis
    value the run-out model refuses (the CG not between the axles, say).
    """
    properties = properties_from_track(track, parameters)
    if properties is None:
        stand_in = dataclasses.replace(
            track, mass_kg=STAND_IN_MASS_KG, yaw_inertia_kg_m2=STAND_IN_YAW_INERTIA_KG_M2
        )
        properties = properties_from_track(stand_in)
    if properties is None or properties.fixed:
        return None
    return chassis_from_properties(properties, road)


def vehicle_marks(
    track: VehicleTrack,
    road: Road,
    *,
    first_impact_ns: int | None,
    parameters: Mapping[str, Any] | None = None,
) -> WheelMarks | None:
    """Return the wheel paths and marks of a recorded vehicle on `road`; None: fixed or no chassis.

    The recorded wheel states (brake, steer) apply from `first_impact_ns` (the vehicle's first
    impact) on, free-rolling wheels before it and throughout when it is None. A chassis the
    run-out model refuses is said in a warning, and the vehicle gets no marks.
    """
    if track.stamp_ns.shape[0] == 0:
        return None
    try:
        after = marks_chassis(track, road, parameters)
    except ValueError as error:
        warnings.warn(f'no tyre marks for {track.vehicle_id!r}: {error}', stacklevel=2)
        return None
    if after is None:
        return None
    before = dataclasses.replace(after, brake=(0.0, 0.0, 0.0, 0.0), steer_rad=0.0)
    t_s = (track.stamp_ns - track.stamp_ns[0]) / 1e9
    states = track_states(track)
    split = track.stamp_ns.shape[0]
    if first_impact_ns is not None:
        split = int(np.searchsorted(track.stamp_ns, first_impact_ns))
    parts = [
        wheel_marks(t_s[rows], states[rows], WheelSet.of(ChassisArrays.of([chassis])))
        for rows, chassis in ((slice(0, split), before), (slice(split, None), after))
    ]
    return WheelMarks(
        t_s=t_s,
        position_m=np.concatenate([p.position_m for p in parts]),
        slip=np.concatenate([p.slip for p in parts]),
        sliding=np.concatenate([p.sliding for p in parts]),
    )


@dataclass(frozen=True)
class EndPose:
    """A vehicle's last recorded state: CG (2,) m and yaw, world frame; speed and yaw rate."""

    position_m: np.ndarray
    yaw_rad: float
    speed_mps: float
    yaw_rate_rad_s: float

    @property
    def at_rest(self) -> bool:
        """Return whether it is at rest by the run-out's thresholds (speed and yaw rate)."""
        return self.speed_mps < REST_SPEED_MPS and abs(self.yaw_rate_rad_s) < REST_YAW_RATE_RAD_S


def end_pose(track: VehicleTrack) -> EndPose:
    """Return the vehicle's last recorded state (the track must not be empty)."""
    return EndPose(
        position_m=np.asarray(track.position_m[-1], float),
        yaw_rad=float(track.yaw_rad[-1]),
        speed_mps=float(track.speed_mps[-1]),
        yaw_rate_rad_s=float(track.yaw_rate_rad_s[-1]),
    )


def end_summary(pose: EndPose) -> str:
    """Return where a vehicle ended: at rest, or still moving at the end of the recording.

    `at rest (2.0, -2.8) m, -22 deg` (heading CCW, in [-180, 180]) or `at the end of the
    recording, moving at 3.2 km/h`.
    """
    if pose.at_rest:
        return rest_label('', pose.position_m, pose.yaw_rad).strip()
    return f'at the end of the recording, moving at {pose.speed_mps * KMH_PER_MPS:.1f} km/h'


def end_label(name: str, pose: EndPose) -> str:
    """Return the end pose's label in the scene: `audi at rest (2.0, -2.8) m, -22 deg`, ..."""
    return f'{name} {end_summary(pose)}'


def log_vehicle_marks(
    rec: rr.RecordingStream,
    entity_path: str,
    track: VehicleTrack,
    road: Road,
    *,
    colour: Color,
    first_impact_ns: int | None,
    parameters: Mapping[str, Any] | None = None,
) -> None:
    """Log a vehicle's wheel paths and tyre marks (`vehicle_marks`) under `entity_path`, static."""
    marks = vehicle_marks(track, road, first_impact_ns=first_impact_ns, parameters=parameters)
    if marks is not None:
        log_tyre_marks(rec, entity_path, marks.position_m, marks.sliding, colour)


def log_end_pose(
    rec: rr.RecordingStream,
    entity_path: str,
    track: VehicleTrack,
    *,
    colour: Color,
    labelled: bool = True,
    avoid: Sequence[Segment] = (),
    metres_per_px: float = TYPICAL_METRES_PER_PX,
) -> None:
    """Log a vehicle's last recorded pose, static: outline, heading, CG and `end_label`.

    `labelled=False` leaves the label out; it keeps off the `avoid` lines.
    """
    if track.stamp_ns.shape[0] == 0:
        return
    pose = end_pose(track)
    log_rest_position(
        rec,
        entity_path,
        pose.position_m,
        pose.yaw_rad,
        end_label(track.vehicle_id, pose) if labelled else '',
        colour=colour,
        footprint=track.footprint,
        avoid=avoid,
        metres_per_px=metres_per_px,
    )
