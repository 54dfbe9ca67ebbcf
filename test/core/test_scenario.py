"""Scenario files, the run-out model and the shipped paper scenario (no ROS)."""

import math
import pathlib
import re

import pytest

from crash_analysis.bag.case_files import load_scenario
from crash_analysis.core.contact import ContactDetector, StateSample
from crash_analysis.core.impact import paper
from crash_analysis.core.runout import free_motion, runout_for, STANDARD_GRAVITY_MPS2
from crash_analysis.core.scenario import scenario_from_mapping
from crash_analysis.core.vehicle import VehicleProperties


REPO = pathlib.Path(__file__).resolve().parents[2]
NS = 1_000_000_000
CAR = VehicleProperties(
    vehicle_id='car', mass_kg=1500.0, yaw_inertia_kg_m2=2500.0, length_m=4.5, width_m=1.8
)


def _sample(vx=0.0, vy=0.0, yaw_rate=0.0, stamp_ns=0):
    return StateSample(
        vehicle_id='car',
        stamp_ns=stamp_ns,
        position_m=(1.0, 2.0),
        yaw_rad=0.5,
        velocity_mps=(vx, vy),
        yaw_rate_rad_s=yaw_rate,
    )


def test_free_motion_is_constant_velocity_and_yaw_rate():
    later = free_motion(_sample(vx=3.0, vy=-4.0, yaw_rate=0.2), 2 * NS)
    assert later.position_m == pytest.approx((7.0, -6.0))
    assert later.yaw_rad == pytest.approx(0.9)


def test_runout_slides_the_coulomb_distance_and_stops():
    # v^2 / (2 mu g) and v / (mu g), from the work-energy theorem and impulse-momentum.
    mu, v = 0.8, 20.0
    runout = runout_for(_sample(vx=12.0, vy=16.0), CAR, friction=mu, model='simple')
    stop_s = v / (mu * STANDARD_GRAVITY_MPS2)
    rest = runout.state_at(round(10 * NS))
    travelled = math.dist(rest.position_m, (1.0, 2.0))
    assert travelled == pytest.approx(v**2 / (2 * mu * STANDARD_GRAVITY_MPS2), rel=1e-12)
    assert rest.velocity_mps == (0.0, 0.0)
    # direction kept: along (3, 4)
    assert (rest.position_m[0] - 1.0) / (rest.position_m[1] - 2.0) == pytest.approx(0.75)
    half = runout.state_at(round(stop_s / 2 * NS))
    assert math.hypot(*half.velocity_mps) == pytest.approx(v / 2, rel=1e-6)
    assert runout.rest_ns >= round(stop_s * NS)


def test_runout_yaw_rate_decays_linearly_to_zero():
    runout = runout_for(_sample(yaw_rate=-2.0), CAR, friction=0.8, model='simple')
    alpha = runout.yaw_deceleration_rad_s2
    assert alpha > 0
    stop_s = 2.0 / alpha
    mid = runout.state_at(round(stop_s / 2 * NS))
    assert mid.yaw_rate_rad_s == pytest.approx(-1.0, rel=1e-6)
    rest = runout.state_at(round(2 * stop_s * NS))
    assert rest.yaw_rate_rad_s == 0.0
    # area under a linear decay: omega0 * T / 2
    assert rest.yaw_rad == pytest.approx(0.5 - 2.0 * stop_s / 2, rel=1e-9)


def test_runout_rejects_non_positive_friction():
    with pytest.raises(ValueError, match='friction must be > 0, got -0.1'):
        runout_for(_sample(), CAR, friction=-0.1, model='simple')
    with pytest.raises(ValueError, match='friction must be a finite number > 0, got -0.1'):
        runout_for(_sample(), CAR, friction=-0.1)  # the tyre model's road


def _minimal(**vehicle):
    spec = {
        'id': 'a',
        'mass_kg': 1000,
        'yaw_inertia_kg_m2': 1500,
        'length_m': 4,
        'width_m': 2,
        'position_m': [0, 0],
        'yaw_deg': 90,
        'velocity_mps': [1, 2],
    }
    spec.update(vehicle)
    return {'sample_rate_hz': 100, 'duration_s': 1, 'vehicles': [spec]}


def test_scenario_reads_speed_and_angle_in_the_paper_units():
    scenario = scenario_from_mapping(
        _minimal(velocity_mps=None)
        | {
            'vehicles': [
                {
                    'id': 'a',
                    'mass_kg': 1000,
                    'yaw_inertia_kg_m2': 1500,
                    'length_m': 4,
                    'width_m': 2,
                    'position_m': [0, 0],
                    'yaw_rad': 0.0,
                    'speed_kmh': 36.0,
                    'velocity_angle_deg': 90.0,
                }
            ]
        }
    )
    vx, vy = scenario.vehicles[0].initial.velocity_mps
    assert (vx, vy) == pytest.approx((0.0, 10.0), abs=1e-12)
    assert scenario.sample_period_ns == 10_000_000


@pytest.mark.parametrize(
    'change, message',
    [
        ({'mass_kg': -5}, "vehicle 'a': mass_kg must be a finite number > 0, got -5.0"),
        ({'length_m': float('nan')}, 'length_m must be a finite number, got nan'),
        ({'yaw_rad': 0.1}, 'give exactly one of yaw_rad, yaw_deg, got yaw_rad, yaw_deg'),
        ({'position_m': [1]}, 'position_m must be a list of two numbers, got \\[1\\]'),
        ({'cg_to_front_m': 9.0}, 'cg_to_front_m must be in \\[0, 4.0\\]'),
    ],
)
def test_bad_scenarios_name_the_field_and_value(change, message):
    with pytest.raises(ValueError, match=message):
        scenario_from_mapping(_minimal(**change))


def test_shipped_paper_scenario_meets_the_paper_contact_configuration():
    scenario = load_scenario(REPO / 'scenarios' / 'paper_crash.yaml')
    starts = {v.properties.vehicle_id: v for v in scenario.vehicles}
    assert [v.properties.mass_kg for v in scenario.vehicles] == list(paper.MASS_KG)
    for k, vehicle_id in enumerate(('audi', 'mazda')):
        initial = starts[vehicle_id].initial
        assert math.hypot(*initial.velocity_mps) * 3.6 == pytest.approx(paper.SPEED_BEFORE_KMH[k])
        angle = math.degrees(math.atan2(initial.velocity_mps[1], initial.velocity_mps[0]))
        assert angle % 360 == pytest.approx(paper.VELOCITY_ANGLE_DEG[k] % 360)
    detector = ContactDetector({v: s.properties.footprint for v, s in starts.items()})
    events = []
    for k in range(int(scenario.duration_s * scenario.sample_rate_hz)):
        for start in scenario.vehicles:
            events += detector.add_sample(free_motion(start.initial, k * 10_000_000))
        if events:
            break
    assert len(events) == 1 and events[0].kind == 'impact'
    event = events[0]
    normal_deg = math.degrees(math.atan2(event.normal[1], event.normal[0]))
    assert normal_deg == pytest.approx(paper.NORMAL_ANGLE_DEG, abs=0.05)
    arms = [r[0] * event.normal[1] - r[1] * event.normal[0] for r in event.lever_arms_m]
    assert arms == pytest.approx(list(paper.LEVER_ARM_M), abs=0.002)
    # rho: the angles between each velocity and the normal line, as the paper's Fig. 5
    for k, state in enumerate(event.states):
        angle = math.degrees(math.atan2(state.velocity_mps[1], state.velocity_mps[0]))
        rho = abs((angle - normal_deg + 90) % 180 - 90)
        assert rho == pytest.approx(paper.RHO_DEG[k], abs=0.05)


def test_a_swapped_contact_solves_to_the_mirrored_impact():
    from crash_analysis.core.impact import ImpactSettings
    from crash_analysis.core.pipeline import solve_contact, swapped

    scenario = load_scenario(REPO / 'scenarios' / 'paper_crash.yaml')
    props = {v.properties.vehicle_id: v.properties for v in scenario.vehicles}
    detector = ContactDetector({v: p.footprint for v, p in props.items()})
    events = []
    for k in range(100):
        for start in scenario.vehicles:
            events += detector.add_sample(free_motion(start.initial, k * 10_000_000))
    (event,) = events
    other = swapped(event)
    assert other.vehicle_ids == ('mazda', 'audi')
    assert other.feature == 'corner_of_2_on_side_of_1'
    assert swapped(other) == event
    settings = ImpactSettings(model='kudlich_slibar', restitution=0.1)
    a = solve_contact(event, props, settings).result
    b = solve_contact(other, props, settings).result
    # The impulse on the Audi is -P in one order and +P' in the other: P' = -P.
    assert b.impulse_ns == pytest.approx(tuple(-p for p in a.impulse_ns), rel=1e-12)
    assert b.vehicles[0].velocity_mps == pytest.approx(a.vehicles[1].velocity_mps, rel=1e-12)
    assert b.vehicles[1].yaw_rate_rad_s == pytest.approx(a.vehicles[0].yaw_rate_rad_s, rel=1e-12)


def test_the_runout_defaults_to_the_tyre_model_on_dry_asphalt():
    scenario = scenario_from_mapping(_minimal())
    assert scenario.runout_model == 'tyres'
    assert scenario.runout_friction == 0.8
    assert scenario.rolling_resistance == 0.015
    assert scenario.runout_max_time_s == 60.0


def test_the_runout_section_sets_model_friction_rolling_resistance_and_time():
    runout = {'model': 'simple', 'friction': 0.4, 'rolling_resistance': 0, 'max_time_s': 5}
    scenario = scenario_from_mapping(_minimal() | {'runout': runout})
    assert (scenario.runout_model, scenario.runout_friction) == ('simple', 0.4)
    assert (scenario.rolling_resistance, scenario.runout_max_time_s) == (0.0, 5.0)


@pytest.mark.parametrize(
    'runout, message',
    [
        ({'model': 'coulomb'}, "runout.model must be one of tyres, simple, got 'coulomb'"),
        ({'model': None}, 'runout.model must be one of tyres, simple, got None'),
        ({'friction': 0}, 'runout.friction must be > 0, got 0.0'),
        ({'friction': 'dry'}, "runout: friction must be a finite number, got 'dry'"),
        ({'rolling_resistance': -0.01}, 'runout.rolling_resistance must be >= 0, got -0.01'),
        ({'max_time_s': 0}, 'runout.max_time_s must be > 0, got 0.0'),
        ({'max_time_s': float('inf')}, 'runout: max_time_s must be a finite number, got inf'),
    ],
)
def test_a_bad_runout_value_is_refused_naming_it(runout, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        scenario_from_mapping(_minimal() | {'runout': runout})


def test_the_paper_cars_carry_their_manufacturers_chassis():
    scenario = load_scenario(REPO / 'scenarios' / 'paper_crash.yaml')
    cars = {v.properties.vehicle_id: v.properties for v in scenario.vehicles}
    assert scenario.runout_model == 'tyres' and scenario.runout_friction == 0.8
    # Audi A8 D3 and Mazda 6 GG: wheelbase and front track (manufacturer data); CG heights of
    # the laden cars (the paper, Sec. 2).
    assert (cars['audi'].wheelbase_m, cars['audi'].track_m) == (2.944, 1.629)
    assert (cars['mazda'].wheelbase_m, cars['mazda'].track_m) == (2.675, 1.540)
    assert (cars['audi'].cg_height_m, cars['mazda'].cg_height_m) == (0.558, 0.573)
    for vehicle_id, share in (('audi', 0.47), ('mazda', 0.42)):
        properties = cars[vehicle_id]
        # The file's CG estimate: this share of the wheelbase behind the front axle.
        assert properties.cg_to_front_axle_m == pytest.approx(
            share * properties.wheelbase_m, abs=1e-3
        )
        front_overhang = properties.cg_to_front_m - properties.cg_to_front_axle_m
        rear_overhang = properties.length_m - properties.wheelbase_m - front_overhang
        assert 0.9 <= front_overhang <= 1.0 and 1.0 <= rear_overhang <= 1.2
        assert properties.wheels == (0.15,) * 4  # braked: assumed, the paper says nothing
