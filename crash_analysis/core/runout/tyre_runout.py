"""One vehicle's tyre run-out as the scenario player and `resolve` use it: state at any stamp.

:class:`TyreRunOut` integrates once, at construction, from the post-impact state to rest (or the
time limit) with the batch integrator (N = 1, the same code as a batch of many), and answers
``state_at(stamp_ns)`` by dense output between the integrator's steps. It has the interface of
the simple model's :class:`~crash_analysis.core.runout.simple.RunOut` (``start``, ``rest_ns``,
``state_at``), so the two are interchangeable.
"""

from dataclasses import dataclass, replace
import math

import numpy as np

from crash_analysis.core.contact import StateSample
from crash_analysis.core.runout.chassis import Chassis, ChassisArrays
from crash_analysis.core.runout.dynamics import OMEGA, VX, VY, WheelSet, X, Y, YAW
from crash_analysis.core.runout.integrate import integrate_runouts, start_states, Trajectory
from crash_analysis.core.runout.marks import wheel_marks, WheelMarks


NS_PER_S = 1_000_000_000
DEFAULT_MAX_TIME_S = 60.0


@dataclass(frozen=True)
class TyreRunOut:
    """A vehicle moving on its tyres from `start` until it comes to rest."""

    start: StateSample
    chassis: Chassis
    trajectory: Trajectory
    at_rest: bool

    @classmethod
    def of(
        cls, start: StateSample, chassis: Chassis, *, max_time_s: float = DEFAULT_MAX_TIME_S
    ) -> 'TyreRunOut':
        """Integrate the run-out of `chassis` from its post-impact state `start`."""
        states = start_states(
            np.array([start.position_m]),
            np.array([start.yaw_rad]),
            np.array([start.velocity_mps]),
            np.array([start.yaw_rate_rad_s]),
        )
        result = integrate_runouts(
            ChassisArrays.of([chassis]), states, max_time_s=max_time_s, record=True
        )
        assert result.trajectories is not None
        return cls(start, chassis, result.trajectories[0], bool(result.at_rest[0]))

    @property
    def rest_ns(self) -> int:
        """Return the stamp at which the vehicle is at rest (or its time limit ran out)."""
        return self.start.stamp_ns + math.ceil(float(self.trajectory.t_s[-1]) * NS_PER_S)

    @property
    def rest_state(self) -> StateSample:
        """Return the state at the end of the run-out."""
        return self.state_at(self.rest_ns)

    @property
    def path_length_m(self) -> float:
        """Return the length of the CG's path from the start to the end."""
        return float(self.trajectory.state[-1, 6])

    def state_at(self, stamp_ns: int) -> StateSample:
        """Return the vehicle's state at stamp_ns (the start before it, the rest after it)."""
        t_s = max(0.0, (stamp_ns - self.start.stamp_ns) / NS_PER_S)
        state = self.trajectory.at(t_s)
        return replace(
            self.start,
            stamp_ns=stamp_ns,
            position_m=(float(state[X]), float(state[Y])),
            yaw_rad=float(state[YAW]),
            velocity_mps=(float(state[VX]), float(state[VY])),
            yaw_rate_rad_s=float(state[OMEGA]),
        )

    def marks(self, sample_period_s: float = 0.02) -> WheelMarks:
        """Return the wheels' paths and where they slide, sampled every sample_period_s."""
        end = float(self.trajectory.t_s[-1])
        times = np.append(np.arange(0.0, end, sample_period_s), end)
        states = np.array([self.trajectory.at(t) for t in times])
        return wheel_marks(times, states, WheelSet.of(ChassisArrays.of([self.chassis])))
