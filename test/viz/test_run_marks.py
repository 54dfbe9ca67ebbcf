"""Tyre marks and rest poses in the recordings of runs (viz/run_marks.py through rerun_logger).

The runs are built here from kinematics with known answers: a car that skids to rest on four
locked wheels after an impact (its marks run from the impact to rest, v^2 / (2 mu g) long), a car
spinning about its CG (its marks are arcs about the CG), a car crabbing at a 10 deg slip angle
(its tyres slide on a road of friction 0.3, not on 0.8).
"""

import colorsys
import math

import numpy as np
import pytest
from rerun.chunk import RrdReader
from run_fixtures import write_run_with_topics

from crash_analysis.core.runout import REST_SPEED_MPS, REST_YAW_RATE_RAD_S
from crash_analysis.core.runout.chassis import CORNERING_COEFFICIENT_PER_RAD
from crash_analysis.viz import rerun_logger as rl
from crash_analysis.viz.run_data import (
    ImpactMarker,
    run_from_recording,
    RunData,
    RunOutSettings,
    VehicleTrack,
)
from crash_analysis.viz.run_drawing import entity_key
from crash_analysis.viz.run_marks import end_label, end_pose, vehicle_marks


START_NS = 1_000_000_000
RATE_HZ = 100.0
G = 9.80665
MU = 0.8
LENGTH_M, WIDTH_M = 4.5, 1.8
MASS_KG, INERTIA_KG_M2 = 1500.0, 2500.0
IMPACT_S = 1.0
SPEED_BEFORE_MPS, SPEED_AFTER_MPS = 15.0, 10.0
LOCKED = (1.0, 1.0, 1.0, 1.0)


def _track(vehicle_id, t_s, position_m, yaw_rad, velocity_mps, yaw_rate_rad_s, **chassis):
    n = t_s.size
    return VehicleTrack(
        vehicle_id,
        LENGTH_M,
        WIDTH_M,
        None,
        None,
        (START_NS + np.round(t_s * 1e9)).astype(np.int64),
        np.asarray(position_m, float).reshape(n, 2),
        np.broadcast_to(np.asarray(yaw_rad, float), (n,)).copy(),
        np.asarray(velocity_mps, float).reshape(n, 2),
        np.broadcast_to(np.asarray(yaw_rate_rad_s, float), (n,)).copy(),
        mass_kg=MASS_KG,
        yaw_inertia_kg_m2=INERTIA_KG_M2,
        **chassis,
    )


def skid_distance_m(speed_mps, friction=MU):
    """Return how far a car on locked wheels slides from `speed_mps`: v^2 / (2 mu g)."""
    return speed_mps**2 / (2 * friction * G)


def skid_run(name='skid', *, tail_s=0.5, wheels=LOCKED):
    """Return a run: car a at 15 m/s along +x hits the standing car b at IMPACT_S, leaves it at
    10 m/s straight on and skids to rest at mu g; b stands (its own motion is not the test's).
    """
    t = np.arange(0.0, IMPACT_S + SPEED_AFTER_MPS / (MU * G) + tail_s, 1.0 / RATE_HZ)
    after = t >= IMPACT_S
    tau = np.clip(t - IMPACT_S, 0.0, SPEED_AFTER_MPS / (MU * G))
    x = np.where(
        after,
        SPEED_BEFORE_MPS * IMPACT_S + SPEED_AFTER_MPS * tau - 0.5 * MU * G * tau**2,
        SPEED_BEFORE_MPS * t,
    )
    vx = np.where(after, SPEED_AFTER_MPS - MU * G * tau, SPEED_BEFORE_MPS)
    zeros = np.zeros(t.size)
    a = _track('a', t, np.stack([x, zeros], 1), 0.0, np.stack([vx, zeros], 1), 0.0, wheels=wheels)
    b_x = SPEED_BEFORE_MPS * IMPACT_S + LENGTH_M
    b = _track('b', t, np.tile([b_x, 3.0], (t.size, 1)), 0.0, np.zeros((t.size, 2)), 0.0)
    impact = ImpactMarker(
        stamp_ns=START_NS + round(IMPACT_S * 1e9),
        vehicle_ids=('a', 'b'),
        point_m=np.array([b_x - LENGTH_M / 2, 1.0]),
        normal=np.array([1.0, 0.0]),
        impulse_ns=np.array([MASS_KG * 5.0, 0.0]),
        normal_impulse_ns=MASS_KG * 5.0,
        tangential_impulse_ns=0.0,
        model='smooth',
        regime='smooth',
        restitution=0.1,
        delta_v_mps=np.array([[-5.0, 0.0], [5.0, 0.0]]),
        delta_v_magnitude_mps=np.array([5.0, 5.0]),
        pdof_deg=np.array([0.0, 180.0]),
        post_velocity_mps=np.array([[SPEED_AFTER_MPS, 0.0], [0.0, 0.0]]),
        post_yaw_rate_rad_s=np.zeros(2),
        energy_dissipated_j=0.0,
        pre_velocity_mps=np.array([[SPEED_BEFORE_MPS, 0.0], [0.0, 0.0]]),
        pre_yaw_rate_rad_s=np.zeros(2),
    )
    return RunData(name=name, start_ns=START_NS, tracks=(a, b), impacts=(impact,))


def static_strips(path, entity, recording_id=None):
    """Return the strips (list of (K, 2) arrays) of a static LineStrips2D entity, and colour."""
    reader = RrdReader(path)
    stores = reader.recordings()
    store = next(s for s in stores if recording_id in (None, s.recording_id))
    for chunk in reader.stream(store=store).to_chunks():
        if chunk.entity_path == entity and chunk.is_static:
            batch = chunk.to_record_batch()
            strips = batch.column('LineStrips2D:strips').to_pylist()[0]
            colours = batch.column('LineStrips2D:colors').to_pylist()[0]
            return [np.array(s) for s in strips], colours[0]
    raise KeyError(entity)


def static_label(path, entity):
    reader = RrdReader(path)
    (store,) = reader.recordings()
    for chunk in reader.stream(store=store).to_chunks():
        if chunk.entity_path == entity and chunk.is_static:
            batch = chunk.to_record_batch()
            if 'Points2D:labels' in batch.schema.names:
                return batch.column('Points2D:labels').to_pylist()[0][0]
    raise KeyError(entity)


def test_a_car_skidding_on_locked_wheels_marks_the_road_from_the_impact_to_rest(tmp_path):
    run = skid_run()
    mcap = write_run_with_topics(run, tmp_path / 'skid.mcap', parameters={'runout.friction': MU})
    rrd = rl.save_rrd([run_from_recording(mcap)], tmp_path / 'skid.rrd')
    marks, _ = static_strips(rrd, '/vehicles/a/tyre_marks/marks')
    paths, _ = static_strips(rrd, '/vehicles/a/tyre_marks/paths')
    assert len(paths) == 4 and all(len(p) == run.tracks[0].stamp_ns.size for p in paths)
    # One skid mark per wheel, straight along x, from the wheel's place at the impact to its
    # place at rest: the skid distance v^2 / (2 mu g) long (to a sample: 0.1 m at 10 m/s).
    assert len(marks) == 4
    skid = skid_distance_m(SPEED_AFTER_MPS)
    x_impact = SPEED_BEFORE_MPS * IMPACT_S
    axle = 0.58 * LENGTH_M / 2  # the default wheelbase (0.58 L), centred on the centred CG
    starts = sorted(round(float(mark[0, 0]) - x_impact, 6) for mark in marks)
    assert starts == pytest.approx([-axle, -axle, axle, axle])  # nothing before the impact
    for mark in marks:
        assert mark[-1, 0] - mark[0, 0] == pytest.approx(skid, abs=SPEED_AFTER_MPS / RATE_HZ)
        assert np.ptp(mark[:, 1]) < 1e-6
    # The standing car leaves none.
    assert static_strips(rrd, '/vehicles/b/tyre_marks/marks')[0] == []


def test_before_its_first_impact_a_car_rolls_whatever_its_wheels_after_it():
    run = skid_run()
    a = run.track('a')
    k = int(np.searchsorted(a.stamp_ns, run.impacts[0].stamp_ns))
    road = RunOutSettings().road
    marks = vehicle_marks(a, road, first_impact_ns=run.impacts[0].stamp_ns)
    assert not marks.sliding[:k].any() and marks.sliding[k:].any()
    # A car in no impact rolls throughout: straight on, its wheels do not slide.
    assert not vehicle_marks(a, road, first_impact_ns=None).sliding.any()
    # Locked from the first sample on, its wheels slide from the first sample on.
    assert vehicle_marks(a, road, first_impact_ns=int(a.stamp_ns[0])).sliding[:k].all()


def test_a_car_spinning_about_its_cg_leaves_yaw_marks_on_circles_about_it(tmp_path):
    t = np.arange(0.0, 1.0, 1.0 / RATE_HZ)
    yaw_rate = 3.0
    spin = _track('s', t, np.zeros((t.size, 2)), yaw_rate * t, np.zeros((t.size, 2)), yaw_rate)
    run = RunData(name='spin', start_ns=START_NS, tracks=(spin,))
    rrd = rl.save_rrd([run], tmp_path / 'spin.rrd')
    marks, _ = static_strips(rrd, '/vehicles/s/tyre_marks/marks')
    assert len(marks) == 4
    # Default chassis: wheelbase 0.58 L centred, track 0.86 W; every wheel at this distance.
    radius = math.hypot(0.58 * LENGTH_M / 2, 0.86 * WIDTH_M / 2)
    for mark in marks:
        np.testing.assert_allclose(np.hypot(mark[:, 0], mark[:, 1]), radius, atol=1e-6)  # float32
        assert len(mark) == t.size  # sliding all the way round


def test_the_marks_are_those_of_the_recorded_road_friction(tmp_path):
    # Crabbing at 15 m/s with a 10 deg slip angle on rolling wheels: slip ~ tan(10 deg) = 0.18.
    # The whole patch slides from 3 mu F_z / C on; at the default stiffness (proportional to
    # the static load; CG centred: F_z = m g / 4) that is 3 mu / 9.74: 0.092 at mu = 0.3 (all
    # four wheels mark) and 0.246 at mu = 0.8 (none does).
    t = np.arange(0.0, 1.0, 1.0 / RATE_HZ)
    slip_angle = math.radians(10.0)
    velocity = 15.0 * np.array([math.cos(slip_angle), math.sin(slip_angle)])
    crab = _track('c', t, t[:, None] * velocity, 0.0, np.tile(velocity, (t.size, 1)), 0.0)
    run = RunData(name='crab', start_ns=START_NS, tracks=(crab,))
    assert 3 * 0.3 / CORNERING_COEFFICIENT_PER_RAD < math.tan(slip_angle)
    assert math.tan(slip_angle) < 3 * 0.8 / CORNERING_COEFFICIENT_PER_RAD
    counts = {}
    for friction in (0.3, 0.8):
        path = tmp_path / f'crab{friction}.mcap'
        write_run_with_topics(run, path, parameters={'runout.friction': friction})
        back = run_from_recording(path)
        assert back.runout.road.friction == friction
        rrd = rl.save_rrd([back], tmp_path / f'crab{friction}.rrd')
        counts[friction] = len(static_strips(rrd, '/vehicles/c/tyre_marks/marks')[0])
    assert counts == {0.3: 4, 0.8: 0}


def test_the_rest_pose_is_labelled_with_where_the_car_stopped(tmp_path):
    run = skid_run()
    rrd = rl.save_rrd([run], tmp_path / 'rest.rrd')
    x_rest = SPEED_BEFORE_MPS * IMPACT_S + skid_distance_m(SPEED_AFTER_MPS)
    assert static_label(rrd, '/vehicles/a/rest/label') == f'a at rest ({x_rest:.1f}, 0.0) m, 0 deg'
    assert static_label(rrd, '/vehicles/b/rest/label').startswith('b at rest (')


def test_a_car_still_moving_at_the_end_is_labelled_so(tmp_path):
    # Cut before the car stops: 0.5 s after the impact it still goes at 10 - 0.5 mu g m/s.
    run = skid_run()
    a = run.track('a')
    keep = a.stamp_ns <= START_NS + round((IMPACT_S + 0.5) * 1e9)
    cut = VehicleTrack(
        'a',
        a.length_m,
        a.width_m,
        None,
        None,
        a.stamp_ns[keep],
        a.position_m[keep],
        a.yaw_rad[keep],
        a.velocity_mps[keep],
        a.yaw_rate_rad_s[keep],
        mass_kg=MASS_KG,
        yaw_inertia_kg_m2=INERTIA_KG_M2,
        wheels=LOCKED,
    )
    run = RunData(name='cut', start_ns=START_NS, tracks=(cut,), impacts=run.impacts[:0])
    rrd = rl.save_rrd([run], tmp_path / 'cut.rrd')
    speed_kmh = (SPEED_AFTER_MPS - 0.5 * MU * G) * 3.6
    assert static_label(rrd, '/vehicles/a/rest/label') == (
        f'a at the end of the recording, moving at {speed_kmh:.1f} km/h'
    )


@pytest.mark.parametrize(
    ('speed_mps', 'yaw_rate_rad_s', 'at_rest'),
    [
        (0.9 * REST_SPEED_MPS, 0.9 * REST_YAW_RATE_RAD_S, True),
        (1.1 * REST_SPEED_MPS, 0.0, False),
        (0.0, -1.1 * REST_YAW_RATE_RAD_S, False),
    ],
)
def test_at_rest_means_below_the_run_outs_rest_thresholds(speed_mps, yaw_rate_rad_s, at_rest):
    last = _track('a', np.zeros(1), [[1.0, 2.0]], 0.1, [[speed_mps, 0.0]], yaw_rate_rad_s)
    assert end_pose(last).at_rest is at_rest
    assert end_label('a', end_pose(last)).startswith(
        'a at rest (1.0, 2.0) m, 6 deg' if at_rest else 'a at the end of the recording, moving'
    )


def hue_deg(rgba):
    r, g, b = ((rgba >> s) & 0xFF for s in (24, 16, 8))
    return colorsys.rgb_to_hls(r / 255, g / 255, b / 255)[0] * 360


def test_a_comparison_draws_each_runs_marks_under_its_prefix_in_its_hue(tmp_path):
    runs = [skid_run('locked'), skid_run('rolling', wheels=(0.0, 0.0, 0.0, 0.0))]
    path = rl.save_rrd(runs, tmp_path / 'cmp.rrd', compare=True, runs_too=False)
    locked, locked_rgba = static_strips(path, '/runs/locked/vehicles/a/tyre_marks/marks')
    rolling, _ = static_strips(path, '/runs/rolling/vehicles/a/tyre_marks/marks')
    assert len(locked) == 4 and rolling == []  # a rolling car going straight leaves none
    r, g, b = rl.run_colors(0, 2)[0]  # the first run's first vehicle, darkened
    assert abs(hue_deg(locked_rgba) - colorsys.rgb_to_hls(r / 255, g / 255, b / 255)[0] * 360) < 5
    # The rest poses are there for every run; the legend says where each run's cars ended.
    reader = RrdReader(path)
    (store,) = reader.recordings()
    entities = {c.entity_path for c in reader.stream(store=store).to_chunks()}
    for run in runs:
        assert f'/runs/{entity_key(run.name)}/vehicles/a/rest/outline' in entities
    labels = []
    for chunk in reader.stream(store=store).to_chunks():
        if chunk.entity_path == '/scene/legend':
            labels = chunk.to_record_batch().column('Points2D:labels').to_pylist()[0]
    x_rest = SPEED_BEFORE_MPS * IMPACT_S + skid_distance_m(SPEED_AFTER_MPS)
    assert f'a locked: delta-V 18.0 km/h, at rest ({x_rest:.1f}, 0.0) m, 0 deg' in labels
