"""Tests of crash_analysis.viz.rerun_logger: what the .rrd holds, read back with rerun.chunk."""

import colorsys
import itertools
import math
from pathlib import Path
import socket
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pytest


sys.path.insert(0, str(Path(__file__).resolve().parent))

import rerun as rr  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402
from run_fixtures import START_NS, synth_crash_run, write_run_mcap  # noqa: E402

from crash_analysis.viz import rerun_logger as rl  # noqa: E402
from crash_analysis.viz import scene  # noqa: E402
from crash_analysis.viz import viewer as rerun_viewer  # noqa: E402
from crash_analysis.viz.live import LiveRerunLogger  # noqa: E402
from crash_analysis.viz.run_data import footprint_corners_m, run_from_recording  # noqa: E402


@pytest.fixture(autouse=True)
def telemetry_off(tmp_path_factory, monkeypatch):
    """Every Rerun process of these tests runs with analytics and tracing telemetry off."""
    config_home = tmp_path_factory.mktemp('xdg_config')
    env = rerun_viewer.telemetry_off_env(config_home=config_home)
    for key in ('TELEMETRY_ENABLED', 'CI', 'XDG_CONFIG_HOME'):
        monkeypatch.setenv(key, env[key])
    assert (config_home / 'rerun' / 'analytics.json').read_text().count('false') >= 1
    return env


def rerun_cli(*args, env=None, check=True):
    result = subprocess.run(
        [rerun_viewer.rerun_executable(), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env or rerun_viewer.telemetry_off_env(),
    )
    if check:
        assert result.returncode == 0, result.stderr
    return result


def read_chunks(path, recording_id=None):
    """Return {entity path: [(is_static, RecordBatch), ...]} of one recording in an .rrd."""
    reader = RrdReader(path)
    stores = reader.recordings()
    store = (
        stores[0]
        if recording_id is None
        else next(s for s in stores if s.recording_id == recording_id)
    )
    out = {}
    for chunk in reader.stream(store=store).to_chunks():
        out.setdefault(chunk.entity_path, []).append((chunk.is_static, chunk.to_record_batch()))
    return out


def temporal(chunks, entity, column):
    """Return (sim_time ns, ros2_timestamp ns or None, values) of a temporal column, by time."""
    sims, stamps, values = [], [], []
    for static, batch in chunks[entity]:
        if static or column not in batch.schema.names:
            continue
        sims.append(batch.column('sim_time').cast(pa.int64()).to_numpy())
        if 'ros2_timestamp' in batch.schema.names:
            stamps.append(batch.column('ros2_timestamp').cast(pa.int64()).to_numpy())
        values.extend(batch.column(column).to_pylist())
    sim = np.concatenate(sims)
    order = np.argsort(sim, kind='stable')
    stamp = np.concatenate(stamps)[order] if stamps else None
    return sim[order], stamp, [values[i] for i in order]


def static_value(chunks, entity, column):
    for static, batch in chunks[entity]:
        if static and column in batch.schema.names:
            return batch.column(column).to_pylist()[0]
    raise KeyError(f'{entity}:{column}')


@pytest.fixture(scope='module')
def run():
    return synth_crash_run(0.1, name='paper_R0.1')


def test_run_recording_holds_scene_series_and_impact(tmp_path, run):
    path = rl.save_rrd([run], tmp_path / 'run.rrd')
    reader = RrdReader(path)
    (store,) = reader.recordings()
    assert store.application_id == 'crash_analysis'
    assert store.recording_id == rl.recording_id_for(run)
    assert len(reader.blueprints()) == 1
    chunks = read_chunks(path)
    for vid in ('audi', 'mazda'):
        for leaf in (
            'footprint',
            'label',
            'cg',
            'velocity',
            'trajectory',
            'footprint_trail',
            'footprint_at_contact',
        ):
            assert f'/vehicles/{vid}/{leaf}' in chunks
    for leaf in ('', '/impulse', '/contact_plane', '/contact_point', '/impulse_label'):
        assert f'/crash_analysis/impacts{leaf}' in chunks

    # Speeds in km/h, yaw rate in rad/s, the unit in the entity name.
    audi = run.track('audi')
    n = audi.stamp_ns.shape[0]
    sim, stamp, speed = temporal(chunks, '/plots/speed_kmh/audi', 'Scalars:scalars')
    assert len(speed) == n
    np.testing.assert_array_equal(stamp, audi.stamp_ns)
    np.testing.assert_array_equal(sim, audi.stamp_ns - START_NS)
    np.testing.assert_allclose(np.ravel(speed), np.hypot(*audi.velocity_mps.T) * 3.6)
    _, _, yaw_rate = temporal(chunks, '/plots/yaw_rate_rad_s/mazda', 'Scalars:scalars')
    np.testing.assert_allclose(np.ravel(yaw_rate), run.track('mazda').yaw_rate_rad_s)

    # Footprints: one closed 5-point outline per sample, in world coordinates; the name is on
    # a label of its own.
    _, _, strips = temporal(chunks, '/vehicles/audi/footprint', 'LineStrips2D:strips')
    assert len(strips) == n and all(len(s) == 1 and len(s[0]) == 5 for s in strips)
    np.testing.assert_allclose(np.array(strips[-1][0]), footprint_corners_m(audi)[-1], atol=1e-5)
    assert static_value(chunks, '/vehicles/audi/label', 'Points2D:labels') == ['audi']
    colors = {
        vid: static_value(chunks, f'/vehicles/{vid}/footprint', 'LineStrips2D:colors')
        for vid in ('audi', 'mazda')
    }
    assert colors['audi'] != colors['mazda']

    # Velocity arrows at the CG, scaled by velocity_arrow_s.
    _, _, vectors = temporal(chunks, '/vehicles/mazda/velocity', 'Arrows2D:vectors')
    np.testing.assert_allclose(
        np.array(vectors[0][0]),
        run.track('mazda').velocity_mps[0] * rl.RecordingStyle().velocity_arrow_s,
        rtol=1e-6,
    )

    # Delta-V steps from 0 to the impact's value (km/h) at the contact instant.
    imp = run.impacts[0]
    sim, _, dv = temporal(chunks, '/plots/delta_v_kmh/mazda', 'Scalars:scalars')
    dv = np.ravel(dv)
    before = sim < imp.stamp_ns - START_NS
    assert np.all(dv[before] == 0)
    np.testing.assert_allclose(dv[~before], imp.delta_v_magnitude_mps[1] * 3.6, rtol=1e-6)

    # The impact: an INFO event at the contact instant, key numbers first, and a DEBUG row of
    # details; the impulse arrow starts at the impulse point.
    sim, stamp, text = temporal(chunks, '/crash_analysis/impacts', 'TextLog:text')
    assert list(stamp) == [imp.stamp_ns] * 2 and list(sim) == [imp.stamp_ns - START_NS] * 2
    _, _, levels = temporal(chunks, '/crash_analysis/impacts', 'TextLog:level')
    assert [lv[0] for lv in levels] == ['INFO', 'DEBUG']
    p_kns = math.hypot(*imp.impulse_ns) / 1e3
    dv_kmh = imp.delta_v_magnitude_mps * 3.6
    assert text[0][0].startswith(
        f'impact 0 audi-mazda at 2025-12-06T05:46:41.500Z: delta-V {dv_kmh[0]:.1f} / '
        f'{dv_kmh[1]:.1f} km/h, P {p_kns:.1f} kN*s'
    ), text[0][0]
    assert 'e = 0.1' in text[1][0] and 'after: audi' in text[1][0]
    _, _, origins = temporal(chunks, '/crash_analysis/impacts/impulse', 'Arrows2D:origins')
    np.testing.assert_allclose(origins[0][0], imp.point_m, rtol=1e-6)
    _, _, plane = temporal(chunks, '/crash_analysis/impacts/contact_plane', 'LineStrips2D:strips')
    seg = np.array(plane[0][0])
    np.testing.assert_allclose(seg.mean(0), imp.point_m, atol=1e-5)
    assert abs((seg[1] - seg[0]) @ imp.normal) < 1e-5  # along the tangent

    # Run parameters and name as recording properties.
    assert static_value(chunks, '/__properties', 'RecordingInfo:name') == ['paper_R0.1']
    assert static_value(chunks, '/__properties/run', 'restitution') == ['0.1']


def test_recording_verifies_and_two_builds_compare_equal(tmp_path, run):
    a = rl.save_rrd([run], tmp_path / 'a.rrd')
    b = rl.save_rrd([synth_crash_run(0.1, name='paper_R0.1')], tmp_path / 'b.rrd')
    rerun_cli('rrd', 'verify', a)
    rerun_cli('rrd', 'compare', a, b)
    other = rl.save_rrd([synth_crash_run(0.05, name='paper_R0.1')], tmp_path / 'c.rrd')
    assert rerun_cli('rrd', 'compare', a, other, check=False).returncode != 0
    assert rl.recording_id_for(run) != rl.recording_id_for(synth_crash_run(0.05))


def test_comparison_recording_overlays_runs_on_sim_time(tmp_path):
    runs = [synth_crash_run(r, name=f'R{r:g}') for r in (0.1, 0.05, 0.01)]
    path = rl.save_rrd(runs, tmp_path / 'cmp.rrd')
    rerun_cli('rrd', 'verify', path)
    reader = RrdReader(path)
    ids = {s.recording_id for s in reader.recordings()}
    assert ids == {rl.recording_id_for(r) for r in runs} | {rl.comparison_recording_id(runs)}
    assert {s.application_id for s in reader.recordings()} == {'crash_analysis'}
    chunks = read_chunks(path, rl.comparison_recording_id(runs))
    for r in runs:
        key = rl.entity_key(r.name)
        assert f'/runs/{key}/vehicles/audi/footprint' in chunks
        assert f'/runs/{key}/crash_analysis/impacts/impulse' in chunks
        sim, stamp, speed = temporal(chunks, f'/plots/speed_kmh/{key}/audi', 'Scalars:scalars')
        assert stamp is None  # the overlay lives on sim_time only
        np.testing.assert_array_equal(sim, r.track('audi').stamp_ns - r.start_ns)
        np.testing.assert_allclose(np.ravel(speed), r.track('audi').speed_mps * 3.6)
        name = static_value(chunks, f'/plots/speed_kmh/{key}/audi', 'SeriesLines:names')
        assert name == [f'audi {r.name}']
    # Runs are told apart: the post-impact speeds differ between restitution values.
    finals = [
        temporal(chunks, f'/plots/speed_kmh/{rl.entity_key(r.name)}/mazda', 'Scalars:scalars')[2]
        for r in runs
    ]
    k = int((runs[0].impacts[0].stamp_ns - START_NS) / 1e7) + 2
    assert len({round(f[k][0], 6) for f in finals}) == 3
    # Each run's own recording is there, with entity paths shaped like the topics.
    own = read_chunks(path, rl.recording_id_for(runs[1]))
    assert '/vehicles/mazda/footprint' in own and '/runs' not in own


def test_recording_built_from_mcap(tmp_path):
    run = synth_crash_run(0.05, rate_hz=50.0)
    mcap_path = write_run_mcap(run, tmp_path / 'paper_R0.05.mcap')
    back = run_from_recording(mcap_path)
    path = rl.save_rrd([back], tmp_path / 'from_mcap.rrd')
    rerun_cli('rrd', 'verify', path)
    chunks = read_chunks(path)
    _, stamp, speed = temporal(chunks, '/plots/speed_kmh/mazda', 'Scalars:scalars')
    np.testing.assert_array_equal(stamp, run.track('mazda').stamp_ns)
    np.testing.assert_allclose(np.ravel(speed), run.track('mazda').speed_mps * 3.6)
    _, _, text = temporal(chunks, '/crash_analysis/impacts', 'TextLog:text')
    assert 'e = 0.05' in text[1][0]
    assert static_value(chunks, '/__properties/run', 'restitution') == ['0.05']
    # Same run from MCAP and from memory: identical recordings.
    direct = rl.save_rrd([run], tmp_path / 'direct.rrd')
    assert rl.recording_id_for(back) == rl.recording_id_for(run)
    rerun_cli('rrd', 'compare', path, direct)


def test_live_logger_decimates_and_keeps_impacts(tmp_path, run):
    path = tmp_path / 'live.rrd'
    with LiveRerunLogger('live', rrd_path=path, max_rate_hz=10.0) as live:
        live.set_footprint('audi', length_m=5.06, width_m=1.89)
        for k in range(200):  # 2 s at 100 Hz
            ns = START_NS + k * 10_000_000
            live.log_state('audi', ns, k * 0.1, 0.0, 0.0, 10.0, 0.0, 0.0)
            live.log_state('mazda', ns, 50 - k * 0.1, 1.0, math.pi, -10.0, 0.0, 0.1)
        live.log_impact(run.impacts[0])
    assert live.states_logged == 40 and live.states_dropped == 360
    rerun_cli('rrd', 'verify', path)
    chunks = read_chunks(path)
    sim, stamp, speed = temporal(chunks, '/plots/speed_kmh/audi', 'Scalars:scalars')
    assert len(speed) == 20
    assert speed[0] == [pytest.approx(36.0)]  # 10 m/s in km/h
    assert np.all(np.diff(sim) == 100_000_000)  # 10 Hz
    assert stamp[0] == START_NS
    _, _, strips = temporal(chunks, '/vehicles/audi/footprint', 'LineStrips2D:strips')
    xs = np.array(strips[0][0])[:, 0]
    assert xs.max() - xs.min() == pytest.approx(5.06, abs=1e-5)
    _, _, text = temporal(chunks, '/crash_analysis/impacts', 'TextLog:text')
    _, _, levels = temporal(chunks, '/crash_analysis/impacts', 'TextLog:level')
    assert len(text) == 2 and text[0][0].startswith('impact 0 audi-mazda at ')
    assert [lv[0] for lv in levels] == ['INFO', 'DEBUG']
    # The live view marks what the recordings mark: outlines at contact, the impact instant.
    assert static_value(chunks, '/vehicles/audi/footprint_at_contact', 'LineStrips2D:strips')
    sim, _, marks = temporal(chunks, '/plots/speed_kmh/_impact', 'Scalars:scalars')
    assert set(sim) == {run.impacts[0].stamp_ns - START_NS}
    assert min(np.ravel(marks)) == 0.0 and max(np.ravel(marks)) >= 36.0
    assert '/scene/grid/major' in chunks and '/vehicles/mazda/label' in chunks


def test_live_logger_needs_exactly_one_sink(tmp_path):
    with pytest.raises(ValueError, match='exactly one sink'):
        LiveRerunLogger('x')
    with pytest.raises(ValueError, match='exactly one sink'):
        LiveRerunLogger('x', url='rerun+http://127.0.0.1:1/proxy', rrd_path=tmp_path / 'a')
    with pytest.raises(ValueError, match='max_rate_hz must be > 0, got 0'):
        LiveRerunLogger('x', rrd_path=tmp_path / 'a.rrd', max_rate_hz=0)


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def test_live_logger_serves_with_bounded_memory():
    port = free_port()
    live = LiveRerunLogger('served', serve=True, server_memory_limit='64MiB', grpc_port=port)
    try:
        assert live.serve_url == f'rerun+http://127.0.0.1:{port}/proxy'
        assert live.log_state('audi', START_NS, 0, 0, 0, 1, 0, 0)
    finally:
        live.close()


def test_telemetry_off_env_and_viewer_env(tmp_path):
    env = rerun_viewer.viewer_env(
        {'PATH': '/usr/bin'}, config_home=tmp_path / 'cfg', runtime_dir=tmp_path / 'run'
    )
    assert env['TELEMETRY_ENABLED'] == 'false' and env['CI']
    assert env['XDG_CONFIG_HOME'] == str(tmp_path / 'cfg')
    assert env['WGPU_BACKEND'] == 'vulkan'
    assert (tmp_path / 'run').stat().st_mode & 0o777 == 0o700
    config = rerun_cli('analytics', 'config', env=env).stdout
    assert '"analytics_enabled": false' in config


def test_rerun_version_is_the_one_this_module_targets():
    assert rr.__version__.startswith('0.41')


def test_live_logger_streams_to_a_running_viewer_process(telemetry_off):
    # `rerun --test-receive` is the viewer's ingest without a window: it exits 0 once it has
    # received messages (and fails if it receives none).
    port = free_port()
    viewer = subprocess.Popen(
        [
            rerun_viewer.rerun_executable(),
            '--test-receive',
            '--port',
            str(port),
            '--memory-limit',
            '100MB',
        ],
        env=telemetry_off,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        live = LiveRerunLogger(
            'live-grpc', url=f'rerun+http://127.0.0.1:{port}/proxy', max_rate_hz=20.0
        )
        for k in range(100):
            live.log_state('audi', START_NS + k * 10_000_000, k * 0.1, 0, 0, 10, 0, 0)
        live.close()
        _, err = viewer.communicate(timeout=60)
    finally:
        if viewer.poll() is None:
            viewer.kill()
            viewer.wait()
    assert viewer.returncode == 0, err[-2000:]
    assert 'Received first message' in err
    assert live.states_logged == 20


def blueprint_view_names(path):
    """Return the display names of the views in an .rrd's default blueprint."""
    reader = RrdReader(path)
    names = []
    for chunk in reader.stream(store=reader.blueprints()[0]).to_chunks():
        batch = chunk.to_record_batch()
        if 'ViewBlueprint:display_name' in batch.schema.names:
            names += [v[0] for v in batch.column('ViewBlueprint:display_name').to_pylist()]
    return names


def test_the_plots_and_the_scene_name_their_units(tmp_path, run):
    path = rl.save_rrd([run], tmp_path / 'run.rrd')
    names = blueprint_view_names(path)
    assert {'Speed (km/h)', 'Yaw rate (rad/s)', 'Delta-V (km/h)'} <= set(names)
    assert 'Scene (world frame, m; grid 1 m, major lines 5 m)' in names
    chunks = read_chunks(path)
    assert not [e for e in chunks if e.startswith(('/plots/speed/', '/plots/delta_v/'))]


def test_a_metric_grid_covers_the_scene_with_labelled_major_lines(tmp_path, run):
    path = rl.save_rrd([run], tmp_path / 'run.rrd')
    chunks = read_chunks(path)
    minor = static_value(chunks, '/scene/grid/minor', 'LineStrips2D:strips')
    major = static_value(chunks, '/scene/grid/major', 'LineStrips2D:strips')
    xs_minor = sorted({round(s[0][0], 6) for s in minor if s[0][0] == s[1][0]})
    xs_major = sorted({round(s[0][0], 6) for s in major if s[0][0] == s[1][0]})
    assert np.allclose(np.diff(sorted(xs_minor + xs_major)), 1.0)
    assert np.allclose(np.diff(xs_major), 5.0) and all(x % 5 == 0 for x in xs_major)
    # The grid covers every vehicle position from just before the impact on.
    x0, x1, y0, y1 = rl.scene_bounds_m([run])
    ys_major = [s[0][1] for s in major if s[0][1] == s[1][1]]
    assert min(xs_major) <= x0 and max(xs_major) >= x1
    assert min(ys_major) <= y0 and max(ys_major) >= y1
    labels = static_value(chunks, '/scene/grid/labels', 'Points2D:labels')
    assert 'x 0 m' in labels and 'y 0 m' in labels and 'x 5 m' in labels
    assert '/scene' in chunks  # the y-up transform: the grid is drawn like the vehicles


def test_the_outlines_at_contact_are_bold_static_and_apart_from_the_faint_trail(tmp_path, run):
    path = rl.save_rrd([run], tmp_path / 'run.rrd')
    chunks = read_chunks(path)
    imp = run.impacts[0]
    style = rl.RecordingStyle()
    for vid in ('audi', 'mazda'):
        track = run.track(vid)
        entity = f'/vehicles/{vid}/footprint_at_contact'
        assert all(static for static, _ in chunks[entity])
        (outline,) = static_value(chunks, entity, 'LineStrips2D:strips')
        # The synthetic run has a sample at the contact instant: the outline is that sample's.
        k = int(np.searchsorted(track.stamp_ns, imp.stamp_ns))
        assert track.stamp_ns[k] == imp.stamp_ns
        np.testing.assert_allclose(np.array(outline), footprint_corners_m(track)[k], atol=1e-5)
        (contact_radius,) = static_value(chunks, entity, 'LineStrips2D:radii')
        (trail_radius,) = static_value(
            chunks, f'/vehicles/{vid}/footprint_trail', 'LineStrips2D:radii'
        )
        assert contact_radius > trail_radius and contact_radius >= style.footprint_radius_m
        (contact_rgba,) = static_value(chunks, entity, 'LineStrips2D:colors')
        (trail_rgba,) = static_value(
            chunks, f'/vehicles/{vid}/footprint_trail', 'LineStrips2D:colors'
        )
        assert contact_rgba & 0xFF == 0xFF and trail_rgba & 0xFF < 0x80  # opaque vs faint
        assert contact_rgba >> 8 != trail_rgba >> 8  # and another colour
    assert '/crash_analysis/impacts/footprints_at_contact' not in chunks


def test_every_plot_marks_the_impact_instant(tmp_path, run):
    path = rl.save_rrd([run], tmp_path / 'run.rrd')
    chunks = read_chunks(path)
    imp = run.impacts[0]
    for quantity, lo, hi in (
        ('speed_kmh', 0.0, max(t.speed_mps.max() for t in run.tracks) * 3.6),
        ('yaw_rate_rad_s', min(0, min(t.yaw_rate_rad_s.min() for t in run.tracks)), None),
        ('delta_v_kmh', 0.0, imp.delta_v_magnitude_mps.max() * 3.6),
    ):
        entity = f'/plots/{quantity}/_impact'
        sim, stamp, values = temporal(chunks, entity, 'Scalars:scalars')
        assert set(stamp) == {imp.stamp_ns} and set(sim) == {imp.stamp_ns - START_NS}
        values = np.ravel(values)
        assert values.min() == pytest.approx(lo, abs=1e-9)
        if hi is not None:
            assert values.max() == pytest.approx(hi, rel=1e-6)
        assert static_value(chunks, entity, 'SeriesPoints:names') == ['impact']


def boxes_cross(anchor, size, a, b):
    """Return whether segment a-b meets the label box hanging below `anchor` (slab test)."""
    lo = np.array([anchor[0] - size.width_m / 2, anchor[1] - size.gap_m - size.height_m])
    hi = np.array([anchor[0] + size.width_m / 2, anchor[1] - size.gap_m])
    a, d = np.asarray(a, float), np.asarray(b, float) - np.asarray(a, float)
    t0, t1 = 0.0, 1.0
    for k in (0, 1):
        if abs(d[k]) < 1e-12:
            if not lo[k] <= a[k] <= hi[k]:
                return False
            continue
        ta, tb = sorted(((lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]))
        t0, t1 = max(t0, ta), min(t1, tb)
    return t0 <= t1


def test_labels_keep_off_the_impulse_arrow_and_the_contact_plane(tmp_path, run):
    path = rl.save_rrd([run], tmp_path / 'run.rrd')
    chunks = read_chunks(path)
    imp = run.impacts[0]
    style = rl.RecordingStyle()
    scale = scene.metres_per_px(
        scene.view_extent_m(rl.scene_bounds_m([run]), style.scene_view_px), style.scene_view_px
    )
    # The lines as drawn, read back from the recording.
    (shaft,) = temporal(chunks, '/crash_analysis/impacts/impulse', 'Arrows2D:vectors')[2]
    tail = np.array(
        temporal(chunks, '/crash_analysis/impacts/impulse', 'Arrows2D:origins')[2][0][0]
    )
    head = tail + np.array(shaft[0])
    (plane,) = temporal(chunks, '/crash_analysis/impacts/contact_plane', 'LineStrips2D:strips')[2]
    lines = [(tail, head), tuple(np.array(plane[0]))]
    for vid in ('audi', 'mazda'):
        sim, _, anchors = temporal(chunks, f'/vehicles/{vid}/label', 'Points2D:positions')
        size = scene.label_size(vid, scale)
        after = sim >= imp.stamp_ns - START_NS
        assert after.any()
        for anchor in np.array([a[0] for a in anchors])[after]:
            assert not any(boxes_cross(anchor, size, a, b) for a, b in lines), (vid, anchor)
    (anchor,) = temporal(chunks, '/crash_analysis/impacts/impulse_label', 'Points2D:positions')[2]
    (text,) = temporal(chunks, '/crash_analysis/impacts/impulse_label', 'Points2D:labels')[2]
    assert text == [f'P {math.hypot(*imp.impulse_ns) / 1e3:.1f} kN*s']
    size = scene.label_size(text[0], scale)
    assert not any(boxes_cross(anchor[0], size, a, b) for a, b in lines)
    # At the tail's end: behind it, within a label's width of it.
    assert np.hypot(*(np.array(anchor[0]) - tail)) < size.width_m
    assert (np.array(anchor[0]) - tail) @ (head - tail) < 0


def hls_of(rgba):
    """Return (hue, lightness, saturation) in [0, 1] of a packed RGBA colour."""
    r, g, b = ((rgba >> s) & 0xFF for s in (24, 16, 8))
    return colorsys.rgb_to_hls(r / 255, g / 255, b / 255)


def test_each_run_of_a_comparison_has_its_hue_and_a_legend(tmp_path):
    runs = [synth_crash_run(r, name=f'R{r:g}') for r in (0.1, 0.05, 0.01)]
    path = rl.save_rrd(runs, tmp_path / 'cmp.rrd', runs_too=False, compare=True)
    chunks = read_chunks(path)
    hues = []
    for r in runs:
        key = rl.entity_key(r.name)
        hls = [
            hls_of(
                static_value(chunks, f'/runs/{key}/vehicles/{v}/footprint', 'LineStrips2D:colors')[
                    0
                ]
            )
            for v in ('audi', 'mazda')
        ]
        # One hue family per run (hue within a few degrees), the vehicles apart in lightness.
        assert abs(hls[0][0] - hls[1][0]) * 360 < 5 and abs(hls[0][1] - hls[1][1]) > 0.2
        hues.append(hls[0][0] * 360)
    gaps = [abs((a - b + 180) % 360 - 180) for a, b in itertools.combinations(hues, 2)]
    assert min(gaps) > 60, hues
    # The legend names every run's vehicles in their colours; only the first run's vehicles are
    # named in the scene itself, and each run's impulse label carries its name.
    labels = static_value(chunks, '/scene/legend', 'Points2D:labels')
    assert [label.split(':')[0] for label in labels] == [
        f'{vid} {r.name}' for r in runs for vid in ('audi', 'mazda')
    ]
    assert '/runs/R0.1/vehicles/audi/label' in chunks
    assert '/runs/R0.05/vehicles/audi/label' not in chunks
    positions = []
    for r in runs:
        entity = f'/runs/{rl.entity_key(r.name)}/crash_analysis/impacts/impulse_label'
        (text,) = temporal(chunks, entity, 'Points2D:labels')[2]
        assert text[0].startswith(f'{r.name}: P ')
        positions.append(temporal(chunks, entity, 'Points2D:positions')[2][0][0])
    # Stacked, not on top of each other.
    assert len({round(p[1], 3) for p in positions}) == 3
