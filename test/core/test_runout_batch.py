"""Batched tyre run-outs: each vehicle ends as it would alone, whatever its neighbours.

The integrator steps every vehicle with its own step size, error control and end (rest or
its own time limit), and the dynamics are row-wise: vehicle i's arithmetic never reads
another row. So a batch must give, vehicle by vehicle, the run-out of that vehicle
integrated alone (N = 1), and neither the order of the batch nor its split may matter.
"""

import math

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from crash_analysis.core.runout import (
    Chassis,
    ChassisArrays,
    integrate_runouts,
    Road,
    STANDARD_GRAVITY_MPS2,
    start_states,
)


KINDS = ('moving', 'at rest', 'coasting', 'locked spin', 'cut short')


def fleet(rng, count):
    """Return `count` varied vehicles: chassis, (count, 8) start states, time limits, kinds.

    The kinds cycle: a general run-out to rest; one at rest from the start (below the
    thresholds 0.01 m/s, 0.01 rad/s); one coasting on free, unsteered wheels without rolling
    resistance (no force: it never stops, ends at its limit); a locked spin; a general one
    whose time limit (0.3-0.9 s) ends it while it still moves.
    """
    chassis, position, yaw, velocity, yaw_rate, limits, kinds = [], [], [], [], [], [], []
    for i in range(count):
        kind = KINDS[i % len(KINDS)]
        mass = rng.uniform(900.0, 2600.0)
        brake = tuple(rng.choice([0.0, 0.15, 0.5, 1.0, rng.uniform()], 4))
        steer = rng.uniform(-0.2, 0.2)
        rolling_resistance = rng.uniform(0.0, 0.02)
        speed, omega, limit = rng.uniform(2.0, 20.0), rng.uniform(-2.0, 2.0), 30.0
        if kind == 'at rest':
            speed, omega = rng.choice([0.0, 0.005]), rng.choice([0.0, -0.005])
        elif kind == 'coasting':
            brake, steer, rolling_resistance, omega = (0.0,) * 4, 0.0, 0.0, 0.0
            limit = rng.uniform(1.0, 4.0)
        elif kind == 'locked spin':
            brake = (1.0,) * 4
        elif kind == 'cut short':  # 10 m/s stops no sooner than 10 / (1.0 g) = 1.02 s
            speed, limit = rng.uniform(10.0, 20.0), rng.uniform(0.3, 0.9)
        chassis.append(
            Chassis(
                vehicle_id=f'v{i}',
                mass_kg=mass,
                yaw_inertia_kg_m2=mass * rng.uniform(1.1, 1.5) ** 2,
                cg_to_front_axle_m=rng.uniform(0.9, 1.7),
                cg_to_rear_axle_m=rng.uniform(0.9, 1.7),
                track_m=rng.uniform(1.4, 1.8),
                cg_height_m=rng.choice([0.0, rng.uniform(0.3, 0.6)]),
                cornering_stiffness_n_per_rad=mass
                * STANDARD_GRAVITY_MPS2
                / 4
                * rng.uniform(7, 12),
                brake=brake,
                steer_rad=steer,
                road=Road(rng.uniform(0.3, 1.0), rolling_resistance),
            )
        )
        heading = rng.uniform(-math.pi, math.pi)
        direction = heading if kind == 'coasting' else rng.uniform(-math.pi, math.pi)
        position.append(rng.uniform(-50.0, 50.0, 2))
        yaw.append(heading)
        velocity.append((speed * math.cos(direction), speed * math.sin(direction)))
        yaw_rate.append(omega)
        limits.append(limit)
        kinds.append(kind)
    start = start_states(np.array(position), np.array(yaw), np.array(velocity), np.array(yaw_rate))
    return chassis, start, np.array(limits), kinds


def alone(chassis, start, limits, i):
    """Integrate vehicle i of a fleet by itself (N = 1)."""
    return integrate_runouts(
        ChassisArrays.of([chassis[i]]), start[i : i + 1], max_time_s=limits[i : i + 1]
    )


def test_a_batch_of_fifty_ends_each_vehicle_as_it_ends_alone():
    """50 varied vehicles in one batch end, one by one, as each integrated alone: to 1e-12.

    Rest poses, velocities, path lengths and tyre work to 1e-12 (absolute on metres, radians,
    m/s, or relative; docs/runout.md states 1e-12; measured: identical), the same end time,
    at_rest flag and number of accepted steps. The fleet covers vehicles at rest from the
    start (end 0), out of time while coasting or still sliding (at_rest false, end = their
    own limit) and run-outs to rest.
    """
    chassis, start, limits, kinds = fleet(np.random.default_rng(20240613), 50)
    batch = integrate_runouts(ChassisArrays.of(chassis), start, max_time_s=limits)
    for i, kind in enumerate(kinds):
        single = alone(chassis, start, limits, i)
        np.testing.assert_allclose(
            batch.final_state[i], single.final_state[0], rtol=1e-12, atol=1e-12
        )
        assert batch.at_rest[i] == single.at_rest[0]
        assert batch.end_time_s[i] == pytest.approx(single.end_time_s[0], rel=1e-12, abs=1e-12)
        assert batch.steps[i] == single.steps[0]
        if kind == 'at rest':
            assert batch.at_rest[i] and batch.end_time_s[i] == 0.0
            np.testing.assert_array_equal(batch.final_state[i], start[i])
        elif kind in ('coasting', 'cut short'):
            assert not batch.at_rest[i] and batch.end_time_s[i] == pytest.approx(limits[i])
    assert batch.at_rest.sum() > 20  # the run-outs to rest, besides the ones at rest at once


def test_recording_does_not_change_the_run_outs():
    """record=True keeps the steps; the end states, times and flags are the same without it.

    The recorded trajectory ends at the end state, starts at the start state and holds one
    entry per accepted step plus the start.
    """
    chassis, start, limits, _ = fleet(np.random.default_rng(7), 10)
    plain = integrate_runouts(ChassisArrays.of(chassis), start, max_time_s=limits)
    kept = integrate_runouts(ChassisArrays.of(chassis), start, max_time_s=limits, record=True)
    np.testing.assert_array_equal(kept.final_state, plain.final_state)
    np.testing.assert_array_equal(kept.end_time_s, plain.end_time_s)
    np.testing.assert_array_equal(kept.at_rest, plain.at_rest)
    assert plain.trajectories is None and kept.trajectories is not None
    for i, trajectory in enumerate(kept.trajectories):
        assert trajectory.t_s.shape == (plain.steps[i] + 1,)
        np.testing.assert_array_equal(trajectory.state[0], start[i])
        np.testing.assert_array_equal(trajectory.state[-1], plain.final_state[i])
        assert trajectory.t_s[-1] == plain.end_time_s[i]


@settings(
    max_examples=4,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(seed=st.integers(0, 2**32 - 1), count=st.integers(2, 12), cut=st.integers(1, 11))
def test_the_order_and_the_split_of_a_batch_do_not_matter(seed, count, cut):
    """A permuted batch gives the permuted results; two halves give the whole one's, exactly.

    No vehicle reads another's row, so the results are the same floating-point numbers.
    """
    rng = np.random.default_rng(seed)
    chassis, start, limits, _ = fleet(rng, count)
    whole = integrate_runouts(ChassisArrays.of(chassis), start, max_time_s=limits)
    order = rng.permutation(count)
    shuffled = integrate_runouts(
        ChassisArrays.of([chassis[i] for i in order]), start[order], max_time_s=limits[order]
    )
    np.testing.assert_array_equal(shuffled.final_state, whole.final_state[order])
    np.testing.assert_array_equal(shuffled.end_time_s, whole.end_time_s[order])
    np.testing.assert_array_equal(shuffled.steps, whole.steps[order])
    cut = min(cut, count - 1)
    parts = [
        integrate_runouts(ChassisArrays.of(chassis[part]), start[part], max_time_s=limits[part])
        for part in (slice(0, cut), slice(cut, count))
    ]
    np.testing.assert_array_equal(
        np.concatenate([p.final_state for p in parts]), whole.final_state
    )
    np.testing.assert_array_equal(np.concatenate([p.at_rest for p in parts]), whole.at_rest)
