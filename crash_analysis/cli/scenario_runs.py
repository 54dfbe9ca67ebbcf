"""Runs of a scenario simulated without a ROS graph, written in the recorder's MCAP format.

What a fleet of simulated runs looks like to `batch resolve` (and its benchmark): the
scenario's vehicles approach in straight lines at the scenario's sample rate, the contact
detector finds the impact, it is solved with the given impact settings and the vehicles run
out to rest by the scenario's run-out model (core.pipeline.resimulate, as `resolve` does).
The file holds what the recorder writes of a live run: per vehicle its VehicleState topic and
latched VehicleProperties, the ImpactResult topic, and the solver's and run-out's parameters
in the `crash_analysis/parameters` metadata record.

`varied_scenario` changes the vehicles' speeds (factors per vehicle) and keeps the crash: each
vehicle reaches the pose it had at the nominal scenario's first contact at the same time;
`write_fleet` writes many such runs with seeded random factors.
"""

from collections.abc import Mapping
import dataclasses
import json
import pathlib

from crash_analysis_msgs.msg import ImpactResult, VehicleState
from crash_analysis_msgs.msg import VehicleProperties as PropertiesMsg
import numpy as np

from crash_analysis.bag.writer import BagWriter, PARAMETERS_METADATA_NAME
from crash_analysis.cli.resolve_variants import runout_factory
from crash_analysis.core.contact import StateSample
from crash_analysis.core.impact import ImpactSettings
from crash_analysis.core.pipeline import resimulate, Resimulation
from crash_analysis.core.runout.simple import free_motion
from crash_analysis.core.scenario import Scenario, VehicleStart
from crash_analysis.ros.cdr import compile_serializer
from crash_analysis.ros.conversion import (
    impact_msg_from_solved,
    properties_msg_from_properties,
    state_msg_from_sample,
)
from crash_analysis.ros.topics import IMPACTS_TOPIC, properties_topic, state_topic


START_NS = 1_000_000_000  # the first sample's stamp, as the scenario player's
_STATE = compile_serializer(VehicleState)
_PROPERTIES = compile_serializer(PropertiesMsg)
_IMPACT = compile_serializer(ImpactResult)


def stamps_of(scenario: Scenario) -> range:
    """Return the sample stamps of the scenario (ns), start to duration inclusive."""
    end = START_NS + round(scenario.duration_s * 1e9)
    return range(START_NS, end + 1, scenario.sample_period_ns)


def approach(scenario: Scenario) -> list[StateSample]:
    """Return every vehicle's straight-line samples over the scenario, in stamp order."""
    starts = {v.properties.vehicle_id: _at(v.initial, START_NS) for v in scenario.vehicles}
    return [free_motion(start, t) for t in stamps_of(scenario) for start in starts.values()]


def simulate(scenario: Scenario, settings: ImpactSettings) -> Resimulation:
    """Return the scenario's run: the impacts found in its approach and the run-outs after."""
    properties = {v.properties.vehicle_id: v.properties for v in scenario.vehicles}
    runout_of = runout_factory(
        scenario.runout_model,
        friction=scenario.runout_friction,
        rolling_resistance=scenario.rolling_resistance,
        max_time_s=scenario.runout_max_time_s,
    )
    return resimulate(
        approach(scenario),
        properties,
        list(properties),
        settings,
        runout_of,
        extend_period_ns=scenario.sample_period_ns,
    )


def varied_scenario(
    scenario: Scenario, speed_factors: Mapping[str, float], settings: ImpactSettings
) -> Scenario:
    """Return the scenario with each vehicle's velocity scaled, meeting at the same poses.

    Raises ValueError when the nominal scenario has no impact (nothing to keep).
    """
    impacts = simulate(scenario, settings).impacts
    if not impacts:
        raise ValueError(f'scenario {scenario.name!r} has no impact to vary')
    contact_ns = impacts[0].event.stamp_ns
    vehicles = []
    for vehicle in scenario.vehicles:
        at_contact = free_motion(_at(vehicle.initial, START_NS), contact_ns)
        factor = speed_factors.get(vehicle.properties.vehicle_id, 1.0)
        velocity = (at_contact.velocity_mps[0] * factor, at_contact.velocity_mps[1] * factor)
        moved = dataclasses.replace(at_contact, velocity_mps=velocity)
        vehicles.append(VehicleStart(vehicle.properties, _back(moved, START_NS)))
    return dataclasses.replace(scenario, vehicles=tuple(vehicles))


def write_scenario_recording(
    scenario: Scenario, path: pathlib.Path, settings: ImpactSettings
) -> Resimulation:
    """Simulate the scenario and write it to `path` as the recorder would; return the run."""
    run = simulate(scenario, settings)
    frame = scenario.world_frame
    with BagWriter(path, fsync=False) as writer:
        for vehicle in scenario.vehicles:
            vehicle_id = vehicle.properties.vehicle_id
            writer.add_topic(state_topic(vehicle_id), 'crash_analysis_msgs/msg/VehicleState')
            writer.add_topic(
                properties_topic(vehicle_id), 'crash_analysis_msgs/msg/VehicleProperties'
            )
            data = _PROPERTIES(properties_msg_from_properties(vehicle.properties))
            writer.write(
                properties_topic(vehicle_id), data, log_time_ns=START_NS, publish_time_ns=START_NS
            )
        writer.add_topic(IMPACTS_TOPIC, 'crash_analysis_msgs/msg/ImpactResult')
        impacts = sorted(enumerate(run.impacts), key=lambda item: item[1].event.stamp_ns)
        samples = approach(scenario) + list(run.extra_samples)
        samples.sort(key=lambda s: s.stamp_ns)
        # Each vehicle's first impact: the sample that showed its overlap is written as its
        # approach, as on a live graph (the solver saw it, then the player moved the vehicle
        # from the impact on); later samples are the run-out.
        first_impact: dict[str, int] = {}
        for solved in run.impacts:
            for vehicle_id in solved.event.vehicle_ids:
                stamp = solved.event.stamp_ns
                first_impact[vehicle_id] = min(stamp, first_impact.get(vehicle_id, stamp))
        overlap_written: set[str] = set()
        for sample in samples:
            while impacts and impacts[0][1].event.stamp_ns <= sample.stamp_ns:
                index, solved = impacts.pop(0)
                msg = impact_msg_from_solved(
                    solved, frame_id=frame, impact_index=index, solve_time_s=0.0
                )
                stamp = solved.event.stamp_ns
                writer.write(IMPACTS_TOPIC, _IMPACT(msg), log_time_ns=stamp, publish_time_ns=stamp)
            vehicle_id = sample.vehicle_id
            if (
                vehicle_id in first_impact
                and sample.stamp_ns >= first_impact[vehicle_id]
                and vehicle_id not in overlap_written
            ):
                overlap_written.add(vehicle_id)
                state = sample
            else:
                state = run.state_at(sample.vehicle_id, sample.stamp_ns) or sample
            writer.write(
                state_topic(sample.vehicle_id),
                _STATE(state_msg_from_sample(state, frame)),
                log_time_ns=sample.stamp_ns,
                publish_time_ns=sample.stamp_ns,
            )
        writer.add_metadata(PARAMETERS_METADATA_NAME, _parameters(scenario, settings))
    return run


def _parameters(scenario: Scenario, settings: ImpactSettings) -> dict[str, str]:
    values = {
        'solver.model': settings.model,
        'solver.restitution': settings.restitution,
        'solver.friction': settings.friction,
        'solver.world_frame': scenario.world_frame,
        'runout.model': scenario.runout_model,
        'runout.friction': scenario.runout_friction,
        'runout.rolling_resistance': scenario.rolling_resistance,
        'runout.max_time_s': scenario.runout_max_time_s,
    }
    return {key: json.dumps(value) for key, value in values.items()}


def _at(initial: StateSample, stamp_ns: int) -> StateSample:
    return dataclasses.replace(initial, stamp_ns=stamp_ns)


def _back(sample: StateSample, stamp_ns: int) -> StateSample:
    """Return the straight-line state at an earlier `stamp_ns` of a vehicle at `sample`."""
    dt = (sample.stamp_ns - stamp_ns) / 1e9
    x, y = sample.position_m
    vx, vy = sample.velocity_mps
    return dataclasses.replace(
        sample,
        stamp_ns=stamp_ns,
        position_m=(x - vx * dt, y - vy * dt),
        yaw_rad=sample.yaw_rad - sample.yaw_rate_rad_s * dt,
    )


def write_fleet(
    scenario: Scenario,
    folder: pathlib.Path,
    count: int,
    settings: ImpactSettings,
    *,
    seed: int = 1,
    spread: float = 0.2,
) -> list[pathlib.Path]:
    """Write `count` runs with each vehicle's speed scaled by a uniform 1 +- `spread`.

    The files are `folder/run0000.mcap`, ...; the factors come from `seed`. Returns the paths.
    """
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for index in range(count):
        factors = {
            v.properties.vehicle_id: float(rng.uniform(1 - spread, 1 + spread))
            for v in scenario.vehicles
        }
        path = folder / f'run{index:04d}.mcap'
        write_scenario_recording(varied_scenario(scenario, factors, settings), path, settings)
        paths.append(path)
    return paths
