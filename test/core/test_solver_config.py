"""The solver's parameters: declared once, mirrored by config/solver.yaml, validated."""

import array
import math
import pathlib

import pytest
import yaml

from crash_analysis.core.parameters import (
    impact_settings_from,
    NODE_PARAMETERS,
    VEHICLE_PARAMETERS,
    vehicle_properties_from,
)


REPO = pathlib.Path(__file__).resolve().parents[2]
SHIPPED = yaml.safe_load((REPO / 'config' / 'solver.yaml').read_text())['/**']['ros__parameters']


def test_shipped_yaml_mirrors_every_declared_parameter():
    declared = {spec.name for spec in NODE_PARAMETERS} | {
        'use_sim_time',
        'vehicles',
        'qos_overrides',
    }
    assert set(SHIPPED) == declared
    for vehicle_id in SHIPPED['vehicle_ids']:
        assert set(SHIPPED['vehicles'][vehicle_id]) == {s.name for s in VEHICLE_PARAMETERS}


@pytest.mark.parametrize(
    'spec', [s for s in NODE_PARAMETERS if s.name != 'vehicle_ids'], ids=lambda s: s.name
)
def test_shipped_yaml_holds_the_declared_defaults(spec):
    value = SHIPPED[spec.name]
    if isinstance(spec.default, float):
        assert float(value) == pytest.approx(spec.default)
    else:
        assert value == spec.default
    spec.check(value)


def test_every_parameter_description_carries_a_unit_or_the_choices():
    for spec in NODE_PARAMETERS + VEHICLE_PARAMETERS:
        assert spec.description
        if isinstance(spec.default, float):
            assert '(' in spec.description, spec.name  # unit in parentheses


@pytest.mark.parametrize(
    'name, value, message',
    [
        ('restitution', 1.7, 'parameter restitution must be <= 1.0, got 1.7'),
        ('friction', -0.1, 'parameter friction must be >= 0.0, got -0.1'),
        ('model', 'plasticine', 'parameter model must be one of smooth, kudlich_slibar, brach'),
        ('restitution', 'high', "parameter restitution must be a number, got 'high'"),
        ('vehicle_ids', ['a', 'a'], 'unique non-empty names'),
    ],
)
def test_invalid_values_are_refused_naming_the_parameter(name, value, message):
    spec = next(s for s in NODE_PARAMETERS if s.name == name)
    with pytest.raises(ValueError, match=message):
        spec.check(value)


def test_shipped_settings_and_vehicles_build():
    settings = impact_settings_from(SHIPPED)
    assert settings.model == 'kudlich_slibar' and settings.restitution == 0.1
    audi = vehicle_properties_from('audi', SHIPPED['vehicles']['audi'])
    assert audi.mass_kg == 2300.0 and audi.cg_to_left_m is None


def test_unknown_properties_stay_unknown_and_a_barrier_needs_only_a_footprint():
    unknown = {s.name: s.default for s in VEHICLE_PARAMETERS}
    assert vehicle_properties_from('x', unknown) is None
    barrier = unknown | {'fixed': True, 'length': 1.0, 'width': 10.0}
    wall = vehicle_properties_from('wall', barrier)
    assert wall.fixed and math.isinf(wall.mass_kg)


def _vehicle_spec(name):
    return next(s for s in VEHICLE_PARAMETERS if s.name == name)


def test_shipped_chassis_parameters_build_the_paper_cars_chassis():
    audi = vehicle_properties_from('audi', SHIPPED['vehicles']['audi'])
    assert (audi.wheelbase_m, audi.cg_to_front_axle_m, audi.track_m) == (2.944, 1.384, 1.629)
    assert audi.cg_height_m == 0.558
    assert audi.tyre_cornering_stiffness_n_per_rad is None  # .nan: the model's default
    assert audi.wheels == (0.0, 0.0, 0.0, 0.0) and audi.steer_rad == 0.0


def test_chassis_parameters_at_their_defaults_are_the_models_defaults():
    values = {s.name: s.default for s in VEHICLE_PARAMETERS} | {
        'mass': 1500.0,
        'yaw_inertia': 2500.0,
        'length': 4.5,
        'width': 1.8,
    }
    car = vehicle_properties_from('car', values)
    assert (car.wheelbase_m, car.cg_to_front_axle_m, car.track_m, car.cg_height_m) == (
        None,
        None,
        None,
        None,
    )
    assert car.tyre_cornering_stiffness_n_per_rad is None
    assert car.wheels == (0.0, 0.0, 0.0, 0.0) and car.steer_rad == 0.0
    braked = vehicle_properties_from(
        'car', values | {'wheel_brake': [1.0, 1.0, 0.15, 0.15], 'steer': 0.2, 'cg_height': 0.0}
    )
    assert braked.wheels == (1.0, 1.0, 0.15, 0.15) and braked.steer_rad == 0.2
    assert braked.cg_height_m == 0.0  # 0 is no load transfer, NaN the default
    with pytest.raises(ValueError, match="vehicle 'car': track_m must be .* got 2.5"):
        vehicle_properties_from('car', values | {'track': 2.5})


def test_wheel_brake_is_a_double_array_of_four_fractions():
    spec = _vehicle_spec('wheel_brake')
    assert spec.is_number_array and spec.default == [0.0, 0.0, 0.0, 0.0]
    spec.check([0.0, 1.0, 0.15, 0.5])
    # A parameters file may write integers; rclpy gives arrays as array.array.
    assert spec.value_of([0, 0, 1, 1]) == [0.0, 0.0, 1.0, 1.0]
    assert spec.value_of(array.array('d', [0.5] * 4)) == [0.5] * 4
    assert spec.value_of([True, 0, 0, 0]) == [True, 0, 0, 0]  # not numbers: left to check


@pytest.mark.parametrize(
    'value, message',
    [
        ([0.0, 0.0, 0.0], 'parameter wheel_brake must be a list of 4 finite numbers, got'),
        ([0.0, 0.0, 1.5, 0.0], r'parameter wheel_brake\[2\] must be in \[0, 1\], got 1.5'),
        ([0.0, -0.1, 0.0, 0.0], r'parameter wheel_brake\[1\] must be in \[0, 1\], got -0.1'),
        ([0.0, math.nan, 0.0, 0.0], 'parameter wheel_brake must be a list of 4 finite numbers'),
        (['locked'] * 4, 'parameter wheel_brake must be a list of 4 finite numbers'),
        ([True, 0.0, 0.0, 0.0], 'parameter wheel_brake must be a list of 4 finite numbers'),
        (0.5, 'parameter wheel_brake must be a list of 4 finite numbers, got 0.5'),
    ],
)
def test_a_bad_wheel_brake_is_refused_naming_it(value, message):
    spec = _vehicle_spec('wheel_brake')
    with pytest.raises(ValueError, match=message):
        spec.check(spec.value_of(value))


@pytest.mark.parametrize(
    'name, value, message',
    [
        ('wheelbase', 0.0, 'parameter wheelbase must be >= 1e-06, got 0.0'),
        ('track', -1.0, 'parameter track must be >= 1e-06, got -1.0'),
        ('cg_height', -0.1, 'parameter cg_height must be >= 0.0, got -0.1'),
        ('tyre_cornering_stiffness', math.inf, 'must be finite, got inf'),
        ('steer', 2.0, 'parameter steer must be <= 1.5707963'),
        ('steer', math.nan, 'parameter steer must be finite, got nan'),  # 0 default: NaN refused
    ],
)
def test_bad_chassis_parameters_are_refused_naming_them(name, value, message):
    with pytest.raises(ValueError, match=message):
        _vehicle_spec(name).check(value)
