"""Run-out case files checked into values: defaults, wheel states, refusals naming the value."""

import copy
import math

import numpy as np
import pytest

from crash_analysis.core.runout.case import runout_case_from_mapping, RunOutCase


def vehicle(**changes):
    spec = {
        'id': 'car',
        'mass_kg': 1500.0,
        'yaw_inertia_kg_m2': 2500.0,
        'length_m': 4.5,
        'width_m': 1.8,
        'position_m': [1.0, -2.0],
        'yaw_rad': 0.3,
        'velocity_mps': [12.0, 4.0],
    }
    spec.update(changes)
    return spec


def case(*vehicles, **top):
    return {'vehicles': list(vehicles) or [vehicle()], **top}


def test_a_minimal_case_takes_the_documented_defaults():
    parsed = runout_case_from_mapping(case())
    assert isinstance(parsed, RunOutCase)
    assert (parsed.road.friction, parsed.road.rolling_resistance) == (0.8, 0.015)
    assert parsed.max_time_s == 60.0
    (chassis,) = parsed.chassis
    # docs/runout.md: wheelbase 0.58 of the length centred in it, track 0.86 of the width,
    # CG 0.55 m high, cornering stiffness 0.17 of the static tyre load per degree.
    assert chassis.wheelbase_m == pytest.approx(0.58 * 4.5)
    assert chassis.cg_to_front_axle_m == pytest.approx(0.58 * 4.5 / 2)
    assert chassis.track_m == pytest.approx(0.86 * 1.8)
    assert chassis.cg_height_m == 0.55
    assert chassis.cornering_stiffness_n_per_rad == pytest.approx(
        0.17 * 180 / math.pi * 1500.0 * 9.80665 / 4
    )
    assert chassis.brake == (0.0, 0.0, 0.0, 0.0) and chassis.steer_rad == 0.0
    assert parsed.vehicle_ids == ('car',)


def test_the_start_state_is_the_given_pose_and_motion():
    parsed = runout_case_from_mapping(case(vehicle(yaw_rate_rad_s=-1.5)))
    # x, y, yaw, vx, vy, yaw rate, path length, work
    np.testing.assert_array_equal(parsed.start_state, [[1.0, -2.0, 0.3, 12.0, 4.0, -1.5, 0, 0]])


def test_given_chassis_values_and_road_are_used():
    parsed = runout_case_from_mapping(
        case(
            vehicle(
                cg_to_front_m=2.0,
                wheelbase_m=2.7,
                cg_to_front_axle_m=1.2,
                track_m=1.55,
                cg_height_m=0.0,
                tyre_cornering_stiffness_n_per_rad=60000.0,
                steer_rad=0.1,
            ),
            road={'friction': 0.5, 'rolling_resistance': 0.02},
            max_time_s=12.5,
        )
    )
    (chassis,) = parsed.chassis
    assert (chassis.cg_to_front_axle_m, chassis.cg_to_rear_axle_m) == pytest.approx((1.2, 1.5))
    assert (chassis.track_m, chassis.cg_height_m) == (1.55, 0.0)
    assert chassis.cornering_stiffness_n_per_rad == 60000.0
    assert chassis.steer_rad == 0.1
    assert (chassis.road.friction, chassis.road.rolling_resistance) == (0.5, 0.02)
    assert parsed.max_time_s == 12.5


@pytest.mark.parametrize(
    ('wheels', 'brake'),
    [
        ('rolling', (0.0, 0.0, 0.0, 0.0)),
        ('locked', (1.0, 1.0, 1.0, 1.0)),
        ('braked', (0.15, 0.15, 0.15, 0.15)),
        (0.4, (0.4, 0.4, 0.4, 0.4)),
        (['locked', 'rolling', 0.3, 'braked'], (1.0, 0.0, 0.3, 0.15)),
    ],
    ids=str,
)
def test_wheel_states_become_brake_fractions(wheels, brake):
    (chassis,) = runout_case_from_mapping(case(vehicle(wheels=wheels))).chassis
    assert chassis.brake == brake


def test_vehicles_keep_their_order():
    parsed = runout_case_from_mapping(
        case(vehicle(id='b', position_m=[5, 5]), vehicle(id='a', wheels='locked'))
    )
    assert parsed.vehicle_ids == ('b', 'a')
    assert parsed.start_state.shape == (2, 8)
    assert parsed.chassis[1].brake == (1.0, 1.0, 1.0, 1.0)


def _without(key):
    spec = vehicle()
    del spec[key]
    return case(spec)


REFUSED = {
    'unknown top key': (case(max_time=3.0), "unknown key 'max_time' (did you mean 'max_time_s'?)"),
    'unknown road key': (
        case(road={'frictoin': 0.7}),
        "road: unknown key 'frictoin' (did you mean 'friction'?)",
    ),
    'unknown vehicle key': (
        case(vehicle(mass=1500.0)),
        "vehicle 'car': unknown key 'mass' (did you mean 'mass_kg'?)",
    ),
    'a key without a match': (case(vehicle(colour='red')), "'colour'; valid keys: "),
    'bad wheel word': (case(vehicle(wheels='lockd')), 'wheels must be one of rolling, locked'),
    'bad wheel word value': (case(vehicle(wheels='lockd')), "got 'lockd'"),
    'brake fraction 1.5': (case(vehicle(wheels=1.5)), "vehicle 'car': wheels must be one of"),
    'brake fraction 1.5 value': (case(vehicle(wheels=1.5)), 'got 1.5'),
    'one wheel of four': (
        case(vehicle(wheels=['locked', 'rolling', 1.5, 'rolling'])),
        "vehicle 'car': wheels[2] (rear_left) must be one of rolling, locked, braked or a brake "
        'fraction in [0, 1], got 1.5',
    ),
    'three wheels': (case(vehicle(wheels=['locked'] * 3)), 'must list 4 wheels'),
    'negative mass': (
        case(vehicle(mass_kg=-1500.0)),
        "vehicle 'car': mass_kg must be a finite number > 0, got -1500.0",
    ),
    'mass not a number': (
        case(vehicle(mass_kg='heavy')),
        "vehicle 'car': mass_kg must be a finite number, got 'heavy'",
    ),
    'missing velocity': (_without('velocity_mps'), "vehicle 'car': missing 'velocity_mps'"),
    'missing yaw': (_without('yaw_rad'), "vehicle 'car': missing 'yaw_rad'"),
    'velocity not a pair': (
        case(vehicle(velocity_mps=[1.0, 2.0, 3.0])),
        "vehicle 'car': velocity_mps must be a list of two numbers, got [1.0, 2.0, 3.0]",
    ),
    'no id': (case({'mass_kg': 1.0}), 'vehicles[0]: id must be a non-empty string, got None'),
    'vehicle not a mapping': (case('car'), "vehicles[0] must be a mapping, got 'car'"),
    'no vehicles': ({'vehicles': []}, 'vehicles must be a non-empty list, got []'),
    'duplicate ids': (case(vehicle(), vehicle()), "vehicle ids must be unique, got 'car'"),
    'max time 0': (case(max_time_s=0), 'max_time_s must be > 0, got 0'),
    'road friction 0': (case(road={'friction': 0.0}), 'road friction must be a finite number > 0'),
    'road not a mapping': (case(road=0.8), 'road must be a mapping'),
    'steer too large': (case(vehicle(steer_rad=2.0)), 'steer_rad must be a finite number'),
    'track wider than the car': (case(vehicle(track_m=2.0)), 'track_m must be a finite number'),
    'CG behind the rear axle': (
        case(vehicle(wheelbase_m=2.7, cg_to_front_axle_m=2.9)),
        'cg_to_front_axle_m must be a finite number in (0, wheelbase_m = 2.7)',
    ),
    'not a mapping': ([vehicle()], 'a run-out case must be a mapping, got list'),
}


@pytest.mark.parametrize(('data', 'message'), REFUSED.values(), ids=REFUSED.keys())
def test_bad_cases_are_refused_naming_the_key_and_the_value(data, message):
    original = copy.deepcopy(data)
    with pytest.raises(ValueError) as error:
        runout_case_from_mapping(data)
    assert message in str(error.value)
    assert data == original
