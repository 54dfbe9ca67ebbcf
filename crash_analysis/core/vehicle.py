"""Vehicle properties: what the solver must know of a vehicle besides its state."""

from dataclasses import dataclass
import math
from typing import Any, NoReturn

from crash_analysis.core.contact import Footprint, StateSample
from crash_analysis.core.impact import BodyState


WHEEL_NAMES = ('front_left', 'front_right', 'rear_left', 'rear_right')
# An ABS holds a braked wheel near the tyre's peak longitudinal slip, about 0.1-0.2.
BRAKED_SLIP_RATIO = 0.15
WHEEL_STATES = {'rolling': 0.0, 'locked': 1.0, 'braked': BRAKED_SLIP_RATIO}


@dataclass(frozen=True, kw_only=True)
class VehicleProperties:
    """Mass, yaw inertia, footprint and chassis of one vehicle (SI; offsets in the body frame).

    ``cg_to_front_m`` / ``cg_to_left_m``: ``None`` centres the CG along that axis, as in
    :class:`~crash_analysis.core.contact.footprint.Footprint` (NaN only in ROS messages and
    parameters, converted at that boundary; refused here).

    The chassis fields are for the tyre run-out; ``None`` leaves a value to that model's
    passenger-car default. ``cg_to_front_axle_m`` is the CG's distance behind the front axle
    along body x; ``cg_height_m`` 0 means no load transfer; the cornering stiffness is per
    tyre. ``wheels``: each wheel's brake fraction after the impact, in ``WHEEL_NAMES`` order
    (front left, front right, rear left, rear right), in [0, 1]: 0 rolls freely, 1 is locked,
    a fraction between is braked, the wheel turning at (1 - fraction) of its free-rolling
    speed (the fraction is the longitudinal slip ratio). ``steer_rad``: the front wheels'
    steer angle after the impact, counter-clockwise positive, |steer| < pi/2.
    """

    vehicle_id: str
    mass_kg: float
    yaw_inertia_kg_m2: float
    length_m: float
    width_m: float
    cg_to_front_m: float | None = None
    cg_to_left_m: float | None = None
    fixed: bool = False
    wheelbase_m: float | None = None
    cg_to_front_axle_m: float | None = None
    track_m: float | None = None
    cg_height_m: float | None = None
    tyre_cornering_stiffness_n_per_rad: float | None = None
    wheels: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    steer_rad: float = 0.0

    def __post_init__(self) -> None:
        check_vehicle_properties(self)

    @property
    def footprint(self) -> Footprint:
        """Return the footprint rectangle used by the contact detector."""
        return Footprint(
            length_m=self.length_m,
            width_m=self.width_m,
            cg_to_front_m=self.cg_to_front_m,
            cg_to_left_m=self.cg_to_left_m,
        )


def check_vehicle_properties(properties: VehicleProperties) -> None:
    """Raise ValueError naming the vehicle and the field when a property is not physical."""
    name = properties.vehicle_id
    if not name:
        raise ValueError('vehicle_id must not be empty')
    positive = {'length_m': properties.length_m, 'width_m': properties.width_m}
    if not properties.fixed:  # a barrier's mass and inertia are infinite, not numbers
        positive |= {
            'mass_kg': properties.mass_kg,
            'yaw_inertia_kg_m2': properties.yaw_inertia_kg_m2,
        }
    for field, value in positive.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
            raise ValueError(
                f'vehicle {name!r}: {field} must be a finite number > 0, got {value!r}'
            )
    offsets = {
        'cg_to_front_m': (properties.cg_to_front_m, properties.length_m),
        'cg_to_left_m': (properties.cg_to_left_m, properties.width_m),
    }
    for field, (offset, extent) in offsets.items():
        if offset is None:
            continue
        if not (math.isfinite(offset) and 0.0 <= offset <= extent):
            raise ValueError(
                f'vehicle {name!r}: {field} must be in [0, {extent}] (inside the footprint) '
                f'or None (centred), got {offset!r}'
            )
    _check_chassis(properties)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_chassis(properties: VehicleProperties) -> None:
    name = properties.vehicle_id

    def refuse(field: str, bound: str) -> NoReturn:
        raise ValueError(
            f'vehicle {name!r}: {field} must be a finite number {bound}, or None (the '
            f"run-out model's default), got {getattr(properties, field)!r}"
        )

    wheelbase = properties.wheelbase_m
    if wheelbase is not None and not (
        _is_number(wheelbase) and 0.0 < wheelbase <= properties.length_m
    ):
        refuse('wheelbase_m', f'in (0, length_m = {properties.length_m}]')
    front_axle = properties.cg_to_front_axle_m
    if front_axle is not None:
        if wheelbase is None and not (_is_number(front_axle) and front_axle > 0.0):
            refuse('cg_to_front_axle_m', '> 0')
        if wheelbase is not None and not (_is_number(front_axle) and 0.0 < front_axle < wheelbase):
            refuse(
                'cg_to_front_axle_m',
                f'in (0, wheelbase_m = {wheelbase}) (the CG between the axles)',
            )
        front, rear, _, _ = properties.footprint.extents_m  # rear: the negative body-x extent
        if front_axle > front:
            refuse(
                'cg_to_front_axle_m',
                f'<= {front} (the CG to the front bumper: the axle inside the footprint)',
            )
        if wheelbase is not None and wheelbase - front_axle > -rear:
            raise ValueError(
                f'vehicle {name!r}: the rear axle must lie inside the footprint: wheelbase_m - '
                f'cg_to_front_axle_m = {wheelbase - front_axle:g} m (CG to rear axle) exceeds '
                f'the CG to rear bumper, {-rear:g} m'
            )
    track = properties.track_m
    if track is not None and not (_is_number(track) and 0.0 < track <= properties.width_m):
        refuse('track_m', f'in (0, width_m = {properties.width_m}]')
    height = properties.cg_height_m
    if height is not None and not (_is_number(height) and height >= 0.0):
        refuse('cg_height_m', '>= 0 (0: no load transfer)')
    stiffness = properties.tyre_cornering_stiffness_n_per_rad
    if stiffness is not None and not (_is_number(stiffness) and stiffness > 0.0):
        refuse('tyre_cornering_stiffness_n_per_rad', '> 0 (per tyre)')
    wheels = properties.wheels
    if not (
        isinstance(wheels, tuple)
        and len(wheels) == len(WHEEL_NAMES)
        and all(_is_number(w) and 0.0 <= w <= 1.0 for w in wheels)
    ):
        raise ValueError(
            f'vehicle {name!r}: wheels must be a tuple of {len(WHEEL_NAMES)} brake fractions '
            f'in [0, 1] ({", ".join(WHEEL_NAMES)}; 0 rolling, 1 locked), got {wheels!r}'
        )
    steer = properties.steer_rad
    if not (_is_number(steer) and abs(steer) < math.pi / 2):
        raise ValueError(
            f'vehicle {name!r}: steer_rad must be a finite number with |steer_rad| < pi/2, '
            f'got {steer!r}'
        )


def wheel_brake_fractions(value: Any, where: str) -> tuple[float, float, float, float]:
    """Return the brake fraction of each wheel (FL, FR, RL, RR) of a scenario's wheels value.

    ``value``: one of the words of ``WHEEL_STATES`` or a number in [0, 1] (all four wheels),
    or a list of four items, each a word or a number in [0, 1]. ``where`` names the value in
    the ValueError raised for anything else (e.g. ``vehicle 'audi': wheels``).
    """
    if isinstance(value, (list, tuple)):
        if len(value) != len(WHEEL_NAMES):
            raise ValueError(
                f'{where} must list {len(WHEEL_NAMES)} wheels ({", ".join(WHEEL_NAMES)}), '
                f'got {len(value)}: {value!r}'
            )
        fractions = [
            _wheel_fraction(item, f'{where}[{index}] ({WHEEL_NAMES[index]})')
            for index, item in enumerate(value)
        ]
        return (fractions[0], fractions[1], fractions[2], fractions[3])
    fraction = _wheel_fraction(value, where, also=f', or a list of {len(WHEEL_NAMES)} of them')
    return (fraction, fraction, fraction, fraction)


def _wheel_fraction(value: Any, where: str, also: str = '') -> float:
    if isinstance(value, str) and value in WHEEL_STATES:
        return WHEEL_STATES[value]
    if _is_number(value) and 0.0 <= value <= 1.0:
        return float(value)
    words = ', '.join(WHEEL_STATES)
    raise ValueError(
        f'{where} must be one of {words} or a brake fraction in [0, 1]{also}, got {value!r}'
    )


def body_state_from_sample(sample: StateSample, properties: VehicleProperties) -> BodyState:
    """Return the rigid-body state of the mechanics core for a sampled vehicle state."""
    # The core ignores a barrier's mass and inertia; it still wants numbers in the fields.
    return BodyState(
        id=properties.vehicle_id,
        mass_kg=1.0 if properties.fixed else properties.mass_kg,
        yaw_inertia_kg_m2=1.0 if properties.fixed else properties.yaw_inertia_kg_m2,
        position_m=sample.position_m,
        velocity_mps=sample.velocity_mps,
        yaw_rate_rad_s=sample.yaw_rate_rad_s,
        yaw_rad=sample.yaw_rad,
        fixed=properties.fixed,
    )
