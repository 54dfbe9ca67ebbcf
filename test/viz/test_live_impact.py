"""The live view's marker of a solved impact equals the decoded message's; the impact report."""

import dataclasses
import math
import pathlib
import re

import numpy as np
import pytest
import yaml

from crash_analysis.core.contact import given_impact, StateSample
from crash_analysis.core.impact import ImpactSettings
from crash_analysis.core.pipeline import solve_contact, SolvedImpact
from crash_analysis.core.vehicle import VehicleProperties
from crash_analysis.ros.conversion import impact_msg_from_solved
from crash_analysis.viz.live_impact import impact_report, marker_from_solved, stamp_text
from crash_analysis.viz.run_data import impact_from_message, ImpactMarker


REPO = pathlib.Path(__file__).resolve().parents[2]
PAPER_CASE = REPO / 'scenarios' / 'paper_crash_impact_world.yaml'
STAMP_NS = 12_345_678_901


def _paper_crash(settings: ImpactSettings, *, barrier: bool = False) -> SolvedImpact:
    """Zalewski's crash (the world-frame case file); with barrier, the Mazda a fixed wall."""
    case = yaml.safe_load(PAPER_CASE.read_text())
    samples, properties = [], {}
    for index, vehicle in enumerate(case['vehicles']):
        fixed = barrier and index == 1
        samples.append(
            StateSample(
                vehicle['id'],
                STAMP_NS,
                tuple(vehicle['position_m']),
                vehicle['yaw_rad'],
                (0.0, 0.0) if fixed else tuple(vehicle['velocity_mps']),
                0.0 if fixed else vehicle['yaw_rate_rad_s'],
            )
        )
        properties[vehicle['id']] = VehicleProperties(
            vehicle_id=vehicle['id'],
            mass_kg=math.inf if fixed else vehicle['mass_kg'],
            yaw_inertia_kg_m2=math.inf if fixed else vehicle['yaw_inertia_kg_m2'],
            length_m=4.8,
            width_m=1.8,
            fixed=fixed,
        )
    contact = case['contact']
    event = given_impact(
        (samples[0], samples[1]),
        tuple(contact['point_m']),
        tuple(contact['normal']),
        feature='given',
        stamp_ns=STAMP_NS,
    )
    return solve_contact(event, properties, settings)


def _assert_markers_equal(live: ImpactMarker, decoded: ImpactMarker) -> None:
    for field in dataclasses.fields(ImpactMarker):
        a, b = getattr(live, field.name), getattr(decoded, field.name)
        if isinstance(b, np.ndarray):
            assert isinstance(a, np.ndarray) and a.shape == b.shape, field.name
            np.testing.assert_array_equal(a, b, err_msg=field.name)
        else:
            assert type(a) is type(b) and a == b, field.name


@pytest.mark.parametrize(
    'settings',
    [
        ImpactSettings(model='smooth', restitution=0.1),
        ImpactSettings(model='kudlich_slibar', restitution=0.1, friction=0.3),
        ImpactSettings(model='brach', restitution=0.2, impulse_ratio_of_critical=0.8),
    ],
    ids=lambda s: s.model,
)
def test_the_live_marker_of_the_paper_crash_equals_the_decoded_message(settings):
    solved = _paper_crash(settings)
    msg = impact_msg_from_solved(solved, frame_id='map', impact_index=3, solve_time_s=1e-3)
    live = marker_from_solved(solved)
    _assert_markers_equal(live, impact_from_message(msg))
    # Not vacuous: the paper crash has a real impulse and both vehicles change speed.
    assert live.vehicle_ids == ('audi', 'mazda') and live.stamp_ns == STAMP_NS
    assert np.all(live.delta_v_magnitude_mps > 1.0)
    assert live.energy_dissipated_j > 0.0


def test_a_barrier_has_no_pdof_in_both_markers():
    solved = _paper_crash(ImpactSettings(model='smooth', restitution=0.1), barrier=True)
    msg = impact_msg_from_solved(solved, frame_id='map', impact_index=0, solve_time_s=0.0)
    live = marker_from_solved(solved)
    _assert_markers_equal(live, impact_from_message(msg))
    assert math.isnan(live.pdof_deg[1]) and not math.isnan(live.pdof_deg[0])


def test_the_impact_report_puts_the_key_numbers_first_in_km_h():
    solved = _paper_crash(ImpactSettings(model='kudlich_slibar', restitution=0.1, friction=0.3))
    case = yaml.safe_load(PAPER_CASE.read_text())
    masses = [v['mass_kg'] for v in case['vehicles']]
    inertias = [v['yaw_inertia_kg_m2'] for v in case['vehicles']]
    before, after = solved.event.states, solved.post_impact_states()
    # Independent of the marker: delta-V from the states' velocities, P from vehicle 2's
    # momentum change (P = m2 dv2), energy from the kinetic energies.
    dv_kmh = [
        math.dist(b.velocity_mps, a.velocity_mps) * 3.6 for b, a in zip(before, after, strict=True)
    ]
    p_kns = masses[1] * math.dist(before[1].velocity_mps, after[1].velocity_mps) / 1e3

    def kinetic_j(states):
        return sum(
            0.5 * m * math.hypot(*s.velocity_mps) ** 2 + 0.5 * i * s.yaw_rate_rad_s**2
            for s, m, i in zip(states, masses, inertias, strict=True)
        )

    e_kj = (kinetic_j(before) - kinetic_j(after)) / 1e3
    headline, model, post = impact_report(marker_from_solved(solved), 2)
    assert headline.startswith(
        f'impact 2 audi-mazda at 12.346 s: delta-V {dv_kmh[0]:.1f} / {dv_kmh[1]:.1f} km/h, '
        f'P {p_kns:.1f} kN*s, PDOF '
    ), headline
    assert headline.endswith(f' deg, E {e_kj:.1f} kJ'), headline
    assert len(headline) < 110  # one line of the viewer's event log, never cut
    assert model.startswith('kudlich_slibar (') and 'e = 0.1:' in model
    speeds_kmh = [math.hypot(*s.velocity_mps) * 3.6 for s in after]
    assert post == (
        f'after: audi {speeds_kmh[0]:.1f} km/h, {after[0].yaw_rate_rad_s:.2f} rad/s; '
        f'mazda {speeds_kmh[1]:.1f} km/h, {after[1].yaw_rate_rad_s:.2f} rad/s'
    )


def test_a_barrier_has_a_dash_for_its_pdof_in_the_report():
    solved = _paper_crash(ImpactSettings(model='smooth', restitution=0.1), barrier=True)
    headline, _, _ = impact_report(marker_from_solved(solved), 0)
    assert re.search(r'PDOF \d+ / - deg', headline), headline


@pytest.mark.parametrize(
    ('stamp_ns', 'text'),
    [
        (1_403_699_000, '1.404 s'),
        (0, '0.000 s'),
        (1_765_000_001_500_000_000, '2025-12-06T05:46:41.500Z'),
    ],
)
def test_stamps_read_as_simulation_seconds_or_as_utc_wall_clock(stamp_ns, text):
    assert stamp_text(stamp_ns) == text
