"""resolve re-simulates with the run-out the recording names, and its variants record their own.

Car a runs at 15 m/s into the back of the standing car b (equal masses, central, e = 0.1): b
leaves at (1 + e)/2 * 15 = 8.25 m/s. On the simple run-out model b then slides straight on at
mu g to rest, v^2 / (2 mu g) further: 6.94 m on mu = 0.5, 4.34 m on mu = 0.8.
"""

import json

import numpy as np
import pytest
from run_fixtures import write_run_with_topics

from crash_analysis.cli import resolve
from crash_analysis.core.runout import Road
from crash_analysis.viz.run_data import run_from_recording, RunData, RunOutSettings, VehicleTrack


START_NS = 1_000_000_000
RATE_HZ = 100.0
G = 9.80665
SPEED_MPS, RESTITUTION = 15.0, 0.1
LENGTH_M, WIDTH_M = 4.5, 1.8


def _track(vehicle_id: str, x0: float, vx: float) -> VehicleTrack:
    t = np.arange(0.0, 3.0, 1.0 / RATE_HZ)
    return VehicleTrack(
        vehicle_id,
        LENGTH_M,
        WIDTH_M,
        None,
        None,
        (START_NS + np.round(t * 1e9)).astype(np.int64),
        np.stack([x0 + vx * t, np.zeros(t.size)], axis=1),
        np.zeros(t.size),
        np.stack([np.full(t.size, vx), np.zeros(t.size)], axis=1),
        np.zeros(t.size),
        mass_kg=1500.0,
        yaw_inertia_kg_m2=2500.0,
        wheels=(1.0, 1.0, 1.0, 1.0),  # locked: on the tyre model too, a run-out of seconds
    )


@pytest.fixture()
def recording(tmp_path):
    """A rear-end run recorded with the simple run-out on a road of friction 0.5."""
    run = RunData(
        name='rear_end',
        start_ns=START_NS,
        tracks=(_track('a', -10.0, SPEED_MPS), _track('b', 0, 0)),
    )
    parameters = {'runout.model': 'simple', 'runout.friction': 0.5}
    return write_run_with_topics(run, tmp_path / 'rear_end.mcap', parameters=parameters)


def _slide_of_b(recording, out, *options):
    """Return how far b slides after the impact in the variant, m, and the variant's run."""
    args = [str(recording), '--out', str(out), '--model', 'smooth', '--restitution', '0.1']
    assert resolve.main([*args, *options]) == 0
    (row,) = json.loads((out / 'rear_end-resolve.json').read_text())['rows']
    variant = run_from_recording(out / f'rear_end-{row["variant"]}.mcap')
    b = variant.track('b')
    at_impact = int(np.searchsorted(b.stamp_ns, round(row['contact_time_s'] * 1e9)))
    return float(b.position_m[-1, 0] - b.position_m[at_impact, 0]), variant


def slide_m(friction: float) -> float:
    """Return b's slide to rest from (1 + e)/2 * 15 m/s at mu g: v^2 / (2 mu g), m."""
    return ((1 + RESTITUTION) / 2 * SPEED_MPS) ** 2 / (2 * friction * G)


def test_a_run_recorded_on_friction_0_5_is_re_solved_on_0_5(recording, tmp_path):
    slide, variant = _slide_of_b(recording, tmp_path / 'out')
    assert slide == pytest.approx(slide_m(0.5), abs=0.1)  # to a sample at 8.25 m/s
    # The variant's recording says what moved it.
    assert variant.runout == RunOutSettings('simple', Road(0.5))


def test_the_run_out_options_override_the_recording(recording, tmp_path):
    slide, variant = _slide_of_b(recording, tmp_path / 'out', '--runout-friction', '0.8')
    assert slide == pytest.approx(slide_m(0.8), abs=0.1)
    assert variant.runout == RunOutSettings('simple', Road(0.8))
    _, variant = _slide_of_b(
        recording,
        tmp_path / 'tyres',
        '--runout-model',
        'tyres',
        '--rolling-resistance',
        '0.01',
    )
    assert variant.runout == RunOutSettings('tyres', Road(0.5, 0.01))


def test_a_recording_without_run_out_settings_is_re_solved_on_the_defaults(tmp_path):
    run = RunData(
        name='rear_end',
        start_ns=START_NS,
        tracks=(_track('a', -10.0, SPEED_MPS), _track('b', 0, 0)),
    )
    path = write_run_with_topics(run, tmp_path / 'rear_end.mcap')
    _, variant = _slide_of_b(path, tmp_path / 'out')
    assert variant.runout == RunOutSettings('tyres', Road(0.8, 0.015))
