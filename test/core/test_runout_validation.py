"""Tyre run-out against hand derivations: closed forms, conservation, symmetry, invariance.

Every expected number is derived in the test's docstring from the physics (Coulomb friction,
the brush tyre's closed form, the linear bicycle model, Newton's laws) and computed from the
test's own inputs, never from the model's helpers. Most cases run as one batch of vehicles
(batch = scalar is test_runout_batch.py's business).
"""

import dataclasses
import math

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from crash_analysis.core.contact import StateSample
from crash_analysis.core.runout import (
    Chassis,
    chassis_from_properties,
    ChassisArrays,
    integrate_runouts,
    Road,
    simple_runout_for,
    STANDARD_GRAVITY_MPS2,
    start_states,
)
import crash_analysis.core.runout.dynamics as dynamics
from crash_analysis.core.runout.dynamics import OMEGA, VX, VY, X, Y, YAW
import crash_analysis.core.runout.integrate as integrate
from crash_analysis.core.vehicle import VehicleProperties


G = STANDARD_GRAVITY_MPS2
PROPERTY = settings(
    max_examples=4,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def car(**changes):
    """A mid-size saloon (SI): CG 1.2 m behind the front axle, 1.5 m ahead of the rear."""
    friction = changes.pop('friction', 0.8)
    rolling_resistance = changes.pop('rolling_resistance', 0.015)
    values = {
        'vehicle_id': 'car',
        'mass_kg': 1500.0,
        'yaw_inertia_kg_m2': 2500.0,
        'cg_to_front_axle_m': 1.2,
        'cg_to_rear_axle_m': 1.5,
        'track_m': 1.55,
        'cg_height_m': 0.55,
        'cornering_stiffness_n_per_rad': 36_000.0,
        **changes,
    }
    return Chassis(road=Road(friction, rolling_resistance), **values)


def run(chassis, position, yaw, velocity, yaw_rate, **options):
    """Integrate N run-outs (lists of N chassis, (N, 2) positions, N yaws, ...)."""
    start = start_states(
        np.asarray(position, dtype=float).reshape(-1, 2),
        np.asarray(yaw, dtype=float),
        np.asarray(velocity, dtype=float).reshape(-1, 2),
        np.asarray(yaw_rate, dtype=float),
    )
    return integrate_runouts(ChassisArrays.of(chassis), start, **options)


def polar(speed, direction):
    return [speed * math.cos(direction), speed * math.sin(direction)]


def kinetic_energy(chassis, state):
    return 0.5 * chassis.mass_kg * (state[VX] ** 2 + state[VY] ** 2) + (
        0.5 * chassis.yaw_inertia_kg_m2 * state[OMEGA] ** 2
    )


def dense(trajectory, count=4000):
    """Sample a trajectory's dense output on [0, end) (the end holds the rest state)."""
    t_s = np.linspace(0.0, trajectory.t_s[-1], count + 1)[:-1]
    return t_s, np.array([trajectory.at(t) for t in t_s])


def speed_of(states):
    return np.hypot(states[..., VX], states[..., VY])


# 1. Locked wheels, straight --------------------------------------------------------------


def test_locked_straight_slide_stops_at_v2_over_2_mu_g():
    """Four locked wheels slide any car to rest in v²/(2μg) m and v/(μg) s.

    Each locked wheel's patch slides at the CG velocity (no yaw rate), so its force is μ F_zi
    against it; the sum is μ Σ F_zi = μ m g whatever the split of the loads (vertical
    equilibrium: Σ F_zi = m g, load transfer only moves load between wheels), a constant
    deceleration μ g. No yaw torque: all forces are −μ F_zi v̂, so the torque is
    −μ (Σ F_zi r_i) × v̂; static loads have Σ F_zi r_i = 0 (they balance moments about the
    CG), and the transfer of a slide along the body's x or y axis (longitudinal, resp.
    lateral) moves the load centroid along v̂ only, so the cross product stays zero: the path
    is straight and the heading constant. The rest thresholds (0.01 m/s) shift the time by
    at most 0.01/(μg) s. The heading holds to 1e-5 rad: below V_SLIP / θ ≈ 0.03 m/s the
    regularised locked tyre adheres (a damper of slope C / V_SLIP, the same on every wheel
    rather than in proportion to F_z), and for a sideways slide with a ≠ b that leaves a
    torque turning the car by ~1e-6 rad.
    """
    cases = [
        (speed, friction, height, heading_offset)
        for speed in (5.0, 12.0, 20.0, 30.0)
        for friction in (0.3, 0.55, 0.8, 1.0)
        for height in (0.0, 0.55)
        for heading_offset in (0.0, math.pi / 2)
    ]
    yaw = 0.7
    result = run(
        [car(friction=f, cg_height_m=h, brake=(1.0,) * 4) for _, f, h, _ in cases],
        [(3.0, -4.0)] * len(cases),
        [yaw] * len(cases),
        [polar(v, yaw + offset) for v, _, _, offset in cases],
        [0.0] * len(cases),
    )
    assert result.at_rest.all()
    for i, (speed, friction, _, offset) in enumerate(cases):
        travelled = result.rest_position_m[i] - (3.0, -4.0)
        direction = np.array(polar(1.0, yaw + offset))
        distance = float(travelled @ direction)
        assert distance == pytest.approx(speed**2 / (2 * friction * G), rel=5e-3)
        assert result.end_time_s[i] == pytest.approx(speed / (friction * G), rel=5e-3)
        assert abs(travelled @ (-direction[1], direction[0])) < 1e-6 * distance
        assert result.rest_yaw_rad[i] == pytest.approx(yaw, abs=1e-5)


# 2. Locked wheels with a yaw rate --------------------------------------------------------


SPINNING = [  # speed m/s, yaw rate rad/s, velocity direction relative to the heading (rad)
    (20.0, 1.5, 0.0),
    (15.0, -3.0, 0.8),
    (8.0, 4.0, 2.0),
    (25.0, 0.5, math.pi / 2),
    (5.0, 6.0, 0.3),
]


def test_tyre_work_equals_the_kinetic_energy_lost():
    """The tyre forces' work equals the loss of ½m|v|² + ½Iω² (to 1 %).

    The tyres are the only horizontal forces on the planar rigid body, so (work-energy
    theorem) d/dt (½m|v|² + ½Iω²) = F·v + Mω = Σ F_i·(v + ω × r_i), the sum of each force
    times its patch's velocity: the integral the model reports (tyre_work_j) must equal the
    change of kinetic energy computed here from the start and end states. Locked spinning
    cars, with and without load transfer, and a rolling, braked and steered one.
    """
    chassis = [car(cg_height_m=h, brake=(1.0,) * 4) for h in (0.0, 0.55) for _ in SPINNING]
    chassis.append(car(brake=(0.0, 0.3, 1.0, 0.1), steer_rad=0.2))
    motions = SPINNING * 2 + [(18.0, -1.0, 0.4)]
    result = run(
        chassis,
        [(0.0, 0.0)] * len(chassis),
        [0.0] * len(chassis),
        [polar(v, beta) for v, _, beta in motions],
        [omega for _, omega, _ in motions],
    )
    assert result.at_rest.all()
    for i, c in enumerate(chassis):
        start = np.array([0, 0, 0, *polar(motions[i][0], motions[i][2]), motions[i][1], 0, 0])
        lost = kinetic_energy(c, start) - kinetic_energy(c, result.final_state[i])
        assert -result.tyre_work_j[i] == pytest.approx(lost, rel=1e-2)


def omega_at_half_speed(trajectory, start_speed):
    """Return the yaw rate at the instant the CG speed has halved (bisection on dense output)."""
    low, high = 0.0, float(trajectory.t_s[-1])
    for _ in range(60):
        middle = 0.5 * (low + high)
        if speed_of(trajectory.at(middle)) > start_speed / 2:
            low = middle
        else:
            high = middle
    return float(trajectory.at(low)[OMEGA])


def test_small_yaw_rate_decays_as_a_power_of_the_speed():
    """A slow spin on a fast locked slide: ω/ω0 = (|v|/v0)^n, n = Σ F_zi (r_i·v̂)² / (I g).

    Derivation (Coulomb friction, perturbation in ε = ρω/|v| ≪ 1, ρ the wheels' distances):
    wheel i's patch moves at v + ω ẑ × r_i; its unit vector is v̂ + (ω/|v|)(r_i·v̂) n̂ + O(ε²),
    n̂ = ẑ × v̂, because the component of ẑ × r_i across v̂ is r_i·v̂. The force is −μ F_zi
    times that, so (Σ F_zi r_i = 0 for static loads with the CG at their centroid)
    - the net force is −μ m g v̂ + O(ε²): d|v|/dt = −μ g, the path stays straight;
    - the torque is −(μ ω/|v|) Σ F_zi (r_i·v̂)², since r_i × n̂ = r_i·v̂.
    Hence dω/d|v| = n ω/|v| and ω = ω0 (|v|/v0)^n. It is the wheels' spread ALONG the
    velocity that brakes the spin:
    - sliding forwards (v̂ = body x): r_i·v̂ = a at the front (axle load m g b/L), −b at the
      rear (m g a/L), so Σ = m g (a² b + b² a)/L = m g a b and n = m a b / I;
    - sliding sideways (v̂ = body y): r_i·v̂ = ±t/2 for all four, Σ = m g t²/4 whatever the
      front/rear split, n = m t² / (4 I).
    Checked at |v| = v0/2 against (1/2)^n, to 2 % (heading drift ∫ω dt ≤ 0.03 rad moves
    cos²(β) by under 0.1 %; O(ε²) ≤ 1e-5).
    """
    c = car(cg_height_m=0.0, brake=(1.0,) * 4)
    v0, omega0 = 20.0, 0.02
    result = run(
        [c, c],
        [(0.0, 0.0)] * 2,
        [0.0, 0.0],
        [polar(v0, 0.0), polar(v0, math.pi / 2)],
        [omega0] * 2,
        record=True,
    )
    forwards = c.mass_kg * c.cg_to_front_axle_m * c.cg_to_rear_axle_m / c.yaw_inertia_kg_m2
    sideways = c.mass_kg * c.track_m**2 / (4 * c.yaw_inertia_kg_m2)
    assert abs(0.5**forwards - 0.5**sideways) > 0.2  # the two laws are told apart
    for trajectory, n in zip(result.trajectories, (forwards, sideways), strict=True):
        ratio = omega_at_half_speed(trajectory, v0) / omega0
        assert ratio == pytest.approx(0.5**n, rel=2e-2)


def spinning_properties(**changes):
    values = {
        'vehicle_id': 'car',
        'mass_kg': 1500.0,
        'yaw_inertia_kg_m2': 2500.0,
        'length_m': 4.7,
        'width_m': 1.8,
        'wheels': (1.0, 1.0, 1.0, 1.0),
        **changes,
    }
    return VehicleProperties(**values)


def first_below(t_s, values, threshold):
    return float(t_s[np.argmax(values < threshold)])


def test_translation_and_rotation_stop_together():
    """A locked spinning car stops sliding and spinning at the same instant; simple does not.

    Goyal, Ruina & Papadopoulos, "Planar sliding with dry friction, Part 2: Dynamics of
    motion", Wear 143 (1991) 331-352: a rigid body sliding and spinning on Coulomb friction
    over a support of finite extent comes to rest in translation and rotation at the same
    instant. The instants at which |v| falls below 1 % of its start and |ω| below 1 % of its
    start therefore differ by much less than the run-out time T (here under 5 % of T; the
    model's regularised last few cm/s are not Coulomb, and 1 % of different starts is not
    the same instant of a common stop). The simple model
    decelerates the two independently (μg and a constant yaw deceleration), so its instants
    differ by a third of its run-out or more (up to 97 % here).

    Along the way the CG never decelerates faster than μg: |Σ F_i| ≤ Σ |F_i| ≤ μ Σ F_zi =
    μ m g. Checked on the rates at every accepted step and on finite differences of the
    dense output while |v| > 0.1 m/s (below it the regularised tyre is a stiff damper whose
    last few milliseconds a cubic Hermite does not follow to 1 %).
    """
    properties = spinning_properties()
    chassis = chassis_from_properties(properties)
    friction = chassis.road.friction
    result = run(
        [chassis] * len(SPINNING),
        [(0.0, 0.0)] * len(SPINNING),
        [0.0] * len(SPINNING),
        [polar(v, beta) for v, _, beta in SPINNING],
        [omega for _, omega, _ in SPINNING],
        record=True,
    )
    for (v0, omega0, beta), trajectory, end_s in zip(
        SPINNING, result.trajectories, result.end_time_s, strict=True
    ):
        t_s, states = dense(trajectory)
        speeds = speed_of(states)
        slide_s = first_below(t_s, speeds, 0.01 * v0)
        spin_s = first_below(t_s, np.abs(states[:, OMEGA]), 0.01 * abs(omega0))
        assert abs(slide_s - spin_s) < 0.05 * end_s

        assert speed_of(trajectory.rate).max() <= friction * G * (1 + 1e-9)
        moving = speeds[:-1] > 0.1
        velocity = states[:, [VX, VY]]
        finite = np.hypot(*np.diff(velocity, axis=0).T) / np.diff(t_s)
        assert finite[moving].max() <= friction * G * (1 + 1e-3)

        start = StateSample('car', 0, (0.0, 0.0), 0.0, tuple(polar(v0, beta)), omega0)
        simple = simple_runout_for(start, properties, friction=friction)
        stamps = np.linspace(0, simple.rest_ns, 4001).astype(int)
        samples = [simple.state_at(int(s)) for s in stamps]
        simple_speeds = np.array([math.hypot(*s.velocity_mps) for s in samples])
        simple_rates = np.abs([s.yaw_rate_rad_s for s in samples])
        simple_t_s = stamps / 1e9
        simple_gap = first_below(simple_t_s, simple_speeds, 0.01 * v0) - first_below(
            simple_t_s, simple_rates, 0.01 * abs(omega0)
        )
        assert abs(simple_gap) > 0.3 * simple_t_s[-1]


def test_a_lifting_car_still_decelerates_at_most_mu_g():
    """Even when a wheel lifts (μ h > t/2), the tyres cannot decelerate the CG beyond μg.

    A tall narrow car (h = 0.9 m, t = 1.4 m, static stability factor t/(2h) = 0.78 < μ = 1)
    sliding sideways on locked wheels: quasi-static lateral transfer m h μ g / t exceeds the
    inner wheels' static load, so they lift. Vertical equilibrium still holds, Σ F_zi = m g,
    and each tyre gives at most μ F_zi, so |a| ≤ μ g (DESIGN.md) whatever the split.
    """
    c = car(cg_height_m=0.9, track_m=1.4, friction=1.0, brake=(1.0,) * 4)
    state = start_states(np.zeros((1, 2)), np.zeros(1), np.array([[0.0, 15.0]]), np.zeros(1))
    with np.errstate(over='ignore', invalid='ignore'):
        rate = dynamics.derivative(state, dynamics.WheelSet.of(ChassisArrays.of([c])))
    assert speed_of(rate[0]) <= G * (1 + 1e-9)


# 3. Steady cornering on free-rolling wheels ----------------------------------------------


def test_steady_yaw_rate_matches_the_linear_bicycle_model():
    """Small steer at speed: r = v δ / (L + K v²), K = (m/L)(b/C_f − a/C_r), to 2 %.

    The linear bicycle model (Gillespie 1992, ch. 6): per axle lateral force C α (C_f, C_r
    the axles' stiffnesses, two tyres each), slip angles α_f = δ − (v_y + a r)/u and
    α_r = −(v_y − b r)/u; steady state (force and moment balance with m u r) gives the yaw
    rate above. Free-rolling wheels without rolling resistance and no load transfer make the
    four-wheel model that bicycle: left and right tyres see the same lateral slip velocity
    (their rolling speeds u ∓ r t/2 differ by under 0.1 %, first order cancels) and the
    brush tyre's slope at zero slip is C. Linear range: the brush force is
    3 μ F_z θσ (1 − θσ + (θσ)²/3), θ = C / (3 μ F_z); at steady state each axle's force is its
    share of m a_y, so θσ = a_y / (3 μ g) on both axles: δ is chosen for a_y = 0.02 g, the
    axle stiffnesses fall by θσ = 0.7 %, which moves r by |K v² / (L + K v²)| θσ ≤ 0.8 %.
    The oversteering CG is tested below 0.75 of its critical speed sqrt(L / −K). The speed is
    read at the sampled instant (the slip angles' induced drag slows the car by ~2 mm/s).
    """
    stiffness = 60_000.0
    mass = 1500.0
    speeds = (10.0, 15.0, 20.0, 25.0)
    cases = []
    for a, b in ((1.1, 1.6), (1.6, 1.1)):  # understeering, oversteering
        wheelbase = a + b
        gradient = (mass / wheelbase) * (b / (2 * stiffness) - a / (2 * stiffness))
        if gradient < 0:
            assert max(speeds) < 0.75 * math.sqrt(wheelbase / -gradient)
        for v in speeds:
            steer = 0.02 * G * (wheelbase + gradient * v**2) / v**2
            cases.append((a, b, gradient, v, steer))
    chassis = [
        car(
            mass_kg=mass,
            cg_to_front_axle_m=a,
            cg_to_rear_axle_m=b,
            cg_height_m=0.0,
            cornering_stiffness_n_per_rad=stiffness,
            rolling_resistance=0.0,
            friction=1.0,
            steer_rad=steer,
        )
        for a, b, _, _, steer in cases
    ]
    result = run(
        chassis,
        [(0.0, 0.0)] * len(cases),
        [0.0] * len(cases),
        [(v, 0.0) for _, _, _, v, _ in cases],
        [0.0] * len(cases),
        max_time_s=6.0,
    )
    assert not result.at_rest.any()
    for (a, b, gradient, _, steer), state in zip(cases, result.final_state, strict=True):
        speed = speed_of(state)
        expected = speed * steer / (a + b + gradient * speed**2)
        assert state[OMEGA] == pytest.approx(expected, rel=2e-2)


# 4-5. Mirror symmetry and rigid motions --------------------------------------------------


@st.composite
def run_out_cases(draw):
    """A vehicle and its start: any chassis, wheel states, steer, road, pose and motion."""
    mass = draw(st.floats(900.0, 2600.0))
    wheel_state = st.sampled_from([0.0, 0.15, 0.5, 1.0]) | st.floats(0.0, 1.0)
    chassis = Chassis(
        vehicle_id='car',
        mass_kg=mass,
        yaw_inertia_kg_m2=mass * draw(st.floats(1.1, 1.5)) ** 2,
        cg_to_front_axle_m=draw(st.floats(0.9, 1.7)),
        cg_to_rear_axle_m=draw(st.floats(0.9, 1.7)),
        track_m=draw(st.floats(1.4, 1.8)),
        cg_height_m=draw(st.sampled_from([0.0]) | st.floats(0.3, 0.6)),
        cornering_stiffness_n_per_rad=mass * G / 4 * draw(st.floats(7.0, 12.0)),
        brake=tuple(draw(wheel_state) for _ in range(4)),
        steer_rad=draw(st.floats(-0.2, 0.2)),
        road=Road(draw(st.floats(0.3, 1.0)), draw(st.floats(0.0, 0.02))),
    )
    speed = draw(st.floats(0.0, 25.0))
    return (
        chassis,
        (draw(st.floats(-50.0, 50.0)), draw(st.floats(-50.0, 50.0))),
        draw(st.floats(-math.pi, math.pi)),
        polar(speed, draw(st.floats(-math.pi, math.pi))),
        draw(st.floats(-2.5, 2.5)),
    )


def run_cases(rows, **options):
    return run(*(list(column) for column in zip(*rows, strict=True)), max_time_s=30.0, **options)


def integration_bounds(steps, end_s, start, final):
    """Return the a-priori bound on two integrations' disagreement: position (m), yaw (rad).

    Each accepted step leaves a local error within ATOL + RTOL |y| per component (the
    integrator's tolerances); a position error stays, a velocity error grows into a position
    error over the time left. Summed over the steps without amplification, for two runs:
    2 n (tol_x + T tol_v), likewise for yaw and yaw rate.
    """
    atol, rtol = integrate.ATOL, integrate.RTOL
    reach = np.maximum(np.abs(start[[X, Y]]).max(), np.abs(final[[X, Y]]).max())
    position = atol[X] + rtol * reach + end_s * (atol[VX] + rtol * speed_of(start))
    turned = max(abs(start[YAW]), abs(final[YAW]))
    heading = atol[YAW] + rtol * turned + end_s * (atol[OMEGA] + rtol * abs(start[OMEGA]))
    return 2 * steps * position, 2 * steps * heading


def mirrored(row):
    chassis, (x, y), yaw, (vx, vy), omega = row
    fl, fr, rl, rr = chassis.brake
    flipped = dataclasses.replace(chassis, steer_rad=-chassis.steer_rad, brake=(fr, fl, rr, rl))
    return flipped, (x, -y), -yaw, (vx, -vy), -omega


@PROPERTY
@given(rows=st.lists(run_out_cases(), min_size=8, max_size=12))
def test_mirroring_the_case_in_the_x_axis_mirrors_the_rest_pose(rows):
    """The mirror image of a run-out in the world x axis is the run-out of the mirror image.

    Reflection y → −y is a symmetry of planar Coulomb/brush mechanics; it swaps left and right
    (brakes swapped, steer, yaw, lateral velocity and yaw rate negated), so the rest pose
    (x, y, ψ) maps to (x, −y, −ψ). Not bit-exact: the model sums the four wheels in the order
    FL, FR, RL, RR, and the mirror adds the rear pair in the other order (one rounding). While
    the integrator takes the same steps (step times equal to 1e-9 s) only that rounding
    separates the two, so the rest poses agree to 1e-9 relative; the step-size controller can
    amplify the rounding into a different step sequence (measured: 45 of 300 random cases,
    mostly multi-turn spins), and then the two are different integrations, each within its
    tolerance, so they agree within the integrator's a-priori bound (integration_bounds).
    """
    result = run_cases(rows + [mirrored(row) for row in rows], record=True)
    n = len(rows)
    same_steps = 0
    for i in range(n):
        original, image = result.trajectories[i], result.trajectories[n + i]
        rest = result.final_state[i, [X, Y, YAW]] * (1, -1, -1)
        image_rest = result.final_state[n + i, [X, Y, YAW]]
        assert result.at_rest[i] == result.at_rest[n + i]
        if original.t_s.shape == image.t_s.shape and np.allclose(
            original.t_s, image.t_s, rtol=0, atol=1e-9
        ):
            same_steps += 1
            np.testing.assert_allclose(image_rest, rest, rtol=1e-9, atol=1e-9)
        else:
            steps = max(result.steps[i], result.steps[n + i])
            end_s = max(result.end_time_s[i], result.end_time_s[n + i])
            position, heading = integration_bounds(
                steps, end_s, original.state[0], original.state[-1]
            )
            assert math.dist(image_rest[:2], rest[:2]) <= position
            assert abs(image_rest[2] - rest[2]) <= heading
    assert same_steps >= n // 2


def rotation(angle):
    return np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])


def moved(row, angle, pivot, shift):
    chassis, position, yaw, velocity, omega = row
    turn = rotation(angle)
    where = turn @ (np.asarray(position) - pivot) + pivot + shift
    return chassis, tuple(where), yaw + angle, tuple(turn @ velocity), omega


motions = st.tuples(
    st.floats(-math.pi, math.pi),
    st.tuples(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0)),
    st.tuples(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0)),
)


@settings(PROPERTY, max_examples=40)
@given(row=run_out_cases(), motion=motions, turned_states=st.integers(1, 8))
def test_the_equations_move_with_a_rigid_motion_of_the_state(row, motion, turned_states):
    """Rotating and translating a state rotates its acceleration and keeps every scalar rate.

    Tyre forces depend on the body-frame patch velocities only, which a rigid motion of the
    world (rotate by φ about p, translate by d) leaves unchanged; so the world acceleration
    turns by φ, and ω̇, the path rate |v| and the tyre power stay. The position is a pure
    integral, never an input. Checked on the derivative itself to 1e-9 (rounding of the
    yaw's cos/sin only), at up to 8 states of each drawn vehicle (other headings, speeds and
    yaw rates).
    """
    angle, pivot, shift = motion[0], np.array(motion[1]), np.array(motion[2])
    chassis, position, yaw, velocity, omega = row
    wheels = dynamics.WheelSet.of(ChassisArrays.of([chassis] * turned_states))
    rng = np.random.default_rng(turned_states)
    states = start_states(
        np.tile(position, (turned_states, 1)),
        yaw + rng.uniform(-1.0, 1.0, turned_states),
        np.array(velocity) * rng.uniform(0.2, 1.0, (turned_states, 1)),
        omega * rng.uniform(-1.0, 1.0, turned_states),
    )
    turned = states.copy()
    turn = rotation(angle)
    turned[:, [X, Y]] = (states[:, [X, Y]] - pivot) @ turn.T + pivot + shift
    turned[:, YAW] += angle
    turned[:, [VX, VY]] = states[:, [VX, VY]] @ turn.T
    rate = dynamics.derivative(states, wheels)
    turned_rate = dynamics.derivative(turned, wheels)
    scale = 1e-9 * (1.0 + np.abs(rate).max())
    np.testing.assert_allclose(turned_rate[:, [VX, VY]], rate[:, [VX, VY]] @ turn.T, atol=scale)
    np.testing.assert_allclose(turned_rate[:, [X, Y]], rate[:, [X, Y]] @ turn.T, atol=scale)
    others = [YAW, OMEGA, dynamics.PATH, dynamics.WORK]
    np.testing.assert_allclose(turned_rate[:, others], rate[:, others], rtol=1e-9, atol=scale)


@PROPERTY
@given(rows=st.lists(st.tuples(run_out_cases(), motions), min_size=8, max_size=12))
def test_a_rigid_motion_of_the_start_moves_the_rest_pose_alike(rows):
    """Rotate the start by φ about p and translate it by d: the rest pose moves the same way.

    The equations are invariant (test above), but the integrator is not: its error scale
    ATOL + RTOL |y| and its max norm over the x and y components change with the pose, so the
    moved case takes other steps and the two rest poses are two integrations of one motion,
    each within its tolerances. They agree within the a-priori bound of integration_bounds
    (measured: at most 0.08 of it for positions and 0.25 for yaw over 30 random cases, 0.02
    and 0.15 here; absolute differences up to 1 cm, so 1e-6 m holds only at tighter
    tolerances, next test).
    """
    starts = [row for row, _ in rows]
    moves = [moved(row, m[0], np.array(m[1]), np.array(m[2])) for row, m in rows]
    result = run_cases(starts + moves)
    n = len(rows)
    for i, (_, (angle, pivot, shift)) in enumerate(rows):
        start = np.array([*starts[i][1], starts[i][2], *starts[i][3], starts[i][4]])
        expected = rotation(angle) @ (result.rest_position_m[i] - pivot) + pivot + shift
        steps = max(result.steps[i], result.steps[n + i])
        end_s = max(result.end_time_s[i], result.end_time_s[n + i])
        position, heading = integration_bounds(steps, end_s, start, result.final_state[i])
        assert result.at_rest[i] == result.at_rest[n + i]
        assert math.dist(result.rest_position_m[n + i], expected) <= position
        assert abs(result.rest_yaw_rad[n + i] - (result.rest_yaw_rad[i] + angle)) <= heading


def test_the_rigid_motion_residual_is_integration_error(monkeypatch):
    """With the tolerances 1e-4 times tighter, a rigid motion moves the rest pose to 1e-5 m.

    The previous test's disagreement (up to 1 cm at the shipped tolerances on spinning,
    steered, part-braked cars) must be integration error, not a frame dependence: it shrinks
    with the tolerances. Two such cases (at the shipped tolerances 1.0 mm and 1.8e-5 m) agree
    at 1e-2 times the tolerances to 0.3 mm and at 1e-4 times to 0.7 and 2.2 um; tighter still
    (1e-5, 1e-6) they stay at 0.3-2 um: what is left is where the run-out is cut, the first
    accepted step below the rest speed of 0.01 m/s, which the two frames reach at different
    instants of the last, creeping millimetre. The bounds are 1e-5 m and 1e-6 rad.
    """
    monkeypatch.setattr(integrate, 'ATOL', integrate.ATOL * 1e-4)
    monkeypatch.setattr(integrate, 'RTOL', integrate.RTOL * 1e-4)
    spinning = car(brake=(0.1, 0.0, 0.1, 1.0), steer_rad=-0.2, friction=0.8)
    braked = car(brake=(0.3, 1.0, 0.0, 1.0), cg_height_m=0.0, friction=0.6)
    rows = [
        (spinning, (-12.7, 27.8), -1.48, (8.57, 18.57), 1.58),
        (braked, (5.0, -3.0), 2.0, (-15.0, 6.0), -2.0),
    ]
    angle, pivot, shift = 2.1, np.array([20.0, -7.0]), np.array([-35.0, 44.0])
    result = run_cases(rows + [moved(row, angle, pivot, shift) for row in rows])
    for i in range(len(rows)):
        expected = rotation(angle) @ (result.rest_position_m[i] - pivot) + pivot + shift
        assert math.dist(result.rest_position_m[len(rows) + i], expected) < 1e-5
        turned = result.rest_yaw_rad[len(rows) + i] - result.rest_yaw_rad[i] - angle
        assert abs(turned) < 1e-6


# 7. The time limit -------------------------------------------------------------------------


def test_free_rolling_without_resistance_runs_to_the_time_limit():
    """Free-rolling, unsteered, no rolling resistance: no tyre force, so no end but the limit.

    Straight ahead every patch rolls without slip (V_s = 0), so every force is zero: the
    vehicle coasts at constant velocity, is never at rest and its run-out ends at max_time_s
    exactly (the last step is cut to the limit), at start + v T. To the position tolerance
    (1e-4 m), not to rounding: the tyres' lateral damping (time constant m u / ΣC, 0.03 s at
    3 m/s) is stiff for the explicit integrator, whose steps ride its stability limit, so the
    rounding in the body-frame lateral velocity grows to the tolerance (~1e-6 m/s) and stays.
    """
    limits = [0.37, 3.0, 7.1]
    chassis = [car(rolling_resistance=0.0, cg_height_m=h) for h in (0.0, 0.55, 0.55)]
    velocity = [polar(10.0, 0.3), polar(25.0, -2.0), polar(3.0, 1.0)]
    result = run(
        chassis, [(1.0, 2.0)] * 3, [0.3, -2.0, 1.0], velocity, [0.0] * 3, max_time_s=limits
    )
    assert not result.at_rest.any()
    assert result.end_time_s.tolist() == limits
    for i, limit in enumerate(limits):
        np.testing.assert_allclose(
            result.rest_position_m[i],
            np.add((1.0, 2.0), np.multiply(velocity[i], limit)),
            rtol=0,
            atol=1e-4,
        )


def test_a_vehicle_at_rest_stays_at_rest():
    """A vehicle below the rest thresholds (0.01 m/s, 0.01 rad/s) ends at once, unmoved."""
    result = run(
        [car(), car(brake=(1.0,) * 4)],
        [(3.0, 4.0), (-1.0, 0.5)],
        [1.0, -0.2],
        [(0.0, 0.0), (0.005, -0.005)],
        [0.0, 0.009],
    )
    assert result.at_rest.all()
    assert result.end_time_s.tolist() == [0.0, 0.0]
    assert result.steps.tolist() == [0, 0]
    np.testing.assert_array_equal(result.rest_position_m, [(3.0, 4.0), (-1.0, 0.5)])
    np.testing.assert_array_equal(result.rest_yaw_rad, [1.0, -0.2])


# 8. Wheel states ---------------------------------------------------------------------------


def test_braked_wheels_at_slip_0_15_need_more_road_than_locked_ones_until_full_sliding():
    """Slip ratio 0.15 on all four: d = v² / (2 μ_eff g), longer than locked unless it slides.

    Brush tyre, isotropic stiffness (Pacejka 2012, sec. 3.2): a wheel at slip ratio s rolls at
    (1 − s) u and its patch slips at s u, so the theoretical slip is σ = s/(1 − s) = 0.1765.
    With θ = C / (3 μ F_z) its force is μ F_z (1 − (1 − θσ)³) while θσ < 1 and μ F_z once the
    whole patch slides (θσ ≥ 1). The default stiffness (0.17 per degree times a quarter of
    the weight: C = 9.74 m g / 4) on a car with the CG mid-wheelbase (F_z = m g / 4) gives
    θσ = 9.74 σ / (3 μ) = 0.573 / μ:
    - μ = 0.8: θσ = 0.716, F = 0.977 μ F_z: the braked car slides 1/0.977 = 1.023 times as far;
    - μ = 0.5 (θσ = 1.15) and 0.3 (1.91): full sliding, the same distance as locked.
    The test evaluates μ_eff per case from the chassis' stiffness and loads (CG height 0, no
    load transfer), to 0.5 %. Where the braked car fully slides it matches the locked one to
    1e-3 of the distance: below about 1 m/s the slip floor of a turning wheel (V_SLIP, 0.865
    m/s at s = 0.15, docs/runout.md) softens its force in the last metre: 1 cm in 68 m, 2 cm
    in 41 m.
    """
    for friction in (0.3, 0.5, 0.8):
        properties = spinning_properties(cg_height_m=0.0, wheels=(0.15,) * 4)
        braked = chassis_from_properties(properties, Road(friction, 0.0))
        locked = dataclasses.replace(braked, brake=(1.0,) * 4)
        result = run([locked, braked], [(0.0, 0.0)] * 2, [0.0] * 2, [(20.0, 0.0)] * 2, [0.0] * 2)
        sigma = 0.15 / 0.85
        load = properties.mass_kg * G / 4
        theta_sigma = braked.cornering_stiffness_n_per_rad / (3 * friction * load) * sigma
        share = 1 - (1 - theta_sigma) ** 3 if theta_sigma < 1 else 1.0
        distance = 20.0**2 / (2 * share * friction * G)
        assert result.rest_position_m[1, 0] == pytest.approx(distance, rel=5e-3)
        if friction == 0.8:
            assert 0.7 < theta_sigma < 0.72
            assert result.rest_position_m[1, 0] > 1.02 * result.rest_position_m[0, 0]
        else:
            assert theta_sigma > 1
            assert result.rest_position_m[1, 0] == pytest.approx(
                result.rest_position_m[0, 0], rel=1e-3
            )


def yaw_growth_rate(chassis, speed, front_stiffness, rear_stiffness):
    """Return the largest real part of the linear bicycle model's yaw/sideslip eigenvalues."""
    m, inertia = chassis.mass_kg, chassis.yaw_inertia_kg_m2
    a, b = chassis.cg_to_front_axle_m, chassis.cg_to_rear_axle_m
    cf, cr = front_stiffness, rear_stiffness
    matrix = np.array(
        [
            [-(cf + cr) / (m * speed), -(a * cf - b * cr) / (m * speed) - speed],
            [
                -(a * cf - b * cr) / (inertia * speed),
                -(a * a * cf + b * b * cr) / (inertia * speed),
            ],
        ]
    )
    return float(np.linalg.eigvals(matrix).real.max())


def test_locked_rear_wheels_spin_the_car_locked_front_wheels_keep_it_straight():
    """Rear wheels locked, a small yaw rate grows into a spin; front wheels locked, it dies.

    A locked tyre's lateral force is its sliding friction's component across the wheel,
    μ F_z sin α ≈ μ F_z α: a cornering stiffness of μ F_z, about 1/10 of a rolling tyre's.
    In the linear bicycle model (states v_y, r; C_f, C_r per axle) the yaw mode is unstable
    when C_f C_r L² / (m u²) < a C_f − b C_r: with the rear axle locked (C_r = μ m g a / L)
    that holds and the yaw rate grows like e^(λ t) (λ ≈ 3.7 /s at 22 m/s here: the classic
    rear-lock spin-out, the car ends facing backwards); with the front axle locked
    (C_f = μ m g b / L) both eigenvalues have negative real parts and the yaw rate decays.
    The growth rate of the rear-locked car between 0.6 s and 1.0 s (the stable mode gone,
    |ω| still under 0.05 rad/s) matches λ at the instant's speed to 3 %.
    """
    rear, front = (
        car(cg_height_m=0.0, rolling_resistance=0.0, brake=b)
        for b in ((0.0, 0.0, 1.0, 1.0), (1.0, 1.0, 0.0, 0.0))
    )
    result = run(
        [rear, front, rear, front],
        [(0.0, 0.0)] * 4,
        [0.0] * 4,
        [(25.0, 0.0)] * 4,
        [0.002, 0.002, -0.02, -0.02],
        record=True,
    )
    rolling = 2 * rear.cornering_stiffness_n_per_rad
    friction_per_m = rear.mass_kg * G * rear.road.friction / rear.wheelbase_m

    def rear_locked(u):
        return yaw_growth_rate(rear, u, rolling, friction_per_m * rear.cg_to_front_axle_m)

    def front_locked(u):
        return yaw_growth_rate(front, u, friction_per_m * front.cg_to_rear_axle_m, rolling)

    trajectory = result.trajectories[0]
    states = np.array([trajectory.at(t) for t in np.linspace(0.6, 1.0, 5)])
    rates = dynamics.derivative(states, dynamics.WheelSet.of(ChassisArrays.of([rear] * 5)))
    for state, rate in zip(states, rates, strict=True):
        assert 0 < state[OMEGA] < 0.05
        assert rate[OMEGA] / state[OMEGA] == pytest.approx(rear_locked(speed_of(state)), rel=3e-2)
    for i in (0, 2):  # rear locked: spun round
        assert abs(result.rest_yaw_rad[i]) > math.pi / 2
        assert np.sign(result.rest_yaw_rad[i]) == np.sign(result.trajectories[i].state[0, OMEGA])
    for i in (1, 3):  # front locked: straight
        assert front_locked(25.0) < 0 and front_locked(1.0) < 0
        omega0 = abs(result.trajectories[i].state[0, OMEGA])
        assert np.abs(result.trajectories[i].state[:, OMEGA]).max() <= omega0
        assert abs(result.rest_yaw_rad[i]) < 0.01
