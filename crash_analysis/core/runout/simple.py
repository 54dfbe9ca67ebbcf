"""Vehicle motion between impacts: free motion before, the simple Coulomb slide after.

The first round's run-out model, kept selectable (`runout.model: simple`); the tyre model of
:mod:`.dynamics` is the default:
- the CG slides on Coulomb friction: a constant deceleration mu*g against the post-impact
  velocity, whose direction stays fixed, until the vehicle stops;
- the yaw rate decays linearly at alpha = mu*g*m*d/I, where d, the tyres' mean distance from the
  CG, is taken as a quarter of the footprint's diagonal; rotation and translation are decoupled.
"""

from dataclasses import dataclass, replace
import math

from crash_analysis.core.contact import StateSample
from crash_analysis.core.runout.chassis import STANDARD_GRAVITY_MPS2
from crash_analysis.core.vehicle import VehicleProperties


NS_PER_S = 1_000_000_000


def free_motion(start: StateSample, stamp_ns: int) -> StateSample:
    """Return the state at stamp_ns for constant world velocity and constant yaw rate."""
    dt_s = (stamp_ns - start.stamp_ns) / NS_PER_S
    x, y = start.position_m
    vx, vy = start.velocity_mps
    return replace(
        start,
        stamp_ns=stamp_ns,
        position_m=(x + vx * dt_s, y + vy * dt_s),
        yaw_rad=start.yaw_rad + start.yaw_rate_rad_s * dt_s,
    )


@dataclass(frozen=True)
class RunOut:
    """Post-impact sliding of one vehicle from `start` until it comes to rest."""

    start: StateSample
    deceleration_mps2: float
    yaw_deceleration_rad_s2: float

    @property
    def rest_ns(self) -> int:
        """Return the stamp at which both translation and rotation have stopped."""
        speed = math.hypot(*self.start.velocity_mps)
        slide_s = speed / self.deceleration_mps2
        spin_s = abs(self.start.yaw_rate_rad_s) / self.yaw_deceleration_rad_s2
        return self.start.stamp_ns + math.ceil(max(slide_s, spin_s) * NS_PER_S)

    def state_at(self, stamp_ns: int) -> StateSample:
        """Return the sliding vehicle's state at stamp_ns (>= the start)."""
        t_s = max(0.0, (stamp_ns - self.start.stamp_ns) / NS_PER_S)
        vx, vy = self.start.velocity_mps
        speed = math.hypot(vx, vy)
        x, y = self.start.position_m
        if speed > 0.0:
            slide_s = min(t_s, speed / self.deceleration_mps2)
            travelled = speed * slide_s - 0.5 * self.deceleration_mps2 * slide_s**2
            new_speed = speed - self.deceleration_mps2 * slide_s
            x += vx / speed * travelled
            y += vy / speed * travelled
            vx, vy = vx / speed * new_speed, vy / speed * new_speed
        omega = self.start.yaw_rate_rad_s
        spin_s = min(t_s, abs(omega) / self.yaw_deceleration_rad_s2)
        direction = math.copysign(1.0, omega)
        yaw = (
            self.start.yaw_rad
            + omega * spin_s
            - direction * 0.5 * (self.yaw_deceleration_rad_s2 * spin_s**2)
        )
        new_omega = omega - direction * self.yaw_deceleration_rad_s2 * spin_s if omega else 0.0
        return replace(
            self.start,
            stamp_ns=stamp_ns,
            position_m=(x, y),
            yaw_rad=yaw,
            velocity_mps=(vx, vy),
            yaw_rate_rad_s=new_omega,
        )


def runout_for(
    start: StateSample, properties: VehicleProperties, *, friction: float = 0.8
) -> RunOut:
    """Return the run-out of a vehicle sliding from its post-impact state on friction mu."""
    if not (math.isfinite(friction) and friction > 0.0):
        raise ValueError(f'run-out friction must be > 0, got {friction!r}')
    deceleration = friction * STANDARD_GRAVITY_MPS2
    tyre_distance_m = math.hypot(properties.length_m, properties.width_m) / 4.0
    yaw_deceleration = (
        deceleration * properties.mass_kg * tyre_distance_m / properties.yaw_inertia_kg_m2
    )
    return RunOut(start, deceleration, yaw_deceleration)
