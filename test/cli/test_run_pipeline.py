"""The whole run: main job on a live graph, its MCAP read back, re-solved, replayed, viewed.

The main job runs once for the module (the paper's crash, player as fast as possible); the
tests then read its recording with independent readers, re-solve it offline and compare with
solving the recorded states directly, and replay it into a fresh solver.
"""

import json
import math
import os
import pathlib
import subprocess
import sys

from crash_analysis_msgs.msg import ImpactResult
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_graph import installed_executable, lease_test_domain, probe, REPO, ros_environment, stop

from crash_analysis.bag.case_files import load_scenario
from crash_analysis.bag.reader import read_messages
from crash_analysis.core.impact import ImpactSettings
from crash_analysis.core.pipeline import solve_contact
from crash_analysis.ros.conversion import contact_event_from_impact_msg
from crash_analysis.viz.run_data import run_from_recording, RunOutSettings


MAIN_DOMAIN_ID = lease_test_domain()
REPLAY_DOMAIN_ID = lease_test_domain()
IMPACTS = '/crash_analysis/impacts'


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    runs = tmp_path_factory.mktemp('runs')
    result = subprocess.run(
        [
            sys.executable,
            '-m',
            'crash_analysis',
            'main',
            '--rate',
            '0',
            '--runs',
            str(runs),
            '--domain-id',
            str(MAIN_DOMAIN_ID),
        ],
        cwd=REPO,
        env=ros_environment(MAIN_DOMAIN_ID),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    (mcap,) = runs.glob('paper_crash-*.mcap')
    return mcap, result.stdout


def _recorded_impacts(mcap):
    return [m.message for m in read_messages(mcap, topics=[IMPACTS])]


def test_main_job_prints_the_comparison_and_writes_mcap_and_rrd(run):
    mcap, stdout = run
    assert '1 impact result(s)' in stdout
    assert 'normal 18.00 deg' in stdout
    assert 'paper T1' in stdout and 'paper T2' in stdout
    assert 'rest positions (tyres run-out, road friction 0.8' in stdout
    rest = stdout.split('rest positions', 1)[1].splitlines()
    assert [line.split()[0] for line in rest[2:4]] == ['audi', 'mazda']
    # The scenario's run-out is recorded with the run (resolve and the marks read it).
    assert run_from_recording(mcap).runout == RunOutSettings()
    rrd = mcap.with_suffix('.rrd')
    assert rrd.is_file()
    assert f'rerun {rrd}' in stdout
    rerun = pathlib.Path(sys.executable).parent / 'rerun'
    verify = subprocess.run(
        [str(rerun), 'rrd', 'verify', str(rrd)],
        capture_output=True,
        text=True,
        env=os.environ | {'TELEMETRY_ENABLED': 'false'},
    )
    assert verify.returncode == 0, verify.stdout + verify.stderr


def test_the_recording_opens_in_rosbags_with_every_topic_of_the_run(run):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores

    mcap, _ = run
    with AnyReader([mcap], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics['/crash_analysis/impacts'] == 'crash_analysis_msgs/msg/ImpactResult'
        assert topics['/vehicles/audi/state'] == 'crash_analysis_msgs/msg/VehicleState'
        assert '/clock' in topics and '/diagnostics' in topics
        impacts = [
            reader.deserialize(raw, c.msgtype)
            for c, _, raw in reader.messages(
                connections=[c for c in reader.connections if c.topic == IMPACTS]
            )
        ]
    assert len(impacts) == 1
    ours = _recorded_impacts(mcap)[0]
    assert impacts[0].impulse.x == ours.impulse.x
    assert impacts[0].vehicle_2.post_impact.yaw_rate == ours.vehicle_2.post_impact.yaw_rate


def test_resolve_at_three_restitutions_equals_solving_the_recorded_states(run, tmp_path):
    mcap, _ = run
    out = tmp_path / 'resolve'
    result = subprocess.run(
        [
            sys.executable,
            '-m',
            'crash_analysis',
            'resolve',
            str(mcap),
            '--model',
            'smooth',
            '--restitution',
            '0.1',
            '0.05',
            '0.01',
            '--out',
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    rows = json.loads((out / f'{mcap.stem}-resolve.json').read_text())['rows']
    assert [r['restitution'] for r in rows] == [0.1, 0.05, 0.01]
    # Directly: the states the live solver recorded in its ImpactResult, solved again.
    # (Using the msg's decoded fields through the package's own message types.)
    from rclpy.serialization import deserialize_message

    raw = next(m.data for m in read_messages(mcap, topics=[IMPACTS], decode=False))
    event = contact_event_from_impact_msg(deserialize_message(raw, ImpactResult))
    properties = {
        v.properties.vehicle_id: v.properties
        for v in load_scenario(REPO / 'scenarios' / 'paper_crash.yaml').vehicles
    }
    for row in rows:
        direct = solve_contact(
            event, properties, ImpactSettings(model='smooth', restitution=row['restitution'])
        ).result
        assert row['impulse_ns'] == pytest.approx(math.hypot(*direct.impulse_ns), rel=1e-9)
        assert row['speed_after_1_kmh'] == pytest.approx(
            math.hypot(*direct.vehicles[0].velocity_mps) * 3.6, rel=1e-9
        )
        assert row['yaw_rate_after_2_rad_s'] == pytest.approx(
            direct.vehicles[1].yaw_rate_rad_s, rel=1e-9
        )
        assert row['contact_time_s'] == pytest.approx(event.stamp_ns / 1e9, abs=1e-9)
    # The impulse falls with the restitution, as S = (1 + e) * epsilon says.
    impulses = [r['impulse_ns'] for r in rows]
    assert impulses[0] / 1.1 == pytest.approx(impulses[1] / 1.05, rel=1e-9)
    assert impulses[0] / 1.1 == pytest.approx(impulses[2] / 1.01, rel=1e-9)
    variants = sorted(out.glob(f'{mcap.stem}-smooth-e*.mcap'))
    assert len(variants) == 3
    for variant in variants:
        assert len([m for m in read_messages(variant, topics=[IMPACTS])]) == 1


def test_replay_into_a_fresh_solver_gives_the_recorded_impact(run):
    mcap, _ = run
    recorded = _recorded_impacts(mcap)[0]
    env = ros_environment(REPLAY_DOMAIN_ID)
    config = REPO / 'config' / 'solver.yaml'
    solver = subprocess.Popen(
        [
            str(installed_executable('solver')),
            '--ros-args',
            '--params-file',
            str(config),
            '-p',
            'use_sim_time:=true',
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    got = []
    try:
        with probe(REPLAY_DOMAIN_ID) as graph:
            graph.node.create_subscription(
                ImpactResult,
                IMPACTS,
                got.append,
                QoSProfile(
                    depth=10,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL,
                ),
            )
            topics = [
                '/vehicles/audi/state',
                '/vehicles/mazda/state',
                '/vehicles/audi/properties',
                '/vehicles/mazda/properties',
            ]
            replay = subprocess.Popen(
                [
                    str(installed_executable('replay')),
                    str(mcap),
                    '--rate',
                    '2',
                    '--topics',
                    *topics,
                    '--clock-hz',
                    '100',
                    '--wait-for-subscribers',
                    '1',
                ],
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            graph.spin_until(lambda: replay.poll() is not None and got, 60.0)
            assert stop(replay) == 0, replay.stdout.read()
    finally:
        assert stop(solver) == 0, solver.stdout.read()
    assert len(got) == 1
    replayed = got[0]
    assert (replayed.header.stamp.sec, replayed.header.stamp.nanosec) == (
        recorded.header.stamp.sec,
        recorded.header.stamp.nanosec,
    )
    for field in (
        'normal_impulse',
        'tangential_impulse',
        'energy_dissipated',
        'regime',
        'contact_feature',
    ):
        assert getattr(replayed, field) == getattr(recorded, field), field
    assert replayed.vehicle_1.post_impact.vx == recorded.vehicle_1.post_impact.vx
    assert replayed.vehicle_2.post_impact.yaw_rate == recorded.vehicle_2.post_impact.yaw_rate
