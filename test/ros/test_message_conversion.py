"""Core values to messages and back: refilled messages equal fresh ones; properties round-trip."""

import math
import pathlib

from crash_analysis_msgs.msg import ImpactResult as ImpactResultMsg
from crash_analysis_msgs.msg import VehicleProperties as VehiclePropertiesMsg
from crash_analysis_msgs.msg import VehicleState
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from crash_analysis.bag.case_files import load_scenario
from crash_analysis.core.contact import ContactEvent, StateSample
from crash_analysis.core.impact import ImpactSettings
from crash_analysis.core.pipeline import solve_contact
from crash_analysis.core.vehicle import VehicleProperties
from crash_analysis.ros.conversion import (
    fill_state_msg,
    impact_msg_from_solved,
    properties_from_msg,
    properties_msg_from_properties,
)


REPO = pathlib.Path(__file__).resolve().parents[2]


def _solved(ids, speed, settings, feature, stamp_ns):
    states = (
        StateSample(ids[0], stamp_ns, (-2.3, 0.1), 0.0, (speed, 0.0), 0.2),
        StateSample(ids[1], stamp_ns, (2.3, -0.4), 3.1, (-0.5 * speed, 1.0), -0.4),
    )
    point = (0.0, -0.2)
    event = ContactEvent(
        kind='impact',
        vehicle_ids=ids,
        stamp_ns=stamp_ns,
        states=states,
        point_m=point,
        normal=(1.0, 0.0),
        feature=feature,
        lever_arms_m=tuple(
            (point[0] - s.position_m[0], point[1] - s.position_m[1]) for s in states
        ),
        episode=stamp_ns % 3,
        first_contact_point_m=(0.05, -0.2),
    )
    properties = {
        vid: VehicleProperties(
            vehicle_id=vid, mass_kg=m, yaw_inertia_kg_m2=j, length_m=4.6, width_m=1.8
        )
        for vid, m, j in zip(ids, (1500.0, 2100.0), (2500.0, 3900.0), strict=True)
    }
    return solve_contact(event, properties, settings)


def test_a_refilled_impact_message_equals_a_fresh_one():
    first = _solved(
        ('car', 'van'),
        15.0,
        ImpactSettings(model='brach', restitution=0.3, impulse_ratio_of_critical=0.8),
        'corner_of_1_on_side_of_2',
        7_000_000_123,
    )
    second = _solved(
        ('a', 'bus_7'),
        9.0,
        ImpactSettings(model='kudlich_slibar', restitution=0.1, friction=0.2),
        'side_on_side',
        12_500_000_000,
    )
    options = {
        'frame_id': 'map',
        'impact_index': 4,
        'solve_time_s': 2.5e-4,
        'fixed': (False, True),
    }
    reused = impact_msg_from_solved(first, **options)
    fresh_first = impact_msg_from_solved(first, **options)
    assert reused == fresh_first
    refilled = impact_msg_from_solved(
        second, **{**options, 'impact_index': 5, 'fixed': (True, False)}, into=reused
    )
    assert refilled is reused
    fresh = impact_msg_from_solved(
        second, **{**options, 'impact_index': 5, 'fixed': (True, False)}
    )
    assert fresh != fresh_first
    assert refilled == fresh


def test_a_refilled_state_message_equals_a_fresh_one():
    a = StateSample('car', 3_000_000_001, (1.0, 2.0), 0.5, (3.0, 4.0), 0.6)
    b = StateSample('bus_7', 9_999_999_999, (-1.0, 0.0), -3.0, (0.0, -4.0), -1.6)
    msg = fill_state_msg(VehicleState(), a, 'odom')
    assert fill_state_msg(msg, b, 'map') == fill_state_msg(VehicleState(), b, 'map')
    assert msg != fill_state_msg(VehicleState(), a, 'odom')


def _checked_copy(msg):
    """Copy msg field by field into a message whose setters check every value's type."""
    copy = type(msg)(check_fields=True)
    for field in msg.get_fields_and_field_types():
        value = getattr(msg, field)
        if hasattr(value, 'get_fields_and_field_types'):
            value = _checked_copy(value)
        setattr(copy, field, value)  # AssertionError on a value of the wrong type
    return copy


def test_messages_written_through_their_slots_pass_rosidl_and_rclpy_checks():
    solved = _solved(
        ('car', 'van'),
        15.0,
        ImpactSettings(model='brach', restitution=0.3, impulse_ratio_of_critical=0.8),
        'corner_of_1_on_side_of_2',
        7_000_000_123,
    )
    msg = impact_msg_from_solved(solved, frame_id='map', impact_index=4, solve_time_s=1e-4)
    assert _checked_copy(msg) == msg
    assert deserialize_message(serialize_message(msg), ImpactResultMsg) == msg
    state = fill_state_msg(VehicleState(), solved.event.states[0], 'map')
    assert _checked_copy(state) == state
    assert deserialize_message(serialize_message(state), VehicleState) == state
    assert (msg.vehicle_1.pre_impact.x, msg.header.stamp.sec) == (-2.3, 7)


CHASSIS = dict(
    wheelbase_m=2.675,
    cg_to_front_axle_m=1.124,
    track_m=1.54,
    cg_height_m=0.573,
    tyre_cornering_stiffness_n_per_rad=55_000.0,
    wheels=(1.0, 0.0, 0.15, 0.5),
    steer_rad=-0.12,
)


def _mazda(**changes):
    values = dict(
        vehicle_id='mazda',
        mass_kg=1750.0,
        yaw_inertia_kg_m2=2730.0,
        length_m=4.675,
        width_m=1.78,
        cg_to_front_m=2.05,
    )
    return VehicleProperties(**(values | changes))


def test_properties_with_a_chassis_round_trip_through_the_message():
    properties = _mazda(cg_to_left_m=0.89, **CHASSIS)  # no NaN: NaN != NaN
    msg = properties_msg_from_properties(properties)
    assert (msg.wheelbase, msg.cg_to_front_axle, msg.track, msg.cg_height) == (
        2.675,
        1.124,
        1.54,
        0.573,
    )
    assert msg.tyre_cornering_stiffness == 55_000.0 and msg.steer == -0.12
    assert list(msg.wheel_brake) == [1.0, 0.0, 0.15, 0.5]
    assert _checked_copy(msg) == msg  # the types rosidl requires (float64[4] a numpy array)
    wire = deserialize_message(serialize_message(msg), VehiclePropertiesMsg)
    assert wire == msg
    assert properties_from_msg(wire) == properties


def test_chassis_defaults_travel_as_nan_and_come_back_as_none():
    properties = _mazda()
    msg = properties_msg_from_properties(properties)
    for name in ('wheelbase', 'cg_to_front_axle', 'track', 'cg_height'):
        assert math.isnan(getattr(msg, name)), name
    assert math.isnan(msg.tyre_cornering_stiffness) and math.isnan(msg.cg_to_left)
    assert list(msg.wheel_brake) == [0.0] * 4 and msg.steer == 0.0
    wire = deserialize_message(serialize_message(msg), VehiclePropertiesMsg)
    assert properties_from_msg(wire) == properties


def test_a_message_that_leaves_the_chassis_unset_gets_the_models_defaults():
    # A publisher written before the chassis fields sets none of them: rosidl fills in 0,
    # which no field that must be > 0 can mean.
    msg = VehiclePropertiesMsg(
        vehicle_id='b', mass=1200.0, yaw_inertia=1800.0, length=4.0, width=1.7
    )
    msg.cg_to_front = msg.cg_to_left = math.nan
    properties = properties_from_msg(msg)
    assert properties.wheelbase_m is None and properties.cg_to_front_axle_m is None
    assert properties.track_m is None and properties.tyre_cornering_stiffness_n_per_rad is None
    assert properties.cg_height_m == 0.0  # a valid height: no load transfer
    assert properties.wheels == (0.0, 0.0, 0.0, 0.0) and properties.steer_rad == 0.0


@pytest.mark.parametrize(
    'field, value, message',
    [
        ('wheelbase', 5.0, "vehicle 'mazda': wheelbase_m must be .* got 5.0"),
        ('track', -1.0, "vehicle 'mazda': track_m must be .* got -1.0"),
        ('cg_height', -0.2, "vehicle 'mazda': cg_height_m must be .* got -0.2"),
        ('steer', math.nan, "vehicle 'mazda': steer_rad must be .* got nan"),
        ('wheel_brake', [0.0, 0.0, 2.0, 0.0], "vehicle 'mazda': wheels must be .* 2.0, 0.0\\)"),
        ('wheel_brake', [0.0, math.nan, 0.0, 0.0], "vehicle 'mazda': wheels must be .* nan"),
    ],
)
def test_a_bad_chassis_value_in_a_message_is_refused_naming_it(field, value, message):
    msg = properties_msg_from_properties(_mazda())
    setattr(msg, field, value)
    with pytest.raises(ValueError, match=message):
        properties_from_msg(msg)


def test_the_scenario_player_publishes_the_scenarios_chassis():
    # The player publishes properties_msg_from_properties of each scenario vehicle.
    scenario = load_scenario(REPO / 'scenarios' / 'paper_crash.yaml')
    for start in scenario.vehicles:
        msg = properties_msg_from_properties(start.properties)
        wire = deserialize_message(serialize_message(msg), VehiclePropertiesMsg)
        assert properties_from_msg(wire) == start.properties
        assert wire.wheelbase == start.properties.wheelbase_m
        assert wire.cg_height == start.properties.cg_height_m
