"""Simulated runs written without a graph: read by rosbags, the crash kept at varied speeds."""

from dataclasses import replace
import math

from batch_fixtures import SCENARIO, SETTINGS
import numpy as np
from rosbags.highlevel import AnyReader

from crash_analysis.bag.case_files import load_scenario
from crash_analysis.cli.scenario_runs import (
    simulate,
    START_NS,
    varied_scenario,
    write_scenario_recording,
)
from crash_analysis.core.runout.simple import free_motion


def test_varied_speeds_meet_at_the_nominal_contact_poses():
    scenario = load_scenario(SCENARIO)
    nominal = simulate(scenario, SETTINGS).impacts[0].event.stamp_ns
    varied = varied_scenario(scenario, {'audi': 1.15, 'mazda': 0.85}, SETTINGS)
    for before, after in zip(scenario.vehicles, varied.vehicles, strict=True):
        factor = 1.15 if before.properties.vehicle_id == 'audi' else 0.85
        assert np.allclose(
            after.initial.velocity_mps, np.multiply(before.initial.velocity_mps, factor)
        )
        # A scenario's initial state is at the first sample (START_NS).
        at = [free_motion(replace(v.initial, stamp_ns=START_NS), nominal) for v in (before, after)]
        assert np.allclose(at[0].position_m, at[1].position_m, atol=1e-9)
        assert math.isclose(at[0].yaw_rad, at[1].yaw_rad, abs_tol=1e-12)
    impacts = simulate(varied, SETTINGS).impacts
    assert len(impacts) == 1 and abs(impacts[0].event.stamp_ns - nominal) < 20_000_000


def test_a_written_run_reads_back_with_rosbags_and_its_impact_conserves_momentum(tmp_path):
    scenario = load_scenario(SCENARIO)
    path = tmp_path / 'r.mcap'
    varied = varied_scenario(scenario, {'audi': 0.9, 'mazda': 1.1}, SETTINGS)
    write_scenario_recording(varied, path, SETTINGS)
    masses = {v.properties.vehicle_id: v.properties.mass_kg for v in scenario.vehicles}
    counts, impacts, properties = {}, [], {}
    with AnyReader([path]) as reader:
        for connection, _, raw in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            message = reader.deserialize(raw, connection.msgtype)
            if connection.topic == '/crash_analysis/impacts':
                impacts.append(message)
            elif connection.topic.endswith('/properties'):
                properties[message.vehicle_id] = message.mass
    assert properties == masses
    assert counts['/vehicles/audi/state'] == counts['/vehicles/mazda/state'] > 100
    (impact,) = impacts
    assert impact.model == 'smooth' and impact.restitution == 0.1
    impulse = math.hypot(impact.impulse.x, impact.impulse.y)
    for side in (impact.vehicle_1, impact.vehicle_2):
        assert math.isclose(
            masses[side.vehicle_id] * side.delta_v_magnitude, impulse, rel_tol=1e-9
        )
    speed = math.hypot(impact.vehicle_1.pre_impact.vx, impact.vehicle_1.pre_impact.vy)
    nominal = math.hypot(*scenario.vehicles[0].initial.velocity_mps)
    assert math.isclose(speed, 0.9 * nominal, rel_tol=1e-9)
