"""Vehicle properties: the chassis fields of the tyre run-out, their checks and the wheel words."""

import math
import re

import pytest

from crash_analysis.core.vehicle import (
    BRAKED_SLIP_RATIO,
    VehicleProperties,
    wheel_brake_fractions,
    WHEEL_NAMES,
    WHEEL_STATES,
)


def _pattern(message: str) -> str:
    """Return the regex of an expected message, '...' standing for any text."""
    return '.*'.join(re.escape(part) for part in message.split('...'))


def car(**changes):
    # A 4.5 m x 1.8 m car, CG 2.1 m behind the front bumper (2.4 m ahead of the rear one).
    values = dict(
        vehicle_id='car',
        mass_kg=1500.0,
        yaw_inertia_kg_m2=2500.0,
        length_m=4.5,
        width_m=1.8,
        cg_to_front_m=2.1,
    )
    return VehicleProperties(**(values | changes))


def test_without_chassis_values_every_one_is_the_models_default():
    plain = car()
    assert (
        plain.wheelbase_m,
        plain.cg_to_front_axle_m,
        plain.track_m,
        plain.cg_height_m,
        plain.tyre_cornering_stiffness_n_per_rad,
    ) == (None, None, None, None, None)
    assert plain.wheels == (0.0, 0.0, 0.0, 0.0)  # all four rolling freely
    assert plain.steer_rad == 0.0


def test_the_paper_cars_chassis_is_accepted():
    # Audi A8 D3 (manufacturer data) with the paper scenario's CG estimate and the paper's
    # laden CG height.
    audi = VehicleProperties(
        vehicle_id='audi',
        mass_kg=2300.0,
        yaw_inertia_kg_m2=4277.0,
        length_m=5.051,
        width_m=1.894,
        cg_to_front_m=2.33,
        wheelbase_m=2.944,
        cg_to_front_axle_m=1.384,
        track_m=1.629,
        cg_height_m=0.558,
        tyre_cornering_stiffness_n_per_rad=60_000.0,
        wheels=(1.0, 0.0, 0.0, BRAKED_SLIP_RATIO),
        steer_rad=-0.2,
    )
    assert audi.wheels[0] == 1.0 and audi.steer_rad == -0.2


def test_limits_that_are_physical_are_accepted():
    # Each bound the checks draw, met exactly where it is closed.
    car(wheelbase_m=4.5, cg_to_front_axle_m=2.1)  # axles at both bumpers
    car(track_m=1.8, cg_height_m=0.0)  # wheels at the sides; no load transfer
    car(cg_to_front_axle_m=1.0)  # without a wheelbase only > 0 (and inside the footprint)
    car(wheels=(0, 1, 0.5, 1), steer_rad=math.pi / 2 - 1e-9)


@pytest.mark.parametrize(
    'change, message',
    [
        (
            {'wheelbase_m': 4.6},
            "vehicle 'car': wheelbase_m must be a finite number in (0, length_m = 4.5], "
            "or None (the run-out model's default), got 4.6",
        ),
        ({'wheelbase_m': 0.0}, "vehicle 'car': wheelbase_m must be...got 0.0"),
        ({'wheelbase_m': math.nan}, "vehicle 'car': wheelbase_m must be...got nan"),
        (
            {'wheelbase_m': 2.7, 'cg_to_front_axle_m': 2.7},
            "vehicle 'car': cg_to_front_axle_m must be a finite number in (0, wheelbase_m = 2.7) "
            '(the CG between the axles)',
        ),
        (
            {'wheelbase_m': 2.7, 'cg_to_front_axle_m': 0.0},
            "vehicle 'car': cg_to_front_axle_m must be...got 0.0",
        ),
        (
            {'cg_to_front_axle_m': -0.5},
            "vehicle 'car': cg_to_front_axle_m must be a finite number > 0,...got -0.5",
        ),
        (
            {'cg_to_front_axle_m': 2.2},
            "vehicle 'car': cg_to_front_axle_m must be a finite number <= 2.1 "
            '(the CG to the front bumper: the axle inside the footprint),...got 2.2',
        ),
        (
            {'wheelbase_m': 4.0, 'cg_to_front_axle_m': 1.5},
            "vehicle 'car': the rear axle must lie inside the footprint: wheelbase_m - "
            'cg_to_front_axle_m = 2.5 m (CG to rear axle) exceeds the CG to rear bumper, 2.4 m',
        ),
        ({'track_m': 1.9}, "vehicle 'car': track_m must be...(0, width_m = 1.8],...got 1.9"),
        ({'track_m': -1.5}, "vehicle 'car': track_m must be...got -1.5"),
        ({'cg_height_m': -0.01}, "vehicle 'car': cg_height_m must be...>= 0...got -0.01"),
        ({'cg_height_m': math.inf}, "vehicle 'car': cg_height_m must be...got inf"),
        (
            {'tyre_cornering_stiffness_n_per_rad': 0.0},
            "vehicle 'car': tyre_cornering_stiffness_n_per_rad must be a finite number > 0..."
            'got 0.0',
        ),
        (
            {'wheels': (0.0, 0.0, 0.0)},
            "vehicle 'car': wheels must be a tuple of 4 brake fractions in [0, 1] (front_left, "
            'front_right, rear_left, rear_right; 0 rolling, 1 locked), got (0.0, 0.0, 0.0)',
        ),
        ({'wheels': (0.0, 0.0, 1.2, 0.0)}, 'wheels must be...got (0.0, 0.0, 1.2, 0.0)'),
        ({'wheels': (0.0, math.nan, 0.0, 0.0)}, 'wheels must be...got (0.0, nan, 0.0, 0.0)'),
        ({'wheels': ['locked'] * 4}, "vehicle 'car': wheels must be a tuple...got ['locked'"),
        (
            {'steer_rad': math.pi / 2},
            "vehicle 'car': steer_rad must be a finite number with |steer_rad| < pi/2, "
            'got 1.5707963',
        ),
        ({'steer_rad': math.nan}, "vehicle 'car': steer_rad must be...got nan"),
    ],
)
def test_a_chassis_value_that_is_not_physical_is_refused_naming_it(change, message):
    with pytest.raises(ValueError, match=_pattern(message)):
        car(**change)


def test_the_wheel_words_are_rolling_locked_and_an_abs_braked_slip():
    assert WHEEL_NAMES == ('front_left', 'front_right', 'rear_left', 'rear_right')
    assert WHEEL_STATES == {'rolling': 0.0, 'locked': 1.0, 'braked': BRAKED_SLIP_RATIO}
    assert 0.1 <= BRAKED_SLIP_RATIO <= 0.2  # near a tyre's peak longitudinal slip


@pytest.mark.parametrize(
    'value, fractions',
    [
        ('rolling', (0.0, 0.0, 0.0, 0.0)),
        ('locked', (1.0, 1.0, 1.0, 1.0)),
        ('braked', (0.15, 0.15, 0.15, 0.15)),
        (0.3, (0.3, 0.3, 0.3, 0.3)),
        (1, (1.0, 1.0, 1.0, 1.0)),
        (['locked', 'rolling', 'rolling', 'rolling'], (1.0, 0.0, 0.0, 0.0)),
        ([0, 'braked', 0.5, 'locked'], (0.0, 0.15, 0.5, 1.0)),
    ],
)
def test_wheel_values_give_one_brake_fraction_per_wheel(value, fractions):
    got = wheel_brake_fractions(value, "vehicle 'a': wheels")
    assert got == fractions and all(isinstance(f, float) for f in got)


@pytest.mark.parametrize(
    'value, message',
    [
        (
            'lockd',
            "vehicle 'a': wheels must be one of rolling, locked, braked or a brake fraction in "
            "[0, 1], or a list of 4 of them, got 'lockd'",
        ),
        (1.5, "vehicle 'a': wheels must be one of...got 1.5"),
        (-0.1, "vehicle 'a': wheels must be one of...got -0.1"),
        (True, "vehicle 'a': wheels must be one of...got True"),
        (None, "vehicle 'a': wheels must be one of...got None"),
        (
            ['locked', 'rolling', 'rolling'],
            "vehicle 'a': wheels must list 4 wheels (front_left, front_right, rear_left, "
            "rear_right), got 3: ['locked', 'rolling', 'rolling']",
        ),
        (
            ['locked', 'rolling', 'stuck', 'rolling'],
            "vehicle 'a': wheels[2] (rear_left) must be one of rolling, locked, braked or a "
            "brake fraction in [0, 1], got 'stuck'",
        ),
        ([0, 0, 0, 2], "vehicle 'a': wheels[3] (rear_right) must be one of...got 2"),
    ],
)
def test_a_bad_wheel_value_is_refused_naming_it_and_the_words(value, message):
    with pytest.raises(ValueError, match=_pattern(message)):
        wheel_brake_fractions(value, "vehicle 'a': wheels")
