"""The planar four-wheel vehicle on brush tyres: state derivative for N vehicles at once.

State per vehicle (columns of an (N, 8) array, world frame REP 103): x, y (m), yaw (rad),
vx, vy (m/s), yaw rate (rad/s), and two integrals carried for the reports: the path length of
the CG (m) and the work done by the tyre forces on the vehicle (J, negative).

Tyres: the brush model with a parabolic pressure distribution and isotropic tread stiffness,
for combined slip (Pacejka, Tire and Vehicle Dynamics, 3rd ed., Butterworth-Heinemann 2012,
sec. 3.2-3.3; the same model as Pacejka and Sharp, "Shear force development by pneumatic
tyres in steady state conditions", Vehicle System Dynamics 20, 1991). With V_s the slip velocity
of the contact patch (wheel frame) and V_r the wheel's rolling speed, the theoretical slip is
sigma = |V_s| / |V_r|; with theta = C / (3 mu F_z), C the cornering stiffness, the force
opposes V_s with magnitude

    F = mu F_z (1 - (1 - theta sigma)^3)    for theta sigma < 1 (part of the patch adheres),
    F = mu F_z                               beyond (the whole patch slides),

linear in slip (slope C) for small slip and saturating at the friction circle mu F_z. A braked
wheel of slip ratio s (:mod:`.chassis`) turns at V_r = (1 - s) u_w, so its longitudinal slip
velocity is s u_w; a locked wheel (s = 1) slides with F = mu F_z against its whole patch
velocity. Rolling resistance f_r F_z (1 - s) opposes the wheel's rolling.

Two regularisations keep the equations finite at rest (documented in docs/runout.md). A turning
wheel's |V_r| is taken as sqrt(V_r^2 + ((1 - s) V_SLIP)^2), V_SLIP = 1 m/s: the quasi-steady
brush model's lateral force follows the slip at once, which at low speed u makes the tyres a
damper of rate sum(C) / (m u), unbounded as u -> 0 and far faster than a real tyre, whose
force builds up over its relaxation length (about 0.5 m, so the quasi-steady model holds only
well above sqrt(sum(C) * 0.5 m / m), some 5-7 m/s for a car); the regularisation caps that rate
at sum(C) / (m V_SLIP) and changes the slip by under 0.5 % above 10 m/s. A locked wheel
(s = 1) keeps pure Coulomb sliding, so a skid is exact to the stop. And the rolling
resistance's sign is u_w / sqrt(u_w^2 + V_ROLL^2) with V_ROLL = 0.005 m/s.

Normal loads: static axle loads from the CG position, split equally left and right, plus the
quasi-static longitudinal (m h a_x / L) and lateral (m h a_y / t, shared by the axles in
proportion to their static loads) transfer from the CG height h; a wheel's load never drops
below zero (it lifts, and the other wheels carry the weight). The transfer depends on the
accelerations the loads produce, so it is found by fixed-point passes: the forces are evaluated
LOAD_PASSES times, from the static loads and then from the loads the previous forces imply
(loop gain about mu h / L = 0.15 for a car: the loads of the last pass are within about 2 % of
the transfer from their fixed point).
"""

from dataclasses import dataclass

import numpy as np

from crash_analysis.core.runout.chassis import ChassisArrays, STANDARD_GRAVITY_MPS2


V_SLIP_MPS = 1.0
V_LOCKED_MPS = 0.1
V_ROLL_MPS = 0.005
LOAD_PASSES = 3
TINY_LOAD_N = 1e-300  # a lifted wheel's mu F_z: x = inf, no force
TINY_SPEED_MPS = 1e-300  # a locked wheel's |V_r|
X, Y, YAW, VX, VY, OMEGA, PATH, WORK = range(8)
STATE_SIZE = 8


@dataclass(frozen=True)
class WheelSet:
    """Per-vehicle constants of the four wheels, arrays (N, 4) unless said otherwise."""

    x_m: np.ndarray  # patch positions in the body frame
    y_m: np.ndarray
    cos_steer: np.ndarray
    sin_steer: np.ndarray
    brake: np.ndarray
    slip_floor_mps: np.ndarray  # (1 - brake) V_SLIP_MPS + brake V_LOCKED_MPS
    static_load_n: np.ndarray
    stiffness_n_per_rad: np.ndarray  # (N, 1)
    friction: np.ndarray  # (N, 1)
    rolling_resistance: np.ndarray  # (N, 1)
    mass_kg: np.ndarray  # (N,)
    yaw_inertia_kg_m2: np.ndarray  # (N,)
    long_transfer_per_accel: np.ndarray  # (N, 4): dF_z / da_x (N per m/s^2)
    lat_transfer_per_accel: np.ndarray  # (N, 4): dF_z / da_y
    transfers: bool  # any CG height > 0

    @classmethod
    def of(cls, chassis: ChassisArrays) -> 'WheelSet':
        """Return the wheel constants of N chassis."""
        a = chassis.cg_to_front_axle_m
        b = chassis.cg_to_rear_axle_m
        wheelbase = a + b
        half = chassis.track_m / 2.0
        front = np.array([1.0, 1.0, 0.0, 0.0])
        left = np.array([1.0, -1.0, 1.0, -1.0])
        x = np.where(front > 0, a[:, None], -b[:, None])
        y = half[:, None] * left
        steer = chassis.steer_rad[:, None] * front
        weight = chassis.mass_kg * STANDARD_GRAVITY_MPS2
        axle_share = np.where(front > 0, (b / wheelbase)[:, None], (a / wheelbase)[:, None])
        static = weight[:, None] * axle_share / 2.0
        mh = chassis.mass_kg * chassis.cg_height_m
        # Accelerating forwards loads the rear (x < 0); accelerating to the left, the right.
        long = -(mh / wheelbase)[:, None] * np.sign(x) / 2.0
        lat = -(mh / chassis.track_m)[:, None] * axle_share * left
        return cls(
            x_m=x,
            y_m=y,
            cos_steer=np.cos(steer),
            sin_steer=np.sin(steer),
            brake=chassis.brake.copy(),
            slip_floor_mps=(1.0 - chassis.brake) * V_SLIP_MPS + chassis.brake * V_LOCKED_MPS,
            static_load_n=static,
            stiffness_n_per_rad=chassis.cornering_stiffness_n_per_rad[:, None],
            friction=chassis.friction[:, None],
            rolling_resistance=chassis.rolling_resistance[:, None],
            mass_kg=chassis.mass_kg.copy(),
            yaw_inertia_kg_m2=chassis.yaw_inertia_kg_m2.copy(),
            long_transfer_per_accel=long,
            lat_transfer_per_accel=lat,
            transfers=bool(np.any(chassis.cg_height_m > 0.0)),
        )

    def take(self, index: np.ndarray) -> 'WheelSet':
        """Return the wheel constants of the vehicles at `index`."""
        values = {
            name: getattr(self, name)[index]
            for name in self.__dataclass_fields__
            if name != 'transfers'
        }
        return WheelSet(**values, transfers=self.transfers)


@dataclass(frozen=True)
class PatchMotion:
    """The contact patches' velocities, body frame, and in each wheel's frame, (N, 4)."""

    body_u: np.ndarray
    body_v: np.ndarray
    wheel_u: np.ndarray
    wheel_v: np.ndarray


def patch_motion(state: np.ndarray, wheels: WheelSet) -> PatchMotion:
    """Return the velocities of the four contact patches of each vehicle."""
    cos_yaw = np.cos(state[:, YAW])
    sin_yaw = np.sin(state[:, YAW])
    vx, vy, omega = state[:, VX], state[:, VY], state[:, OMEGA]
    u = (cos_yaw * vx + sin_yaw * vy)[:, None]
    v = (cos_yaw * vy - sin_yaw * vx)[:, None]
    body_u = u - omega[:, None] * wheels.y_m
    body_v = v + omega[:, None] * wheels.x_m
    wheel_u = wheels.cos_steer * body_u + wheels.sin_steer * body_v
    wheel_v = wheels.cos_steer * body_v - wheels.sin_steer * body_u
    return PatchMotion(body_u, body_v, wheel_u, wheel_v)


def theoretical_slip(motion: PatchMotion, wheels: WheelSet) -> np.ndarray:
    """Return each tyre's combined theoretical slip |V_s| / |V_r| (regularised), (N, 4)."""
    slip_u = wheels.brake * motion.wheel_u
    rolling = (1.0 - wheels.brake) * motion.wheel_u
    floor = wheels.slip_floor_mps
    rolling_speed = np.sqrt(rolling * rolling + floor * floor)
    slip_speed = np.hypot(slip_u, motion.wheel_v)
    with np.errstate(divide='ignore', invalid='ignore'):
        slip = np.where(rolling_speed > 0.0, slip_speed / rolling_speed, np.inf)
    return np.asarray(np.where(slip_speed > 0.0, slip, 0.0))


def full_sliding_slip(wheels: WheelSet) -> np.ndarray:
    """Return the slip at which each tyre's whole patch slides at its static load, (N, 4)."""
    return np.asarray(3.0 * wheels.friction * wheels.static_load_n / wheels.stiffness_n_per_rad)


def _wheel_sum(values: np.ndarray) -> np.ndarray:
    """Return the sum over the four wheels, left and right paired (a mirror sums alike)."""
    return np.asarray((values[:, 0] + values[:, 1]) + (values[:, 2] + values[:, 3]))


def _transferred_loads(wheels: WheelSet, accel_x: np.ndarray, accel_y: np.ndarray) -> np.ndarray:
    """Return the wheel loads under the CG's body-frame acceleration, none below zero.

    A wheel whose load would drop below zero lifts (zero load); the others are scaled so the
    loads still carry the weight (an estimate: the pitch and roll balance of the lifted state
    is not solved).
    """
    load = np.maximum(
        wheels.static_load_n
        + wheels.long_transfer_per_accel * accel_x[:, None]
        + wheels.lat_transfer_per_accel * accel_y[:, None],
        0.0,
    )
    weight = _wheel_sum(wheels.static_load_n)
    carried = _wheel_sum(load)
    return np.asarray(load * (weight / np.where(carried > 0.0, carried, weight))[:, None])


def derivative(state: np.ndarray, wheels: WheelSet) -> np.ndarray:
    """Return d(state)/dt of N vehicles, shape (N, 8)."""
    motion = patch_motion(state, wheels)
    slip_u = wheels.brake * motion.wheel_u
    slip_v = motion.wheel_v
    slip_speed = np.hypot(slip_u, slip_v)
    rolling = (1.0 - wheels.brake) * motion.wheel_u
    # F / |V_s| = q g(x), q = C / (3 |V_r|), x = theta sigma = q |V_s| / (mu F_z), g = 3 - 3x + x^2
    # while part of the patch adheres (x < 1) and 1 / x once all of it slides: continuous at
    # x = 1, finite as |V_s| -> 0, and zero for a lifted wheel (F_z = 0, x = inf).
    floor = wheels.slip_floor_mps
    rolling_speed = np.sqrt(rolling * rolling + floor * floor)
    # A locked wheel (V_r = 0) gets a huge q: it slides in full (x >> 1) at any slip.
    q = wheels.stiffness_n_per_rad / (3.0 * np.maximum(rolling_speed, TINY_SPEED_MPS))
    q_slip = q * slip_speed
    resistance = (
        wheels.rolling_resistance
        * (1.0 - wheels.brake)
        * motion.wheel_u
        / np.sqrt(motion.wheel_u * motion.wheel_u + V_ROLL_MPS**2)
    )
    cos_s, sin_s = wheels.cos_steer, wheels.sin_steer
    load = wheels.static_load_n
    passes = LOAD_PASSES if wheels.transfers else 1
    for pass_index in range(passes):
        x = q_slip / np.maximum(wheels.friction * load, TINY_LOAD_N)
        adhering = np.minimum(x, 1.0)
        per_slip = q * np.where(
            x < 1.0, 3.0 - adhering * (3.0 - adhering), 1.0 / np.maximum(x, 1.0)
        )
        force_u = -per_slip * slip_u - resistance * load
        force_v = -per_slip * slip_v
        body_fx = cos_s * force_u - sin_s * force_v
        body_fy = sin_s * force_u + cos_s * force_v
        accel_x = _wheel_sum(body_fx) / wheels.mass_kg
        accel_y = _wheel_sum(body_fy) / wheels.mass_kg
        if pass_index < passes - 1:
            load = _transferred_loads(wheels, accel_x, accel_y)
    torque = _wheel_sum(wheels.x_m * body_fy - wheels.y_m * body_fx)
    power = _wheel_sum(body_fx * motion.body_u + body_fy * motion.body_v)
    cos_yaw = np.cos(state[:, YAW])
    sin_yaw = np.sin(state[:, YAW])
    out = np.empty_like(state)
    out[:, X] = state[:, VX]
    out[:, Y] = state[:, VY]
    out[:, YAW] = state[:, OMEGA]
    out[:, VX] = cos_yaw * accel_x - sin_yaw * accel_y
    out[:, VY] = sin_yaw * accel_x + cos_yaw * accel_y
    out[:, OMEGA] = torque / wheels.yaw_inertia_kg_m2
    out[:, PATH] = np.hypot(state[:, VX], state[:, VY])
    out[:, WORK] = power
    return out
