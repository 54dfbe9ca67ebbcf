"""Vehicle motion after an impact: the tyre run-out (default) and the simple Coulomb slide.

- :mod:`.chassis`: what the tyre model needs of a vehicle, with cited passenger-car defaults;
- :mod:`.dynamics`: the planar four-wheel vehicle on brush tyres (state derivative, batched);
- :mod:`.integrate`: Dormand-Prince 5(4) over N vehicles, each with its own step, to rest;
- :mod:`.tyre_runout`: one vehicle's run-out with dense output (the player, `resolve`);
- :mod:`.marks`: the wheels' paths and the tyre marks where they slide;
- :mod:`.simple`: the first round's model (point on Coulomb friction, linear yaw decay).
"""

from crash_analysis.core.contact import StateSample
from crash_analysis.core.runout.chassis import (
    Chassis,
    chassis_from_properties,
    ChassisArrays,
    Road,
    STANDARD_GRAVITY_MPS2,
    WHEELS,
)
from crash_analysis.core.runout.integrate import (
    integrate_runouts,
    REST_SPEED_MPS,
    REST_YAW_RATE_RAD_S,
    RunOutResult,
    start_states,
    Trajectory,
)
from crash_analysis.core.runout.marks import wheel_marks, WheelMarks
from crash_analysis.core.runout.simple import free_motion, RunOut
from crash_analysis.core.runout.simple import runout_for as simple_runout_for
from crash_analysis.core.runout.tyre_runout import DEFAULT_MAX_TIME_S, TyreRunOut
from crash_analysis.core.vehicle import VehicleProperties


RUNOUT_MODELS = ('tyres', 'simple')

__all__ = [
    'Chassis',
    'chassis_from_properties',
    'ChassisArrays',
    'DEFAULT_MAX_TIME_S',
    'free_motion',
    'integrate_runouts',
    'REST_SPEED_MPS',
    'REST_YAW_RATE_RAD_S',
    'Road',
    'RunOut',
    'runout_for',
    'RUNOUT_MODELS',
    'RunOutResult',
    'STANDARD_GRAVITY_MPS2',
    'start_states',
    'Trajectory',
    'TyreRunOut',
    'wheel_marks',
    'WheelMarks',
    'WHEELS',
]


def runout_for(
    start: StateSample,
    properties: VehicleProperties,
    *,
    friction: float = 0.8,
    model: str = 'tyres',
    rolling_resistance: float | None = None,
    max_time_s: float = DEFAULT_MAX_TIME_S,
) -> RunOut | TyreRunOut:
    """Return the run-out of a vehicle from its post-impact state by the model named.

    'tyres' moves it on its four tyres (road friction and rolling resistance); 'simple' slides
    its CG on Coulomb friction with a linear yaw decay (rolling resistance unused).
    """
    if model == 'simple':
        return simple_runout_for(start, properties, friction=friction)
    if model != 'tyres':
        raise ValueError(f'run-out model must be one of {", ".join(RUNOUT_MODELS)}, got {model!r}')
    road = Road(friction) if rolling_resistance is None else Road(friction, rolling_resistance)
    return TyreRunOut.of(start, chassis_from_properties(properties, road), max_time_s=max_time_s)
