"""From a detected contact to a solved impact: the contact detector feeding the impact model."""

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import cast, Protocol, TypedDict, Unpack

from crash_analysis.core.contact import ContactDetector, ContactEvent, StateSample
from crash_analysis.core.impact import (
    ContactPlane,
    ImpactResult,
    ImpactSettings,
    solve_impact,
)
from crash_analysis.core.vehicle import body_state_from_sample, VehicleProperties


@dataclass(frozen=True)
class SolvedImpact:
    """One contact episode with the impact solved for it."""

    event: ContactEvent
    settings: ImpactSettings
    result: ImpactResult

    def post_impact_states(self) -> tuple[StateSample, StateSample]:
        """Return both vehicles' states right after the impulse (same pose, new velocities)."""
        return self._post_impact_states

    @cached_property
    def _post_impact_states(self) -> tuple[StateSample, StateSample]:
        # Built field by field: dataclasses.replace() introspects the fields on every call, a
        # cost on the solver's latency path.
        states = []
        for before, outcome in zip(self.event.states, self.result.vehicles, strict=True):
            velocity = outcome.velocity_mps
            states.append(
                StateSample(
                    before.vehicle_id,
                    before.stamp_ns,
                    before.position_m,
                    before.yaw_rad,
                    (velocity[0], velocity[1]),
                    outcome.yaw_rate_rad_s,
                )
            )
        return states[0], states[1]


_SWAPPED_FEATURES = {
    'corner_of_1_on_side_of_2': 'corner_of_2_on_side_of_1',
    'corner_of_2_on_side_of_1': 'corner_of_1_on_side_of_2',
}


def swapped(event: ContactEvent) -> ContactEvent:
    """Return the same contact with vehicles 1 and 2 exchanged (normal reversed)."""
    return replace(
        event,
        vehicle_ids=(event.vehicle_ids[1], event.vehicle_ids[0]),
        states=(event.states[1], event.states[0]),
        normal=(-event.normal[0], -event.normal[1]),
        feature=_SWAPPED_FEATURES.get(event.feature, event.feature),
        lever_arms_m=(event.lever_arms_m[1], event.lever_arms_m[0]),
    )


def solve_contact(
    event: ContactEvent,
    properties: Mapping[str, VehicleProperties],
    settings: ImpactSettings,
) -> SolvedImpact:
    """Solve the impact of a detected contact; raises ValueError or ImpactCheckError."""
    if event.kind != 'impact':
        raise ValueError(f'contact event of kind {event.kind!r} cannot be solved, only impacts')
    bodies = []
    for vehicle_id, sample in zip(event.vehicle_ids, event.states, strict=True):
        if vehicle_id not in properties:
            raise ValueError(f'vehicle {vehicle_id!r} has no properties (mass, inertia)')
        bodies.append(body_state_from_sample(sample, properties[vehicle_id]))
    plane = ContactPlane(
        point_m=cast(tuple[float, float], tuple(event.point_m)),
        normal=cast(tuple[float, float], tuple(event.normal)),
    )
    result = solve_impact(bodies[0], bodies[1], plane, settings)
    return SolvedImpact(event=event, settings=settings, result=result)


class _DetectorOptions(TypedDict, total=False):
    """The keyword arguments of ContactDetector (all optional)."""

    separation_margin_m: float
    time_tolerance_s: float
    impulse_point: str
    crush_depth_m: float
    max_gap_s: float
    parallel_tolerance_rad: float
    corner_tolerance_m: float
    history_s: float
    broad_phase: bool
    grid_cell_m: float


def analyse_samples(
    samples: Iterable[StateSample],
    properties: Sequence[VehicleProperties],
    settings: ImpactSettings,
    **detector_options: Unpack[_DetectorOptions],
) -> tuple[list[SolvedImpact], list[ContactEvent]]:
    """Run recorded samples through the contact detector and the impact model.

    Returns the solved impacts and the contact events that were not impacts (initial
    overlaps). Vehicle 1 of each pair is the one listed first in `properties`.
    """
    by_id = {p.vehicle_id: p for p in properties}
    detector = ContactDetector({p.vehicle_id: p.footprint for p in properties}, **detector_options)
    solved: list[SolvedImpact] = []
    other: list[ContactEvent] = []
    for sample in samples:
        for event in detector.add_sample(sample):
            if event.kind == 'impact':
                solved.append(solve_contact(event, by_id, settings))
            else:
                other.append(event)
    return solved, other


class MotionAfterImpact(Protocol):
    """A vehicle's motion from a post-impact state: the run-out models of core.runout."""

    @property
    def start(self) -> StateSample:
        """The post-impact state the motion starts from."""
        ...

    @property
    def rest_ns(self) -> int:
        """The stamp from which the vehicle is at rest (or its motion ends)."""
        ...

    def state_at(self, stamp_ns: int) -> StateSample:
        """The vehicle's state at stamp_ns >= start.stamp_ns."""
        ...


RunOutFactory = Callable[[StateSample, VehicleProperties], MotionAfterImpact]


@dataclass(frozen=True)
class Resimulation:
    """A run re-simulated from its first impact on: every impact found and each vehicle's motion.

    ``runouts`` holds, per vehicle, the motions that followed its impacts in the order they
    started; before the first of them the vehicle moves as recorded.
    """

    impacts: tuple[SolvedImpact, ...]
    errors: tuple[str, ...]
    runouts: Mapping[str, tuple[MotionAfterImpact, ...]]
    extra_samples: tuple[StateSample, ...] = ()

    def state_at(self, vehicle_id: str, stamp_ns: int) -> StateSample | None:
        """Return the re-simulated state at stamp_ns; None while the vehicle moves as recorded."""
        current = None
        for motion in self.runouts.get(vehicle_id, ()):
            if motion.start.stamp_ns < stamp_ns:
                current = motion
        return None if current is None else current.state_at(stamp_ns)


def resimulate(
    samples: Iterable[StateSample],
    properties: Mapping[str, VehicleProperties],
    order: Sequence[str],
    settings: ImpactSettings,
    runout_of: RunOutFactory,
    *,
    extend_period_ns: int | None = None,
    **detector_options: Unpack[_DetectorOptions],
) -> Resimulation:
    """Re-simulate recorded samples: solve each impact found, move its vehicles by `runout_of`.

    The samples (in stamp order) go through the contact detector; once a vehicle has taken part
    in an impact, its later samples are replaced by its run-out at the same stamps, so impacts
    of the re-simulated motion (secondary impacts) are found and solved too, each starting new
    run-outs. After the last recorded stamp, vehicles still moving in a run-out are sampled on
    every `extend_period_ns` until they are at rest (those samples are ``extra_samples``);
    vehicles that never had an impact are not extended. A solve that fails is kept in
    ``errors``, its vehicles keep moving as before. Vehicle 1 of a pair is the first in `order`.
    """
    detector = ContactDetector({v: properties[v].footprint for v in order}, **detector_options)
    impacts: list[SolvedImpact] = []
    errors: list[str] = []
    runouts: dict[str, list[MotionAfterImpact]] = {}
    last_ns: dict[str, int] = {}

    def feed(sample: StateSample) -> None:
        for event in detector.add_sample(sample):
            if event.kind != 'impact':
                continue
            try:
                solved = solve_contact(event, properties, settings)
            except (ValueError, RuntimeError) as error:
                errors.append(f'impact at {event.stamp_ns} ns: {error}')
                continue
            impacts.append(solved)
            for state in solved.post_impact_states():
                motion = runout_of(state, properties[state.vehicle_id])
                runouts.setdefault(state.vehicle_id, []).append(motion)

    def moved(sample: StateSample) -> StateSample:
        motions = runouts.get(sample.vehicle_id)
        if motions and motions[-1].start.stamp_ns < sample.stamp_ns:
            return motions[-1].state_at(sample.stamp_ns)
        return sample

    for recorded in samples:
        if recorded.vehicle_id not in properties:
            continue
        last_ns[recorded.vehicle_id] = recorded.stamp_ns
        feed(moved(recorded))
    extra: list[StateSample] = []
    if extend_period_ns and runouts and last_ns:
        stamp = max(last_ns.values())
        while any(runouts[v][-1].rest_ns > stamp for v in runouts):
            stamp += extend_period_ns
            for vehicle_id in order:
                if vehicle_id in runouts and last_ns.get(vehicle_id, stamp) < stamp:
                    sample = moved(replace(runouts[vehicle_id][-1].start, stamp_ns=stamp))
                    extra.append(sample)
                    feed(sample)
    return Resimulation(
        impacts=tuple(impacts),
        errors=tuple(errors),
        runouts={v: tuple(m) for v, m in runouts.items()},
        extra_samples=tuple(extra),
    )
