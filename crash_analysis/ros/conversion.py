"""Conversions between ROS 2 messages and the core's values (the only place that knows both)."""

import math
from typing import Any, TypeVar

from builtin_interfaces.msg import Time
from crash_analysis_msgs.msg import ImpactResult as ImpactResultMsg
from crash_analysis_msgs.msg import PlanarState, VehicleState
from crash_analysis_msgs.msg import VehicleProperties as VehiclePropertiesMsg
from geometry_msgs.msg import Point, Vector3
from nav_msgs.msg import Odometry
import numpy as np

from crash_analysis.core.contact import ContactEvent, StateSample
from crash_analysis.core.pipeline import SolvedImpact
from crash_analysis.core.units import KMH_PER_MPS
from crash_analysis.core.vehicle import VehicleProperties


NS_PER_S = 1_000_000_000
PlanarStateOrState = TypeVar('PlanarStateOrState', PlanarState, VehicleState)


def stamp_ns_from_msg(stamp: Time) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def time_msg_from_ns(stamp_ns: int) -> Time:
    """Return integer nanoseconds as builtin_interfaces/Time."""
    return Time(sec=stamp_ns // NS_PER_S, nanosec=stamp_ns % NS_PER_S)


def _check_finite(where: str, **values: float) -> None:
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f'{where}: {name} must be finite, got {value!r}')


def sample_from_state_msg(msg: VehicleState) -> StateSample:
    """Return the core sample of a VehicleState; raises ValueError on a non-finite field."""
    return sample_from_state_values(
        msg.vehicle_id,
        stamp_ns_from_msg(msg.header.stamp),
        msg.x,
        msg.y,
        msg.yaw,
        msg.vx,
        msg.vy,
        msg.yaw_rate,
    )


def sample_from_state_values(
    vehicle_id: str,
    stamp_ns: int,
    x: float,
    y: float,
    yaw: float,
    vx: float,
    vy: float,
    yaw_rate: float,
) -> StateSample:
    """Return the core sample of a VehicleState's values; ValueError on a non-finite one."""
    _check_finite(f'vehicle {vehicle_id!r}', x=x, y=y, yaw=yaw, vx=vx, vy=vy, yaw_rate=yaw_rate)
    return StateSample(
        vehicle_id=vehicle_id,
        stamp_ns=stamp_ns,
        position_m=(x, y),
        yaw_rad=yaw,
        velocity_mps=(vx, vy),
        yaw_rate_rad_s=yaw_rate,
    )


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw (rad, about world z) of a unit quaternion, ZYX convention."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def roll_pitch_from_quaternion(x: float, y: float, z: float, w: float) -> tuple[float, float]:
    """Return (roll, pitch) in rad of a quaternion (normalised here), ZYX convention."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch


def sample_from_odometry(msg: Odometry, vehicle_id: str) -> StateSample:
    """Return the core sample of a nav_msgs/Odometry.

    The pose is in header.frame_id (the world frame); the twist is in child_frame_id (the
    body frame), so its linear part is rotated into the world frame by the vehicle's yaw.
    """
    position = msg.pose.pose.position
    q = msg.pose.pose.orientation
    linear = msg.twist.twist.linear
    _check_finite(
        f'vehicle {vehicle_id!r}',
        x=position.x,
        y=position.y,
        qx=q.x,
        qy=q.y,
        qz=q.z,
        qw=q.w,
        vx=linear.x,
        vy=linear.y,
        yaw_rate=msg.twist.twist.angular.z,
    )
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if not 0.99 < norm < 1.01:
        raise ValueError(
            f'vehicle {vehicle_id!r}: orientation must be a unit quaternion, got norm {norm:.6g}'
        )
    yaw = yaw_from_quaternion(q.x / norm, q.y / norm, q.z / norm, q.w / norm)
    cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
    world_from_body_velocity = (
        cos_yaw * linear.x - sin_yaw * linear.y,
        sin_yaw * linear.x + cos_yaw * linear.y,
    )
    return StateSample(
        vehicle_id=vehicle_id,
        stamp_ns=stamp_ns_from_msg(msg.header.stamp),
        position_m=(position.x, position.y),
        yaw_rad=yaw,
        velocity_mps=world_from_body_velocity,
        yaw_rate_rad_s=msg.twist.twist.angular.z,
    )


def state_msg_from_sample(sample: StateSample, frame_id: str) -> VehicleState:
    """Return a VehicleState message of a core sample."""
    return fill_state_msg(VehicleState(), sample, frame_id)


# Slots. On the solver's latency path each rosidl property setter is a Python call (2 us per
# VehicleState hot, 20 us cold); fill_state_msg and impact_msg_from_solved write the slots
# behind the properties instead, converting every value to the field's Python type (float,
# int, bool, str, list of str) as the setters require. test_message_conversion checks their
# messages through rclpy's own serializer, which rejects a value of the wrong type.


def fill_state_msg(msg: VehicleState, sample: StateSample, frame_id: str) -> VehicleState:
    """Write a core sample into an existing VehicleState message and return it (slots)."""
    header = msg._header
    header._stamp._sec, header._stamp._nanosec = divmod(int(sample.stamp_ns), NS_PER_S)
    header._frame_id = str(frame_id)
    msg._vehicle_id = str(sample.vehicle_id)
    return fill_planar_msg(msg, sample)


def fill_planar_msg(msg: PlanarStateOrState, sample: StateSample) -> PlanarStateOrState:
    """Write a core sample's pose and velocities into a PlanarState or VehicleState (slots)."""
    msg._x, msg._y = float(sample.position_m[0]), float(sample.position_m[1])
    msg._yaw = float(sample.yaw_rad)
    msg._vx, msg._vy = float(sample.velocity_mps[0]), float(sample.velocity_mps[1])
    msg._yaw_rate = float(sample.yaw_rate_rad_s)
    return msg


def _optional(value: float) -> float | None:
    return None if math.isnan(value) else value


def _nan_if_none(value: float | None) -> float:
    return math.nan if value is None else float(value)


# VehicleProperties' optional chassis fields: core field, message field, whether it must be > 0.
_CHASSIS_FIELDS = (
    ('wheelbase_m', 'wheelbase', True),
    ('cg_to_front_axle_m', 'cg_to_front_axle', True),
    ('track_m', 'track', True),
    ('cg_height_m', 'cg_height', False),
    ('tyre_cornering_stiffness_n_per_rad', 'tyre_cornering_stiffness', True),
)


def chassis_from_msg(msg: Any) -> dict[str, Any]:
    """Return the chassis keyword arguments of core VehicleProperties from a properties message.

    A NaN is None, the run-out model's default; so is a 0 in a field that must be > 0 (what an
    unset field holds). ``msg`` may be a decoded recording of an older definition: a field it
    lacks is left out, to the core's default.
    """
    chassis: dict[str, Any] = {}
    for field, name, positive in _CHASSIS_FIELDS:
        if hasattr(msg, name):
            value = float(getattr(msg, name))
            unset = math.isnan(value) or (positive and value == 0.0)
            chassis[field] = None if unset else value
    if hasattr(msg, 'wheel_brake'):
        chassis['wheels'] = tuple(float(fraction) for fraction in msg.wheel_brake)
    if hasattr(msg, 'steer'):
        chassis['steer_rad'] = float(msg.steer)
    return chassis


def properties_from_msg(msg: VehiclePropertiesMsg, *, fixed: bool = False) -> VehicleProperties:
    """Return the core properties of a VehicleProperties message.

    NaN offsets centre the CG; the chassis as `chassis_from_msg` reads it. Raises ValueError
    naming a value that is not physical.
    """
    return VehicleProperties(
        vehicle_id=msg.vehicle_id,
        mass_kg=msg.mass,
        yaw_inertia_kg_m2=msg.yaw_inertia,
        length_m=msg.length,
        width_m=msg.width,
        cg_to_front_m=_optional(msg.cg_to_front),
        cg_to_left_m=_optional(msg.cg_to_left),
        fixed=fixed,
        **chassis_from_msg(msg),
    )


def properties_msg_from_properties(properties: VehicleProperties) -> VehiclePropertiesMsg:
    """Return the VehicleProperties message of core properties (None as NaN)."""
    return VehiclePropertiesMsg(
        vehicle_id=properties.vehicle_id,
        mass=float(properties.mass_kg),
        yaw_inertia=float(properties.yaw_inertia_kg_m2),
        length=float(properties.length_m),
        width=float(properties.width_m),
        cg_to_front=_nan_if_none(properties.cg_to_front_m),
        cg_to_left=_nan_if_none(properties.cg_to_left_m),
        wheelbase=_nan_if_none(properties.wheelbase_m),
        cg_to_front_axle=_nan_if_none(properties.cg_to_front_axle_m),
        track=_nan_if_none(properties.track_m),
        cg_height=_nan_if_none(properties.cg_height_m),
        tyre_cornering_stiffness=_nan_if_none(properties.tyre_cornering_stiffness_n_per_rad),
        wheel_brake=[float(fraction) for fraction in properties.wheels],
        steer=float(properties.steer_rad),
    )


def _set_xy(target: Point | Vector3, xy: tuple[float, float]) -> None:
    target._x, target._y = float(xy[0]), float(xy[1])  # slots, see fill_state_msg


def impact_msg_from_solved(
    solved: SolvedImpact,
    *,
    frame_id: str,
    impact_index: int,
    solve_time_s: float,
    fixed: tuple[bool, bool] = (False, False),
    into: ImpactResultMsg | None = None,
) -> ImpactResultMsg:
    """Return the ImpactResult message carrying every output of one solved impact.

    With ``into``, every field of that message is overwritten and it is returned: a publisher
    that reuses one message saves building its 16 sub-messages on each impact (rclpy copies a
    message out when it is published, so reuse after publish() is safe). Slots are written
    directly, see the note above fill_state_msg.
    """
    event, result, settings = solved.event, solved.result, solved.settings
    msg = ImpactResultMsg() if into is None else into
    header = msg._header
    header._stamp._sec, header._stamp._nanosec = divmod(int(event.stamp_ns), NS_PER_S)
    header._frame_id = str(frame_id)
    msg._impact_index = int(impact_index)
    msg._episode = int(event.episode)
    msg._model = str(result.model)
    msg._convention = str(result.convention)
    msg._regime = str(result.regime)
    msg._restitution = float(settings.restitution)
    msg._friction = float(settings.friction)
    msg._impulse_ratio = float(result.impulse_ratio)
    msg._critical_impulse_ratio = float(result.critical_impulse_ratio)
    _set_xy(msg._contact_point, event.point_m)
    _set_xy(msg._first_contact_point, event.first_contact_point_m)
    _set_xy(msg._contact_normal, event.normal)
    msg._contact_feature = str(event.feature)
    _set_xy(msg._impulse, result.impulse_ns)
    msg._normal_impulse = float(result.normal_impulse_ns)
    msg._tangential_impulse = float(result.tangential_impulse_ns)
    before, after = result.relative_velocity_before_mps, result.relative_velocity_after_mps
    msg._relative_normal_velocity_before = float(before[0])
    msg._relative_tangential_velocity_before = float(before[1])
    msg._relative_normal_velocity_after = float(after[0])
    msg._relative_tangential_velocity_after = float(after[1])
    post_states = solved.post_impact_states()
    for index, target in enumerate((msg._vehicle_1, msg._vehicle_2)):
        outcome = result.vehicles[index]
        target._vehicle_id = str(event.vehicle_ids[index])
        fill_planar_msg(target._pre_impact, event.states[index])
        fill_planar_msg(target._post_impact, post_states[index])
        _set_xy(target._lever_arm, event.lever_arms_m[index])
        _set_xy(target._delta_v, outcome.delta_v_mps)
        target._delta_v_magnitude = float(outcome.delta_v_magnitude_mps)
        target._pdof = float(outcome.pdof_deg)
        target._pdof_clock = int(outcome.pdof_clock)
        target._delta_yaw_rate = float(outcome.delta_yaw_rate_rad_s)
        target._ees = float(outcome.ees_mps)
        target._kinetic_energy_before = float(outcome.kinetic_energy_before_j)
        target._kinetic_energy_after = float(outcome.kinetic_energy_after_j)
        target._fixed = bool(fixed[index])
    energy = result.energy
    msg._kinetic_energy_before = float(energy.kinetic_before_j)
    msg._kinetic_energy_after = float(energy.kinetic_after_j)
    msg._energy_dissipated = float(energy.dissipated_j)
    msg._energy_dissipated_normal = float(energy.dissipated_normal_j)
    msg._energy_dissipated_tangential = float(energy.dissipated_tangential_j)
    msg._linear_momentum_residual = float(result.residuals.linear_momentum)
    msg._angular_momentum_residual = float(result.residuals.angular_momentum)
    msg._energy_residual = float(result.residuals.energy)
    msg._solve_time = float(solve_time_s)
    msg._warnings = [str(warning) for warning in result.warnings]
    return msg


def contact_event_from_impact_msg(msg: ImpactResultMsg) -> ContactEvent:
    """Return the contact an ImpactResult was solved for (its pre-impact states and plane)."""
    vehicles = (msg.vehicle_1, msg.vehicle_2)
    stamp_ns = stamp_ns_from_msg(msg.header.stamp)
    states = tuple(
        sample_from_state_values(
            v.vehicle_id,
            stamp_ns,
            v.pre_impact.x,
            v.pre_impact.y,
            v.pre_impact.yaw,
            v.pre_impact.vx,
            v.pre_impact.vy,
            v.pre_impact.yaw_rate,
        )
        for v in vehicles
    )
    return ContactEvent(
        kind='impact',
        vehicle_ids=(vehicles[0].vehicle_id, vehicles[1].vehicle_id),
        stamp_ns=stamp_ns,
        states=(states[0], states[1]),
        point_m=(msg.contact_point.x, msg.contact_point.y),
        normal=(msg.contact_normal.x, msg.contact_normal.y),
        feature=msg.contact_feature,
        lever_arms_m=(
            (vehicles[0].lever_arm.x, vehicles[0].lever_arm.y),
            (vehicles[1].lever_arm.x, vehicles[1].lever_arm.y),
        ),
        episode=msg.episode,
        first_contact_point_m=(msg.first_contact_point.x, msg.first_contact_point.y),
    )


def impact_msg_to_dict(msg: ImpactResultMsg) -> dict:
    """Return the key numbers of an ImpactResult message as a plain dict (for tables, JSON)."""
    vehicles = []
    for vehicle in (msg.vehicle_1, msg.vehicle_2):
        vehicles.append(
            {
                'id': vehicle.vehicle_id,
                'speed_before_kmh': math.hypot(vehicle.pre_impact.vx, vehicle.pre_impact.vy)
                * KMH_PER_MPS,
                'speed_after_kmh': math.hypot(vehicle.post_impact.vx, vehicle.post_impact.vy)
                * KMH_PER_MPS,
                'yaw_rate_before_rad_s': vehicle.pre_impact.yaw_rate,
                'yaw_rate_after_rad_s': vehicle.post_impact.yaw_rate,
                'delta_v_mps': vehicle.delta_v_magnitude,
                'pdof_deg': vehicle.pdof,
                'ees_mps': vehicle.ees,
                'lever_arm_m': [vehicle.lever_arm.x, vehicle.lever_arm.y],
            }
        )
    return {
        'stamp_ns': stamp_ns_from_msg(msg.header.stamp),
        'model': msg.model,
        'regime': msg.regime,
        'restitution': msg.restitution,
        'impulse_ns': math.hypot(msg.impulse.x, msg.impulse.y),
        'normal_impulse_ns': msg.normal_impulse,
        'tangential_impulse_ns': msg.tangential_impulse,
        'contact_point_m': [msg.contact_point.x, msg.contact_point.y],
        'contact_normal': [msg.contact_normal.x, msg.contact_normal.y],
        'contact_feature': msg.contact_feature,
        'energy_dissipated_j': msg.energy_dissipated,
        'vehicles': vehicles,
    }


def planar_from_odometry_columns(
    qx: np.ndarray,
    qy: np.ndarray,
    qz: np.ndarray,
    qw: np.ndarray,
    vx_body: np.ndarray,
    vy_body: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (yaw rad, vx, vy m/s in the world frame) of Odometry columns, each shape (N,).

    As `sample_from_odometry`, for many samples: the quaternion normalised, the twist's
    linear part (child_frame_id, the body frame) rotated into the world frame by the yaw.
    """
    norm = np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    x, y, z, w = qx / norm, qy / norm, qz / norm, qw / norm
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    cos_yaw, sin_yaw = np.cos(yaw), np.sin(yaw)
    return yaw, cos_yaw * vx_body - sin_yaw * vy_body, sin_yaw * vx_body + cos_yaw * vy_body
