"""The interface package: every message and service round-trips through rclpy serialization."""

import math

from crash_analysis_msgs.msg import (
    ImpactResult,
    PlanarState,
    VehicleImpact,
    VehicleProperties,
    VehicleState,
)
from crash_analysis_msgs.srv import SolveImpact
import pytest
from rclpy.serialization import deserialize_message, serialize_message


def _state(vehicle_id: str, x: float) -> VehicleState:
    state = VehicleState(
        vehicle_id=vehicle_id, x=x, y=-2.5, yaw=0.3, vx=14.9, vy=-1.3, yaw_rate=0.38
    )
    state.header.frame_id = 'map'
    state.header.stamp.sec, state.header.stamp.nanosec = 12, 345_678_901
    return state


def _impact() -> ImpactResult:
    msg = ImpactResult(
        impact_index=3,
        episode=1,
        model='brach',
        convention='world',
        regime='brach',
        restitution=0.1,
        friction=0.3,
        impulse_ratio=0.42,
        critical_impulse_ratio=0.5,
        contact_feature='corner_of_1_on_side_of_2',
        normal_impulse=1.5e4,
        tangential_impulse=-2e3,
        energy_dissipated=3.1e5,
        warnings=['slip reversal: |mu| > |mu0|', 'second'],
    )
    msg.header.frame_id = 'map'
    msg.contact_normal.x, msg.contact_normal.y = math.cos(0.3), math.sin(0.3)
    msg.vehicle_1 = VehicleImpact(
        vehicle_id='audi',
        pre_impact=PlanarState(x=1.0, y=-2.5, yaw=0.3, vx=14.9, vy=-1.3, yaw_rate=0.38),
        post_impact=PlanarState(x=1.0, y=-2.5, yaw=0.3, vx=9.1, vy=2.2, yaw_rate=-0.9),
        pdof=-12.5,
        pdof_clock=12,
        ees=7.5,
        fixed=False,
    )
    msg.vehicle_2 = VehicleImpact(vehicle_id='wall', fixed=True, pdof=math.nan)
    return msg


@pytest.mark.parametrize(
    'message',
    [
        _state('audi', 3.25),
        VehicleProperties(
            vehicle_id='mazda',
            mass=1750.0,
            yaw_inertia=2730.0,
            length=4.675,
            width=1.78,
            cg_to_front=2.05,
            cg_to_left=math.nan,
            wheelbase=2.675,
            cg_to_front_axle=1.124,
            track=1.54,
            cg_height=0.573,
            tyre_cornering_stiffness=math.nan,
            wheel_brake=[1.0, 0.0, 0.15, math.nan],
            steer=-0.1,
        ),
        _impact(),
        SolveImpact.Request(
            vehicle_1=_state('a', 0.0),
            vehicle_2=_state('b', 4.0),
            fixed_2=True,
            model='smooth',
            restitution=math.nan,
        ),
        SolveImpact.Response(
            success=False, message='restitution must be in [0, 1], got 1.7', result=_impact()
        ),
    ],
    ids=[
        'VehicleState',
        'VehicleProperties',
        'ImpactResult',
        'SolveImpact.Request',
        'SolveImpact.Response',
    ],
)
def test_message_round_trips_through_serialization(message):
    back = deserialize_message(serialize_message(message), type(message))
    assert type(back) is type(message)
    # NaN != NaN, so compare field by field, NaN matching NaN (CDR padding bytes are not
    # initialised, so the serialized forms of equal messages may differ).
    assert _fields(back) == _fields(message)
    if NAN not in _fields(message):
        assert back == message


NAN = object()  # stands for any NaN in _fields, so that NaN fields compare equal


def _fields(message):
    out = []
    for name in message.get_fields_and_field_types():
        value = getattr(message, name)
        if hasattr(value, 'get_fields_and_field_types'):
            out += _fields(value)
        elif hasattr(value, 'tolist'):  # a fixed array (numpy)
            out.append(tuple(NAN if math.isnan(v) else v for v in value.tolist()))
        elif isinstance(value, float) and math.isnan(value):
            out.append(NAN)
        else:
            out.append(value)
    return out


def test_units_are_written_beside_every_numeric_field():
    import pathlib

    msg_dir = pathlib.Path(__file__).resolve().parents[2] / 'msg_defs' / 'msg'
    for path in sorted(msg_dir.glob('*.msg')):
        for line in path.read_text().splitlines():
            field = line.split('#')[0].split()
            if len(field) == 2 and field[0] in ('float64', 'float32'):
                assert '#' in line, f'{path.name}: {line!r} has no unit comment'
