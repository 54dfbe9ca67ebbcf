"""What the tyre run-out needs of a vehicle, with the defaults for a passenger car.

A :class:`Chassis` holds one vehicle's run-out properties in SI units, every default resolved;
:class:`ChassisArrays` holds N of them column-wise for the batch integrator. Where a user gives
no value, the defaults are (each an estimate for a generic passenger car, not a measurement):

- wheelbase: 0.58 of the footprint's length, the ratio of the paper's two cars (Audi A8 D3:
  2.944 m of 5.051 m; Mazda 6 GG: 2.675 m of 4.675 m; manufacturers' data);
- axle positions: the wheelbase centred in the footprint (equal overhangs), so the CG's offset
  from the footprint's centre moves it between the axles;
- track: 0.86 of the width (the paper's cars: 1.629 / 1.894 and 1.540 / 1.780);
- CG height: 0.55 m, inside the 0.5-0.6 m range measured for passenger cars by Heydinger et
  al., "Measured vehicle inertial parameters - NHTSA's data through November 1998", SAE
  1999-01-1336;
- cornering stiffness per tyre: 0.17 of the tyre's static load per degree of slip angle
  (9.74 per rad), a passenger-car tyre's "cornering coefficient" (Gillespie, Fundamentals of
  Vehicle Dynamics, SAE R-114, 1992, ch. 10: about 0.1-0.2 per degree);
- road (:class:`Road`): friction 0.8 (dry asphalt, the paper's) and a rolling-resistance
  coefficient of 0.015 (Gillespie 1992, ch. 4: 0.01-0.015 for car tyres on hard roads).
"""

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
import math

import numpy as np

from crash_analysis.core.vehicle import VehicleProperties


STANDARD_GRAVITY_MPS2 = 9.80665
WHEELBASE_PER_LENGTH = 0.58
TRACK_PER_WIDTH = 0.86
DEFAULT_CG_HEIGHT_M = 0.55
CORNERING_COEFFICIENT_PER_RAD = 0.17 * 180.0 / math.pi
DEFAULT_ROAD_FRICTION = 0.8
DEFAULT_ROLLING_RESISTANCE = 0.015
WHEELS = ('front_left', 'front_right', 'rear_left', 'rear_right')


@dataclass(frozen=True)
class Road:
    """The road under the run-out: tyre-road friction and the tyres' rolling resistance."""

    friction: float = DEFAULT_ROAD_FRICTION
    rolling_resistance: float = DEFAULT_ROLLING_RESISTANCE

    def __post_init__(self) -> None:
        if not (math.isfinite(self.friction) and self.friction > 0.0):
            raise ValueError(f'road friction must be a finite number > 0, got {self.friction!r}')
        if not (math.isfinite(self.rolling_resistance) and self.rolling_resistance >= 0.0):
            raise ValueError(
                'road rolling_resistance must be a finite number >= 0, '
                f'got {self.rolling_resistance!r}'
            )


@dataclass(frozen=True, kw_only=True)
class Chassis:
    """One vehicle on four wheels, every value resolved (SI, body frame x forward, y left).

    ``brake`` holds each wheel's (front left, front right, rear left, rear right) longitudinal
    slip ratio after the impact: 0 rolls freely, 1 is locked, a fraction between is a braked
    wheel turning at (1 - fraction) of its free-rolling speed. ``steer_rad`` steers both front
    wheels. ``cg_height_m`` 0 turns load transfer off.
    """

    vehicle_id: str
    mass_kg: float
    yaw_inertia_kg_m2: float
    cg_to_front_axle_m: float
    cg_to_rear_axle_m: float
    track_m: float
    cg_height_m: float
    cornering_stiffness_n_per_rad: float
    brake: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    steer_rad: float = 0.0
    road: Road = field(default_factory=Road)

    def __post_init__(self) -> None:
        name = self.vehicle_id
        for key in (
            'mass_kg',
            'yaw_inertia_kg_m2',
            'cg_to_front_axle_m',
            'cg_to_rear_axle_m',
            'track_m',
            'cornering_stiffness_n_per_rad',
        ):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(
                    f'vehicle {name!r}: {key} must be a finite number > 0, got {value!r}'
                )
        if not (math.isfinite(self.cg_height_m) and self.cg_height_m >= 0.0):
            raise ValueError(
                f'vehicle {name!r}: cg_height_m must be a finite number >= 0, '
                f'got {self.cg_height_m!r}'
            )
        if len(self.brake) != 4 or not all(0.0 <= b <= 1.0 for b in self.brake):
            raise ValueError(
                f'vehicle {name!r}: brake must be four fractions in [0, 1] '
                f'({", ".join(WHEELS)}), got {self.brake!r}'
            )
        if not (math.isfinite(self.steer_rad) and abs(self.steer_rad) < math.pi / 2):
            raise ValueError(
                f'vehicle {name!r}: steer_rad must be finite with |steer| < pi/2, '
                f'got {self.steer_rad!r}'
            )

    @property
    def wheelbase_m(self) -> float:
        """Return the distance between the axles."""
        return self.cg_to_front_axle_m + self.cg_to_rear_axle_m

    @property
    def static_axle_loads_n(self) -> tuple[float, float]:
        """Return the front and rear axle loads at rest on a level road."""
        weight = self.mass_kg * STANDARD_GRAVITY_MPS2
        return (
            weight * self.cg_to_rear_axle_m / self.wheelbase_m,
            weight * self.cg_to_front_axle_m / self.wheelbase_m,
        )

    @property
    def understeer_gradient_s2_per_m(self) -> float:
        """Return the linear bicycle model's understeer gradient K = (m/L)(b/C_f - a/C_r).

        C_f and C_r are the axles' cornering stiffnesses (two tyres each); with K in s^2/m
        (rad per m/s^2 of lateral acceleration, times m) the steady yaw rate at a small steer
        delta is r = v*delta / (L + K*v^2).
        """
        axle = 2.0 * self.cornering_stiffness_n_per_rad
        return (self.mass_kg / self.wheelbase_m) * (
            self.cg_to_rear_axle_m / axle - self.cg_to_front_axle_m / axle
        )

    @property
    def wheel_positions_m(self) -> np.ndarray:
        """Return the four contact patches' positions in the body frame, shape (4, 2)."""
        a, b, half = self.cg_to_front_axle_m, self.cg_to_rear_axle_m, self.track_m / 2.0
        return np.array([[a, half], [a, -half], [-b, half], [-b, -half]])


def chassis_from_properties(properties: VehicleProperties, road: Road | None = None) -> Chassis:
    """Return the run-out chassis of a vehicle, its missing values replaced by the defaults."""
    length = properties.length_m
    wheelbase = _given(properties, 'wheelbase_m') or WHEELBASE_PER_LENGTH * length
    cg_to_front = properties.cg_to_front_m if properties.cg_to_front_m is not None else length / 2
    front_axle = _given(properties, 'cg_to_front_axle_m')
    if front_axle is None:
        front_overhang = (length - wheelbase) / 2.0
        front_axle = cg_to_front - front_overhang
    if not 0.0 < front_axle < wheelbase:
        raise ValueError(
            f'vehicle {properties.vehicle_id!r}: the CG must lie between the axles: '
            f'cg_to_front_axle_m {front_axle!r} is not in (0, wheelbase_m {wheelbase!r})'
        )
    track = _given(properties, 'track_m') or TRACK_PER_WIDTH * properties.width_m
    cg_height = _given(properties, 'cg_height_m')
    chassis_road = road or Road()
    stiffness = _given(properties, 'tyre_cornering_stiffness_n_per_rad')
    if stiffness is None:
        weight = properties.mass_kg * STANDARD_GRAVITY_MPS2
        stiffness = CORNERING_COEFFICIENT_PER_RAD * weight / 4.0
    return Chassis(
        vehicle_id=properties.vehicle_id,
        mass_kg=properties.mass_kg,
        yaw_inertia_kg_m2=properties.yaw_inertia_kg_m2,
        cg_to_front_axle_m=front_axle,
        cg_to_rear_axle_m=wheelbase - front_axle,
        track_m=track,
        cg_height_m=DEFAULT_CG_HEIGHT_M if cg_height is None else cg_height,
        cornering_stiffness_n_per_rad=stiffness,
        brake=properties.wheels,
        steer_rad=properties.steer_rad,
        road=chassis_road,
    )


def _given(properties: VehicleProperties, name: str) -> float | None:
    value = getattr(properties, name)
    return None if value is None else float(value)


@dataclass(frozen=True)
class ChassisArrays:
    """N chassis column-wise: what the batch integrator reads, every array of length N."""

    mass_kg: np.ndarray
    yaw_inertia_kg_m2: np.ndarray
    cg_to_front_axle_m: np.ndarray
    cg_to_rear_axle_m: np.ndarray
    track_m: np.ndarray
    cg_height_m: np.ndarray
    cornering_stiffness_n_per_rad: np.ndarray
    brake: np.ndarray  # (N, 4)
    steer_rad: np.ndarray
    friction: np.ndarray
    rolling_resistance: np.ndarray

    def __post_init__(self) -> None:
        n = self.mass_kg.shape[0]
        for item in fields(self):
            value = getattr(self, item.name)
            shape = (n, 4) if item.name == 'brake' else (n,)
            if value.shape != shape:
                raise ValueError(f'chassis {item.name} must have shape {shape}, got {value.shape}')
            if not np.all(np.isfinite(value)):
                raise ValueError(f'chassis {item.name} holds a value that is not finite')

    def __len__(self) -> int:
        return int(self.mass_kg.shape[0])

    @classmethod
    def of(cls, chassis: Sequence[Chassis]) -> 'ChassisArrays':
        """Return the columns of a sequence of chassis."""

        def column(name: str) -> np.ndarray:
            return np.array([getattr(c, name) for c in chassis], dtype=float)

        return cls(
            mass_kg=column('mass_kg'),
            yaw_inertia_kg_m2=column('yaw_inertia_kg_m2'),
            cg_to_front_axle_m=column('cg_to_front_axle_m'),
            cg_to_rear_axle_m=column('cg_to_rear_axle_m'),
            track_m=column('track_m'),
            cg_height_m=column('cg_height_m'),
            cornering_stiffness_n_per_rad=column('cornering_stiffness_n_per_rad'),
            brake=np.array([c.brake for c in chassis], dtype=float).reshape(len(chassis), 4),
            steer_rad=column('steer_rad'),
            friction=np.array([c.road.friction for c in chassis], dtype=float),
            rolling_resistance=np.array([c.road.rolling_resistance for c in chassis], dtype=float),
        )

    def take(self, index: np.ndarray) -> 'ChassisArrays':
        """Return the chassis at `index` (an integer or boolean index array)."""
        return ChassisArrays(**{f.name: getattr(self, f.name)[index] for f in fields(self)})
