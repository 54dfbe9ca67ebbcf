"""Integrate N run-outs to rest at once: Dormand-Prince 5(4) with a step per vehicle.

The scheme is the embedded Runge-Kutta pair of Dormand and Prince ("A family of embedded
Runge-Kutta formulae", J. Comput. Appl. Math. 6, 1980; the tableau and step control of Hairer,
Norsett and Wanner, Solving Ordinary Differential Equations I, 2nd ed., 1993, sec. II.4-II.5):
the 5th-order solution is kept, the difference to the embedded 4th-order one estimates the local
error, and each vehicle's step is accepted when that error is within ATOL + RTOL |y| in every
component (max norm) and resized by 0.9 err^(-1/5), clipped to [0.2, 5] (no growth right after a
rejection) and to at most MAX_STEP_S. The tolerances keep the local error per step below 0.1 mm
and 0.1 mm/s (positions, velocities) and 1e-5 rad, rad/s (yaw, yaw rate). The global error
they leave on a rest position, measured against runs at 1e-4 times the tolerances: below 0.01 mm
for straight slides, typically 0.1-5 mm for spinning, steered, part-braked cars, at most about
3 cm over 30 random such run-outs; ``tolerance_scale`` < 1 tightens it (at 1e-2: at most 0.8 mm,
for about 2.5 times the steps). The step sequence follows the error estimate, so inputs that
differ by rounding can move a rest pose by a fraction of that error.

A vehicle is at rest once, after an accepted step, its CG speed is below REST_SPEED_MPS and
its yaw rate below REST_YAW_RATE_RAD_S; otherwise its run-out ends at its time limit (`at_rest`
false). Every vehicle has its own step and its own end: the finished ones leave the arrays, so a
batch costs what its slowest members cost, not N times the slowest.
"""

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np

from crash_analysis.core.runout.chassis import ChassisArrays
from crash_analysis.core.runout.dynamics import (
    derivative,
    OMEGA,
    PATH,
    STATE_SIZE,
    VX,
    VY,
    WheelSet,
    WORK,
    X,
    Y,
    YAW,
)


REST_SPEED_MPS = 0.01
REST_YAW_RATE_RAD_S = 0.01
MAX_STEP_S = 1.0
FIRST_STEP_S = 0.005
MIN_STEP_S = 1e-9
RTOL = 1e-6
# Per state component; the work integral is reported, not controlled.
ATOL = np.array([1e-4, 1e-4, 1e-5, 1e-4, 1e-4, 1e-5, 1e-4, math.inf])

_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
# 5th-order weights minus the embedded 4th-order ones: the error estimate.
_E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)


@dataclass(frozen=True)
class Trajectory:
    """One vehicle's accepted steps: times, states and their rates, for dense output."""

    t_s: np.ndarray  # (K,)
    state: np.ndarray  # (K, 8), dynamics.X ... dynamics.WORK
    rate: np.ndarray  # (K, 8)

    def at(self, t_s: float) -> np.ndarray:
        """Return the state at t_s: cubic Hermite between steps, the ends held outside them."""
        if t_s <= self.t_s[0]:
            return np.array(self.state[0])
        if t_s >= self.t_s[-1]:
            held = self.state[-1].copy()
            if self.at_rest_end:
                held[[VX, VY, OMEGA]] = 0.0
            return np.asarray(held)
        k = int(np.searchsorted(self.t_s, t_s, side='right')) - 1
        h = self.t_s[k + 1] - self.t_s[k]
        s = (t_s - self.t_s[k]) / h
        y0, y1 = self.state[k], self.state[k + 1]
        f0, f1 = self.rate[k] * h, self.rate[k + 1] * h
        h00 = 2 * s**3 - 3 * s**2 + 1
        h10 = s**3 - 2 * s**2 + s
        h01 = -2 * s**3 + 3 * s**2
        h11 = s**3 - s**2
        return np.asarray(h00 * y0 + h10 * f0 + h01 * y1 + h11 * f1)

    @property
    def at_rest_end(self) -> bool:
        """Return True when the last state is at rest (speeds below the rest thresholds)."""
        last = self.state[-1]
        return bool(
            math.hypot(last[VX], last[VY]) < REST_SPEED_MPS
            and abs(last[OMEGA]) < REST_YAW_RATE_RAD_S
        )


@dataclass(frozen=True)
class RunOutResult:
    """Where N run-outs ended: arrays of length N, in the order of the inputs."""

    final_state: np.ndarray  # (N, 8)
    end_time_s: np.ndarray  # (N,) time from the start of the run-out to rest (or the limit)
    at_rest: np.ndarray  # (N,) bool, False when the time limit ended the run-out
    steps: np.ndarray  # (N,) accepted steps
    trajectories: tuple[Trajectory, ...] | None = None

    @property
    def rest_position_m(self) -> np.ndarray:
        """Return the CG positions at the end, (N, 2)."""
        return self.final_state[:, [X, Y]]

    @property
    def rest_yaw_rad(self) -> np.ndarray:
        """Return the headings at the end, (N,)."""
        return self.final_state[:, YAW]

    @property
    def path_length_m(self) -> np.ndarray:
        """Return the length of each CG's path, (N,)."""
        return self.final_state[:, PATH]

    @property
    def tyre_work_j(self) -> np.ndarray:
        """Return the work the tyre forces did on each vehicle (negative: energy taken), (N,)."""
        return self.final_state[:, WORK]


def start_states(
    position_m: np.ndarray,
    yaw_rad: np.ndarray,
    velocity_mps: np.ndarray,
    yaw_rate_rad_s: np.ndarray,
) -> np.ndarray:
    """Return the (N, 8) start states of N vehicles (path length and work zero)."""
    position = np.asarray(position_m, dtype=float).reshape(-1, 2)
    n = position.shape[0]
    state = np.zeros((n, STATE_SIZE))
    state[:, [X, Y]] = position
    state[:, YAW] = np.broadcast_to(np.asarray(yaw_rad, dtype=float), (n,))
    state[:, [VX, VY]] = np.asarray(velocity_mps, dtype=float).reshape(n, 2)
    state[:, OMEGA] = np.broadcast_to(np.asarray(yaw_rate_rad_s, dtype=float), (n,))
    if not np.all(np.isfinite(state)):
        raise ValueError('run-out start states must be finite (position, yaw, velocity, yaw rate)')
    return state


def integrate_runouts(
    chassis: ChassisArrays,
    start: np.ndarray,
    *,
    max_time_s: float | Sequence[float] | np.ndarray = 60.0,
    record: bool = False,
    tolerance_scale: float = 1.0,
) -> RunOutResult:
    """Move N vehicles from their start states (N, 8) until each is at rest or out of time.

    ``record`` keeps every accepted step of every vehicle (for a few vehicles: trajectories,
    dense output); without it only the end states are kept. ``tolerance_scale`` multiplies
    ATOL and RTOL.
    """
    n = len(chassis)
    if start.shape != (n, STATE_SIZE):
        raise ValueError(f'start states must have shape ({n}, {STATE_SIZE}), got {start.shape}')
    if not (math.isfinite(tolerance_scale) and tolerance_scale > 0.0):
        raise ValueError(f'tolerance_scale must be finite and > 0, got {tolerance_scale!r}')
    atol, rtol = ATOL * tolerance_scale, RTOL * tolerance_scale
    limit = np.broadcast_to(np.asarray(max_time_s, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(limit) & (limit > 0.0)):
        raise ValueError(f'max_time_s must be finite and > 0, got {max_time_s!r}')
    final = start.astype(float, copy=True)
    end_time = np.zeros(n)
    at_rest = np.zeros(n, dtype=bool)
    steps = np.zeros(n, dtype=np.int64)
    wheels_all = WheelSet.of(chassis)
    rate0 = derivative(final, wheels_all)
    logs: list[list[tuple[float, np.ndarray, np.ndarray]]] | None = None
    if record:
        logs = [[(0.0, final[i].copy(), rate0[i].copy())] for i in range(n)]

    resting = _resting(final)
    active = np.flatnonzero(~resting)
    at_rest[resting] = True
    y = final[active]
    k1 = rate0[active]
    wheels = wheels_all.take(active)
    t = np.zeros(active.size)
    h = np.minimum(FIRST_STEP_S, limit[active])
    tmax = limit[active]
    rejected_last = np.zeros(active.size, dtype=bool)
    while active.size:
        stages = [k1]
        for i in range(1, 7):
            increment = sum(a * k for a, k in zip(_A[i], stages, strict=False) if a != 0.0)
            stages.append(derivative(y + h[:, None] * increment, wheels))
        y_new = y + h[:, None] * sum(
            a * k for a, k in zip(_A[6], stages[:6], strict=True) if a != 0.0
        )
        error = h[:, None] * sum(e * k for e, k in zip(_E, stages, strict=True) if e != 0.0)
        scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
        err = np.max(np.abs(error) / scale, axis=1)
        accepted = err <= 1.0
        factor = np.clip(0.9 * np.where(err > 0.0, err, 1e-10) ** -0.2, 0.2, 5.0)
        factor = np.where(accepted & rejected_last, np.minimum(factor, 1.0), factor)
        t = np.where(accepted, t + h, t)
        y = np.where(accepted[:, None], y_new, y)
        k1 = np.where(accepted[:, None], stages[6], k1)
        if logs is not None:
            for j in np.flatnonzero(accepted):
                logs[active[j]].append((float(t[j]), y[j].copy(), k1[j].copy()))
        steps[active[accepted]] += 1
        out_of_time = accepted & (t >= tmax * (1.0 - 1e-12))
        done = (accepted & _resting(y)) | out_of_time
        h = np.minimum(np.minimum(h * factor, MAX_STEP_S), np.maximum(tmax - t, MIN_STEP_S))
        rejected_last = ~accepted
        if np.any(h[~done] < MIN_STEP_S):
            stuck = active[~done & (h < MIN_STEP_S)][0]
            raise RuntimeError(f'run-out of vehicle {stuck}: the step fell below {MIN_STEP_S} s')
        if np.any(done):
            finished = active[done]
            final[finished] = y[done]
            end_time[finished] = t[done]
            at_rest[finished] = ~out_of_time[done]
            keep = ~done
            active, y, k1, t, h, tmax = (a[keep] for a in (active, y, k1, t, h, tmax))
            rejected_last = rejected_last[keep]
            wheels = wheels.take(keep)
    trajectories = None
    if logs is not None:
        trajectories = tuple(
            Trajectory(
                t_s=np.array([entry[0] for entry in log]),
                state=np.array([entry[1] for entry in log]),
                rate=np.array([entry[2] for entry in log]),
            )
            for log in logs
        )
    return RunOutResult(final, end_time, at_rest, steps, trajectories)


def _resting(state: np.ndarray) -> np.ndarray:
    speed = np.hypot(state[:, VX], state[:, VY])
    return np.asarray((speed < REST_SPEED_MPS) & (np.abs(state[:, OMEGA]) < REST_YAW_RATE_RAD_S))
