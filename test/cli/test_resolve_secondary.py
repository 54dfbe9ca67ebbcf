"""resolve finds the impacts of the re-simulated run-out: a chain collision of three cars.

Car a runs at 15 m/s into the back of car b, which stands 1.5 m behind car c (all three in a
row, equal masses, wheels rolling). The recording holds no run-out worth the name: after the
first contact, a's recorded states go on through b and b, c stand still. A re-solve must push b
forward on its tyres from its post-impact state (for a central impact of equal masses at
restitution e, b leaves at (1 + e)/2 * 15 m/s, 8.25 m/s at e = 0.1) and find b's impact on c
about 1.5 m / 8.25 m/s = 0.18 s later.
"""

import json
import math

import numpy as np
from run_fixtures import write_run_mcap

from crash_analysis.cli import resolve
from crash_analysis.viz.run_data import run_from_recording, RunData, VehicleTrack


START_NS = 1_000_000_000
RATE_HZ = 100.0
LENGTH_M, WIDTH_M = 4.5, 1.8
MASS_KG, INERTIA_KG_M2 = 1500.0, 2500.0
SPEED_MPS = 15.0
GAP_B_C_M = 1.5


def _track(vehicle_id: str, x0: float, vx: float, duration_s: float = 3.0) -> VehicleTrack:
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    n = t.size
    return VehicleTrack(
        vehicle_id,
        LENGTH_M,
        WIDTH_M,
        None,
        None,
        (START_NS + np.round(t * 1e9)).astype(np.int64),
        np.stack([x0 + vx * t, np.full(n, 0.0)], axis=1),
        np.zeros(n),
        np.stack([np.full(n, vx), np.zeros(n)], axis=1),
        np.zeros(n),
        mass_kg=MASS_KG,
        yaw_inertia_kg_m2=INERTIA_KG_M2,
    )


def _chain_run() -> RunData:
    return RunData(
        name='chain',
        start_ns=START_NS,
        tracks=(
            _track('a', -10.0, SPEED_MPS),
            _track('b', 0.0, 0.0),
            _track('c', LENGTH_M + GAP_B_C_M, 0.0),
        ),
        impacts=(),
        properties={'scenario': 'three cars in a row'},
    )


def test_a_secondary_impact_of_the_run_out_is_found_solved_and_recorded(tmp_path):
    recording = write_run_mcap(_chain_run(), tmp_path / 'chain.mcap')
    out = tmp_path / 'out'
    status = resolve.main(
        [str(recording), '--out', str(out), '--model', 'smooth', '--restitution', '0.1']
    )
    assert status == 0
    rows = json.loads((out / 'chain-resolve.json').read_text())['rows']
    pairs = [(row['vehicle_1'], row['vehicle_2']) for row in rows]
    assert pairs[:2] == [('a', 'b'), ('b', 'c')], pairs
    first, second = rows[0], rows[1]
    # b leaves the first impact at (1 + e)/2 * 15 m/s (momentum and restitution, central).
    assert math.isclose(first['speed_after_2_kmh'] / 3.6, 1.1 / 2 * SPEED_MPS, rel_tol=1e-6)
    expected_gap_s = GAP_B_C_M / (1.1 / 2 * SPEED_MPS)
    assert 0.9 * expected_gap_s < second['contact_time_s'] - first['contact_time_s']
    assert second['contact_time_s'] - first['contact_time_s'] < 1.1 * expected_gap_s

    # c comes to rest ahead of where it stood, and the JSON says where, as the MCAP does.
    rest = json.loads((out / 'chain-resolve.json').read_text())['rest'][rows[0]['variant']]
    assert set(rest) == {'a', 'b', 'c'}
    assert rest['c']['at_rest'] and rest['c']['rest_position_m'][0] > LENGTH_M + GAP_B_C_M

    variant = run_from_recording(out / f'chain-{rows[0]["variant"]}.mcap')
    assert len(variant.impacts) >= 2
    c = next(t for t in variant.tracks if t.vehicle_id == 'c')
    after = c.stamp_ns > START_NS + round(second['contact_time_s'] * 1e9) + 50_000_000
    assert np.all(c.velocity_mps[after][:5, 0] > 1.0)  # c is pushed on, re-simulated
    assert c.position_m[-1, 0] > LENGTH_M + GAP_B_C_M + 1.0
    assert abs(c.position_m[-1, 0] - rest['c']['rest_position_m'][0]) < 0.05


def test_the_simple_run_out_model_stays_selectable(tmp_path):
    recording = write_run_mcap(_chain_run(), tmp_path / 'chain.mcap')
    out = tmp_path / 'out'
    args = [str(recording), '--out', str(out), '--model', 'smooth', '--no-mcap']
    assert resolve.main([*args, '--runout-model', 'simple']) == 0
    rows = json.loads((out / 'chain-resolve.json').read_text())['rows']
    # The simple model slides b on mu g = 7.8 m/s^2: it still reaches c, 1.5 m ahead.
    assert [(r['vehicle_1'], r['vehicle_2']) for r in rows][:2] == [('a', 'b'), ('b', 'c')]
