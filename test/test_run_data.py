"""Tests of crash_analysis.run_data, and the synthetic runs / MCAP fixtures the Rerun tests use.

`synth_crash_run` makes a plausible oblique frontal crash in the spirit of the paper (Audi A8,
2300 kg, 54 km/h vs Mazda 6, 1750 kg, 43 km/h): straight approach, one impact solved here with
a smooth (normal-only) impulse, then a run-out to rest at constant friction deceleration.
`write_run_mcap` writes a run with the project's message schemas through
crash_analysis.recording.BagWriter.
"""

import math
from pathlib import Path
import sys

from mcap.records import Schema
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest


REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from crash_analysis.run_data import (  # noqa: E402
    decode_vehicle_states,
    footprint_corners_m,
    ImpactMarker,
    run_from_recording,
    RunData,
    VehicleTrack,
)


MSG_DIR = REPO / 'msg_defs' / 'msg'
DELIMITER = '=' * 80
EXTERNAL_DEFS = {
    'std_msgs/Header': 'builtin_interfaces/Time stamp\nstring frame_id\n',
    'builtin_interfaces/Time': 'int32 sec\nuint32 nanosec\n',
    'geometry_msgs/Point': 'float64 x\nfloat64 y\nfloat64 z\n',
    'geometry_msgs/Vector3': 'float64 x\nfloat64 y\nfloat64 z\n',
}
PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
STATE_TYPE = 'crash_analysis_msgs/msg/VehicleState'
PROPERTIES_TYPE = 'crash_analysis_msgs/msg/VehicleProperties'
IMPACT_TYPE = 'crash_analysis_msgs/msg/ImpactResult'


def _text(short: str) -> str:
    if short in EXTERNAL_DEFS:
        return EXTERNAL_DEFS[short]
    package, name = short.split('/')
    assert package == 'crash_analysis_msgs', short
    return (MSG_DIR / f'{name}.msg').read_text()


def _deps(text: str, package: str) -> list[str]:
    found = set()
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = line.split()[0].split('[')[0]
        if field_type in PRIMITIVES:
            continue
        if '/' not in field_type:
            field_type = 'std_msgs/Header' if field_type == 'Header' else f'{package}/{field_type}'
        found.add(field_type)
    return sorted(found)


def definition(type_name: str) -> str:
    """Return the concatenated ros2msg text (short-form delimiters, as rosbag2 writes)."""
    package, _, name = type_name.split('/')
    seen: set[str] = set()

    def append(short: str) -> str:
        text = _text(short)
        out = text
        for dep in _deps(text, short.split('/')[0]):
            if dep not in seen:
                seen.add(dep)
                out += '\n' + DELIMITER + '\n' + f'MSG: {dep}\n' + append(dep)
        return out

    return append(f'{package}/{name}')


def encoder(type_name: str):
    return serialize_dynamic(type_name, definition(type_name))[type_name]


def decoder(type_name: str):
    schema = Schema(id=1, name=type_name, encoding='ros2msg', data=definition(type_name).encode())
    return DecoderFactory().decoder_for('cdr', schema)


# --- a synthetic crash ------------------------------------------------------------------------

AUDI = dict(vehicle_id='audi', mass=2300.0, yaw_inertia=4277.0, length=5.06, width=1.89)
MAZDA = dict(vehicle_id='mazda', mass=1750.0, yaw_inertia=2730.0, length=4.75, width=1.80)
START_NS = 1_765_000_000_000_000_000


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def synth_crash_run(restitution: float = 0.1, *, name: str | None = None,
                    rate_hz: float = 100.0, approach_s: float = 1.5,
                    friction_g: float = 0.7) -> RunData:
    """Return a plausible two-car oblique frontal crash (smooth model) with run-out to rest."""
    dt_ns = int(round(1e9 / rate_hz))
    t_impact_ns = START_NS + int(approach_s * 1e9)
    yaw_a, yaw_m = math.radians(-5.0), math.radians(190.0)
    v_a = 54 / 3.6 * np.array([math.cos(yaw_a), math.sin(yaw_a)])
    v_m = 43 / 3.6 * np.array([math.cos(yaw_m), math.sin(yaw_m)])
    pos_a = np.zeros(2)
    point = pos_a + _rot(yaw_a) @ np.array([AUDI['length'] / 2, AUDI['width'] / 2 - 0.35])
    # The Mazda's front face touches C 0.5 m inboard of its left front corner.
    pos_m = point - _rot(yaw_m) @ np.array([MAZDA['length'] / 2, MAZDA['width'] / 2 - 0.5])
    normal = np.array([math.cos(math.radians(18.0)), math.sin(math.radians(18.0))])
    r_a, r_m = point - pos_a, point - pos_m
    w_a = w_m = 0.0
    u = (v_m + np.array([-w_m * r_m[1], w_m * r_m[0]])) - (
        v_a + np.array([-w_a * r_a[1], w_a * r_a[0]]))
    un = float(u @ normal)
    assert un < 0, un
    k = (1 / AUDI['mass'] + 1 / MAZDA['mass'] + _cross(r_a, normal) ** 2 / AUDI['yaw_inertia']
         + _cross(r_m, normal) ** 2 / MAZDA['yaw_inertia'])
    pn = -(1 + restitution) * un / k
    impulse = pn * normal  # on the Mazda (vehicle 2)
    post = {
        'audi': (v_a - impulse / AUDI['mass'], w_a - _cross(r_a, impulse) / AUDI['yaw_inertia']),
        'mazda': (v_m + impulse / MAZDA['mass'],
                  w_m + _cross(r_m, impulse) / MAZDA['yaw_inertia']),
    }
    e_before = 0.5 * (AUDI['mass'] * v_a @ v_a + MAZDA['mass'] * v_m @ v_m)
    e_after = sum(0.5 * (spec['mass'] * post[spec['vehicle_id']][0] @ post[spec['vehicle_id']][0]
                         + spec['yaw_inertia'] * post[spec['vehicle_id']][1] ** 2)
                  for spec in (AUDI, MAZDA))
    tracks = []
    for spec, p0, yaw0, v0 in ((AUDI, pos_a, yaw_a, v_a), (MAZDA, pos_m, yaw_m, v_m)):
        v1, w1 = post[spec['vehicle_id']]
        decel = friction_g * 9.81
        stop_s = float(np.hypot(*v1)) / decel
        n_pre = int(approach_s * rate_hz)
        n_post = int(math.ceil((stop_s + 0.5) * rate_hz))
        t_pre = (np.arange(-n_pre, 0) * dt_ns) / 1e9
        t_post = (np.arange(0, n_post + 1) * dt_ns) / 1e9
        pre_pos = p0 + t_pre[:, None] * v0
        pre_yaw = np.full(n_pre, yaw0)
        pre_vel = np.repeat(v0[None, :], n_pre, 0)
        tau = np.minimum(t_post, stop_s)
        frac = 1 - tau / stop_s  # speed and yaw rate fall linearly to 0 at stop_s
        direction = v1 / np.hypot(*v1)
        travelled = np.hypot(*v1) * (tau - tau ** 2 / (2 * stop_s))
        post_pos = p0 + travelled[:, None] * direction
        post_yaw = yaw0 + w1 * (tau - tau ** 2 / (2 * stop_s))
        post_vel = frac[:, None] * v1
        stamps = t_impact_ns + np.concatenate([np.arange(-n_pre, 0), np.arange(0, n_post + 1)]
                                              ) * dt_ns
        tracks.append(VehicleTrack(
            spec['vehicle_id'], spec['length'], spec['width'], math.nan, math.nan,
            stamps.astype(np.int64), np.concatenate([pre_pos, post_pos]),
            np.concatenate([pre_yaw, post_yaw]), np.concatenate([pre_vel, post_vel]),
            np.concatenate([np.full(n_pre, 0.0), w1 * frac]),
            mass_kg=spec['mass'], yaw_inertia_kg_m2=spec['yaw_inertia']))
    dv = np.array([post['audi'][0] - v_a, post['mazda'][0] - v_m])
    pdof = []
    for yaw, d in zip((yaw_a, yaw_m), dv, strict=True):
        body = _rot(yaw).T @ -d  # PDOF: where the force comes from, 0 = frontal, CCW positive
        pdof.append(math.degrees(math.atan2(body[1], body[0])))
    impact = ImpactMarker(
        stamp_ns=t_impact_ns, vehicle_ids=('audi', 'mazda'), point_m=point, normal=normal,
        impulse_ns=impulse, normal_impulse_ns=pn, tangential_impulse_ns=0.0, model='smooth',
        regime='smooth', restitution=restitution, delta_v_mps=dv,
        delta_v_magnitude_mps=np.hypot(dv[:, 0], dv[:, 1]), pdof_deg=np.array(pdof),
        post_velocity_mps=np.array([post['audi'][0], post['mazda'][0]]),
        post_yaw_rate_rad_s=np.array([post['audi'][1], post['mazda'][1]]),
        energy_dissipated_j=float(e_before - e_after),
        pre_velocity_mps=np.array([v_a, v_m]), pre_yaw_rate_rad_s=np.zeros(2))
    return RunData(name=name or f'paper_R{restitution:g}', start_ns=START_NS,
                   tracks=tuple(tracks), impacts=(impact,),
                   properties={'model': 'smooth', 'restitution': f'{restitution:g}',
                               'scenario': 'synthetic oblique frontal (paper-like)'})


# --- writing a run as MCAP --------------------------------------------------------------------

def _stamp(ns: int) -> dict:
    return {'sec': int(ns // 1_000_000_000), 'nanosec': int(ns % 1_000_000_000)}


def state_dict(vehicle_id: str, ns: int, x, y, yaw, vx, vy, w, frame_id='world') -> dict:
    return {'header': {'stamp': _stamp(ns), 'frame_id': frame_id}, 'vehicle_id': vehicle_id,
            'x': float(x), 'y': float(y), 'yaw': float(yaw), 'vx': float(vx), 'vy': float(vy),
            'yaw_rate': float(w)}


def planar_dict(x, y, yaw, vx, vy, w) -> dict:
    return {'x': float(x), 'y': float(y), 'yaw': float(yaw), 'vx': float(vx), 'vy': float(vy),
            'yaw_rate': float(w)}


def _vec(v) -> dict:
    return {'x': float(v[0]), 'y': float(v[1]), 'z': 0.0}


def impact_dict(run: RunData, imp: ImpactMarker) -> dict:
    vehicles = []
    for k, vid in enumerate(imp.vehicle_ids):
        track = run.track(vid)
        i = int(np.searchsorted(track.stamp_ns, imp.stamp_ns))
        x, y = track.position_m[i]
        yaw = track.yaw_rad[i]
        pre = planar_dict(x, y, yaw, *imp.pre_velocity_mps[k], imp.pre_yaw_rate_rad_s[k])
        post = planar_dict(x, y, yaw, *imp.post_velocity_mps[k], imp.post_yaw_rate_rad_s[k])
        vehicles.append({
            'vehicle_id': vid, 'pre_impact': pre, 'post_impact': post,
            'lever_arm': _vec(imp.point_m - track.position_m[i]),
            'delta_v': _vec(imp.delta_v_mps[k]),
            'delta_v_magnitude': float(imp.delta_v_magnitude_mps[k]),
            'pdof': float(imp.pdof_deg[k]), 'pdof_clock': 12,
            'delta_yaw_rate': float(imp.post_yaw_rate_rad_s[k] - imp.pre_yaw_rate_rad_s[k]),
            'ees': 0.0, 'kinetic_energy_before': 0.0, 'kinetic_energy_after': 0.0,
            'fixed': False})
    return {
        'header': {'stamp': _stamp(imp.stamp_ns), 'frame_id': 'world'},
        'impact_index': 0, 'episode': 0, 'model': imp.model, 'convention': 'world',
        'regime': imp.regime, 'restitution': imp.restitution, 'friction': 0.0,
        'impulse_ratio': 0.0, 'critical_impulse_ratio': 0.0,
        'contact_point': _vec(imp.point_m), 'first_contact_point': _vec(imp.point_m),
        'contact_normal': _vec(imp.normal), 'contact_feature': 'corner_of_1_on_side_of_2',
        'impulse': _vec(imp.impulse_ns), 'normal_impulse': imp.normal_impulse_ns,
        'tangential_impulse': imp.tangential_impulse_ns,
        'relative_normal_velocity_before': 0.0, 'relative_tangential_velocity_before': 0.0,
        'relative_normal_velocity_after': 0.0, 'relative_tangential_velocity_after': 0.0,
        'vehicle_1': vehicles[0], 'vehicle_2': vehicles[1],
        'kinetic_energy_before': 0.0, 'kinetic_energy_after': 0.0,
        'energy_dissipated': imp.energy_dissipated_j, 'energy_dissipated_normal': 0.0,
        'energy_dissipated_tangential': 0.0, 'linear_momentum_residual': 0.0,
        'angular_momentum_residual': 0.0, 'energy_residual': 0.0, 'solve_time': 0.0,
        'warnings': []}


def write_run_mcap(run: RunData, path: Path, *, metadata: dict | None = None,
                   **bag_options) -> Path:
    """Write `run` as the project's rosbag2-dialect MCAP (states, properties, impacts).

    `bag_options` go to BagWriter (compression, chunk_size_bytes).
    """
    from crash_analysis.recording import BagWriter

    enc_state, enc_props, enc_impact = (encoder(t) for t in
                                        (STATE_TYPE, PROPERTIES_TYPE, IMPACT_TYPE))
    with BagWriter(path, fsync=False, **bag_options) as bag:
        for track in run.tracks:
            bag.add_topic(f'/vehicles/{track.vehicle_id}/properties', PROPERTIES_TYPE,
                          definition=definition(PROPERTIES_TYPE))
            bag.add_topic(f'/vehicles/{track.vehicle_id}/state', STATE_TYPE,
                          definition=definition(STATE_TYPE))
        bag.add_topic('/crash_analysis/impacts', IMPACT_TYPE, definition=definition(IMPACT_TYPE))
        for track in run.tracks:
            props = {'vehicle_id': track.vehicle_id, 'mass': track.mass_kg,
                     'yaw_inertia': track.yaw_inertia_kg_m2, 'length': track.length_m,
                     'width': track.width_m, 'cg_to_front': track.cg_to_front_m,
                     'cg_to_left': track.cg_to_left_m}
            bag.write(f'/vehicles/{track.vehicle_id}/properties', enc_props(props),
                      log_time_ns=run.start_ns, publish_time_ns=run.start_ns)
        events = []
        for track in run.tracks:
            for i in range(track.stamp_ns.shape[0]):
                events.append((int(track.stamp_ns[i]), 0, track, i))
        for imp in run.impacts:
            events.append((imp.stamp_ns, 1, imp, 0))
        events.sort(key=lambda e: (e[0], e[1]))
        for ns, kind, obj, i in events:
            if kind == 0:
                msg = state_dict(obj.vehicle_id, ns, *obj.position_m[i], obj.yaw_rad[i],
                                 *obj.velocity_mps[i], obj.yaw_rate_rad_s[i])
                bag.write(f'/vehicles/{obj.vehicle_id}/state', enc_state(msg),
                          log_time_ns=ns, publish_time_ns=ns)
            else:
                bag.write('/crash_analysis/impacts', enc_impact(impact_dict(run, obj)),
                          log_time_ns=ns, publish_time_ns=ns)
        bag.add_metadata('crash_analysis/run', metadata if metadata is not None
                         else dict(run.properties))
    return path


# --- tests ------------------------------------------------------------------------------------

def test_track_validates_shapes():
    with pytest.raises(ValueError, match=r'position_m must be an array of shape \(3, 2\)'):
        VehicleTrack('a', 4.0, 2.0, math.nan, math.nan, np.zeros(3, np.int64), np.zeros((3, 3)),
                     np.zeros(3), np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ValueError, match='footprint'):
        VehicleTrack('a', 0.0, 2.0, math.nan, math.nan, np.zeros(1, np.int64), np.zeros((1, 2)),
                     np.zeros(1), np.zeros((1, 2)), np.zeros(1))


def test_footprint_corners_rotate_with_yaw():
    # A 4 x 2 car at (10, 5) facing +y (yaw 90 deg): its front-left corner is at (9, 7).
    t = VehicleTrack('a', 4.0, 2.0, math.nan, math.nan, np.zeros(1, np.int64),
                     np.array([[10.0, 5.0]]), np.array([math.pi / 2]), np.zeros((1, 2)),
                     np.zeros(1))
    corners = footprint_corners_m(t)[0]
    np.testing.assert_allclose(corners[0], [9.0, 7.0], atol=1e-12)
    np.testing.assert_allclose(corners[0], corners[4])
    np.testing.assert_allclose(corners.mean(0)[0], 10.0 - 0.2, atol=1e-12)  # closed: 5 points
    # Off-centre CG: 3 m to the front means the rear edge is 1 m behind the CG.
    t2 = VehicleTrack('a', 4.0, 2.0, 3.0, 0.5, np.zeros(1, np.int64), np.zeros((1, 2)),
                      np.zeros(1), np.zeros((1, 2)), np.zeros(1))
    xs, ys = footprint_corners_m(t2)[0].T
    assert (xs.min(), xs.max(), ys.min(), ys.max()) == (-1.0, 3.0, -1.5, 0.5)


def test_synthetic_crash_conserves_momentum_and_dissipates_energy():
    run = synth_crash_run(0.1)
    imp = run.impacts[0]
    masses = np.array([AUDI['mass'], MAZDA['mass']])
    p_before = masses @ imp.pre_velocity_mps
    p_after = masses @ imp.post_velocity_mps
    np.testing.assert_allclose(p_after, p_before, rtol=1e-12)
    assert imp.energy_dissipated_j > 0
    for track in run.tracks:
        assert track.speed_mps[-1] == pytest.approx(0.0, abs=1e-9)  # at rest at the end
        assert np.all(np.diff(track.stamp_ns) > 0)


def test_decode_vehicle_states_matches_mcap_ros2():
    enc, dec = encoder(STATE_TYPE), decoder(STATE_TYPE)
    rng = np.random.default_rng(7)
    for frame_id, vid in (('world', 'audi'), ('map', 'mazda_6'), ('', 'x'), ('odom', '')):
        values = rng.normal(size=(50, 6)) * 100
        stamps = START_NS + rng.integers(0, 10**12, size=50)
        payloads = [enc(state_dict(vid, int(ns), *v, frame_id=frame_id))
                    for ns, v in zip(stamps, values, strict=True)]
        got = decode_vehicle_states(payloads)
        for i in (0, 17, 49):
            ref = dec(payloads[i])
            assert got['stamp_ns'][i] == ref.header.stamp.sec * 10**9 + ref.header.stamp.nanosec
            for name in ('x', 'y', 'yaw', 'vx', 'vy', 'yaw_rate'):
                assert got[name][i] == getattr(ref, name)
        np.testing.assert_array_equal(got['stamp_ns'], stamps)
        np.testing.assert_array_equal(got['yaw_rate'], values[:, 5])


def test_decode_vehicle_states_mixed_string_lengths_falls_back():
    enc = encoder(STATE_TYPE)
    # Same total size, different split of the two strings: the fast path must not be fooled.
    a = enc(state_dict('abcd', 5, 1, 2, 3, 4, 5, 6, frame_id='worl'))
    b = enc(state_dict('abc', 7, 9, 8, 7, 6, 5, 4, frame_id='world'))
    got = decode_vehicle_states([a, b])
    assert list(got['x']) == [1.0, 9.0]
    assert list(got['stamp_ns']) == [5, 7]
    with pytest.raises(ValueError, match='not a CDR payload'):
        decode_vehicle_states([b'\x07\x01\x00\x00' + bytes(60)])


def test_run_from_recording_round_trip(tmp_path):
    run = synth_crash_run(0.05, rate_hz=50.0)
    path = write_run_mcap(run, tmp_path / 'paper_R0.05.mcap')
    back = run_from_recording(path)
    assert back.name == 'paper_R0.05'
    assert back.start_ns == run.start_ns
    assert back.properties['restitution'] == '0.05'
    assert [t.vehicle_id for t in back.tracks] == ['audi', 'mazda']
    for got, want in zip(back.tracks, run.tracks, strict=True):
        np.testing.assert_array_equal(got.stamp_ns, want.stamp_ns)
        np.testing.assert_array_equal(got.position_m, want.position_m)
        np.testing.assert_array_equal(got.velocity_mps, want.velocity_mps)
        np.testing.assert_array_equal(got.yaw_rate_rad_s, want.yaw_rate_rad_s)
        assert (got.length_m, got.width_m, got.mass_kg) == (want.length_m, want.width_m,
                                                            want.mass_kg)
        assert math.isnan(got.cg_to_front_m)
        # The run-out after the impact is on the same state topic and must be kept.
        assert got.stamp_ns[-1] > run.impacts[0].stamp_ns + 5 * 10**8
    (imp,) = back.impacts
    want = run.impacts[0]
    assert imp.vehicle_ids == ('audi', 'mazda')
    assert imp.stamp_ns == want.stamp_ns and imp.model == 'smooth'
    np.testing.assert_allclose(imp.impulse_ns, want.impulse_ns)
    np.testing.assert_allclose(imp.post_velocity_mps, want.post_velocity_mps)
    np.testing.assert_allclose(imp.delta_v_magnitude_mps, want.delta_v_magnitude_mps)
    assert imp.energy_dissipated_j == pytest.approx(want.energy_dissipated_j)


def test_run_from_recording_refuses_truncated_file(tmp_path):
    from crash_analysis.recording import RecordingError

    path = write_run_mcap(synth_crash_run(0.1, rate_hz=20.0), tmp_path / 'r.mcap')
    data = path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError):
        run_from_recording(cut)


def test_run_data_imports_without_mcap_or_rerun():
    import ast

    tree = ast.parse((REPO / 'crash_analysis' / 'run_data.py').read_text())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    names = {a.name for n in top if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in top if isinstance(n, ast.ImportFrom)}
    assert not {m for m in names if m and m.split('.')[0] in ('mcap', 'mcap_ros2', 'rerun',
                                                               'rclpy')}


def test_decode_vehicle_states_reads_equal_layouts_in_one_pass(monkeypatch):
    import crash_analysis.run_data as run_data

    calls = []
    real = run_data._state_layout
    monkeypatch.setattr(run_data, '_state_layout', lambda p: calls.append(1) or real(p))
    enc = encoder(STATE_TYPE)
    payloads = [enc(state_dict('mazda', START_NS + k, k, -k, 0.5, 1, 2, 3)) for k in range(500)]
    got = decode_vehicle_states(payloads)
    assert len(calls) == 1  # the structured-dtype path, not one parse per payload
    np.testing.assert_array_equal(got['x'], np.arange(500.0))
    np.testing.assert_array_equal(got['stamp_ns'], START_NS + np.arange(500))


def test_run_from_recording_through_read_messages_agrees(tmp_path):
    from crash_analysis.recording import read_messages

    path = write_run_mcap(synth_crash_run(0.01, rate_hz=30.0), tmp_path / 'r.mcap')
    fast, generic = run_from_recording(path), run_from_recording(path, read_messages=read_messages)
    assert fast.properties == generic.properties and fast.start_ns == generic.start_ns
    for a, b in zip(fast.tracks, generic.tracks, strict=True):
        np.testing.assert_array_equal(a.stamp_ns, b.stamp_ns)
        np.testing.assert_array_equal(a.position_m, b.position_m)
    np.testing.assert_array_equal(fast.impacts[0].impulse_ns, generic.impacts[0].impulse_ns)


# --- the indexed reader (message indexes + numpy) against the generic paths -------------------

def assert_runs_identical(a: RunData, b: RunData) -> None:
    """Assert two RunData are equal field by field (arrays by dtype and value, NaN = NaN)."""
    import dataclasses

    def check(x, y, where):
        if isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray) and x.dtype == y.dtype, where
            np.testing.assert_array_equal(x, y, err_msg=where)
        elif dataclasses.is_dataclass(x):
            assert type(x) is type(y), where
            for f in dataclasses.fields(x):
                check(getattr(x, f.name), getattr(y, f.name), f'{where}.{f.name}')
        elif isinstance(x, tuple):
            assert isinstance(y, tuple) and len(x) == len(y), where
            for k, (u, v) in enumerate(zip(x, y, strict=True)):
                check(u, v, f'{where}[{k}]')
        elif isinstance(x, float) and math.isnan(x):
            assert isinstance(y, float) and math.isnan(y), where
        else:
            assert x == y, where

    check(a, b, 'run')


def _generic_runs(path: Path) -> tuple[RunData, RunData]:
    """Return the run through read_messages and through the single-pass mcap reader."""
    from crash_analysis.recording import read_messages, recording_info
    import crash_analysis.run_data as run_data

    info = recording_info(path)
    kinds = {t.topic: run_data._topic_kind(t.topic)[0] for t in info.topics}
    states = [t for t, k in kinds.items() if k == 'state']
    others = sorted(t for t, k in kinds.items() if k in ('properties', 'impacts'))
    unordered = run_data._read_unordered(str(path), path.stem, states, others,
                                         run_data._run_metadata(info.metadata))
    return run_from_recording(path, read_messages=read_messages), unordered


def _indexed_only(monkeypatch) -> list[int]:
    """Make a fallback to the generic reader fail; return the sizes of chunks walked whole."""
    import crash_analysis.run_data as run_data

    def refuse(*args, **kwargs):
        raise AssertionError('the indexed reader fell back to the generic one')
    monkeypatch.setattr(run_data, '_read_unordered', refuse)
    walked = []
    real_walk = run_data._walk_records

    def walk(data, start, stop):
        if start == 0 and stop == len(data):  # not a gap between indexed messages
            walked.append(stop)
        return real_walk(data, start, stop)
    monkeypatch.setattr(run_data, '_walk_records', walk)
    return walked


@pytest.mark.parametrize('compression', ['none', 'zstd', 'lz4'])
def test_indexed_read_equals_generic_paths(tmp_path, monkeypatch, compression):
    run = synth_crash_run(0.1, rate_hz=100.0)
    path = write_run_mcap(run, tmp_path / f'r_{compression}.mcap', compression=compression,
                          chunk_size_bytes=8192)
    from crash_analysis.recording import recording_info
    assert recording_info(path).chunk_count > 5
    assert {c.compression for c in _chunk_indexes(path)} == {
        '' if compression == 'none' else compression}
    via_read_messages, unordered = _generic_runs(path)
    with monkeypatch.context() as m:
        walked = _indexed_only(m)
        fast = run_from_recording(path)
    assert walked == []  # the message indexes were used, no chunk was walked record by record
    assert [t.vehicle_id for t in fast.tracks] == ['audi', 'mazda'] and len(fast.impacts) == 1
    assert fast.track('mazda').mass_kg == MAZDA['mass'] and fast.properties
    assert_runs_identical(fast, via_read_messages)
    assert_runs_identical(fast, unordered)
    assert_runs_identical(fast, run_from_recording(path, name=None))


def _chunk_indexes(path: Path):
    from mcap.reader import make_reader

    with open(path, 'rb') as f:
        return make_reader(f).get_summary().chunk_indexes


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_indexed_read_refuses_corrupt_chunk(tmp_path, compression):
    from crash_analysis.recording import RecordingError

    path = write_run_mcap(synth_crash_run(0.1, rate_hz=50.0), tmp_path / 'r.mcap',
                          compression=compression, chunk_size_bytes=8192)
    chunk = _chunk_indexes(path)[1]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 20] ^= 0x10  # inside the records
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match='recover'):
        run_from_recording(path)


def test_indexed_read_checks_message_indexes_against_the_chunk(tmp_path, monkeypatch):
    import struct

    path = write_run_mcap(synth_crash_run(0.1, rate_hz=50.0), tmp_path / 'r.mcap',
                          chunk_size_bytes=8192)
    want, _ = _generic_runs(path)
    data = bytearray(path.read_bytes())
    chunks = _chunk_indexes(path)
    # Chunk 1: one entry points 1 byte off. Chunk 2: an index record loses its last entry.
    # Chunk 3: a damaged index record header. All must read as if there were no index.
    at = min(chunks[1].message_index_offsets.values()) + 15 + 8
    (offset,) = struct.unpack_from('<Q', data, at)
    struct.pack_into('<Q', data, at, offset + 1)
    at = max(chunks[2].message_index_offsets.values())
    (size,) = struct.unpack_from('<I', data, at + 11)
    struct.pack_into('<QHI', data, at + 1, 6 + size - 16,
                     struct.unpack_from('<H', data, at + 9)[0], size - 16)
    data[min(chunks[3].message_index_offsets.values())] = 0x55
    path.write_bytes(bytes(data))
    with monkeypatch.context() as m:
        walked = _indexed_only(m)
        assert_runs_identical(run_from_recording(path), want)
    assert walked == [chunks[k].uncompressed_size for k in (1, 2, 3)]


def test_indexed_read_without_message_indexes(tmp_path, monkeypatch):
    from mcap.reader import make_reader
    from mcap.writer import IndexType, Writer

    src = write_run_mcap(synth_crash_run(0.1, rate_hz=50.0), tmp_path / 'src.mcap')
    dst = tmp_path / 'dst.mcap'
    with open(src, 'rb') as f_in, open(dst, 'wb') as f_out:
        reader = make_reader(f_in)
        summary = reader.get_summary()
        writer = Writer(f_out, chunk_size=4096, index_types=IndexType.CHUNK | IndexType.METADATA)
        writer.start(profile='ros2', library='test')
        schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data)
                      for sid, s in summary.schemas.items()}
        channel_ids = {cid: writer.register_channel(c.topic, c.message_encoding,
                                                    schema_ids[c.schema_id], c.metadata)
                       for cid, c in summary.channels.items()}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            writer.add_message(channel_ids[channel.id], message.log_time, message.data,
                               message.publish_time, message.sequence)
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        writer.finish()
    assert all(not c.message_index_offsets for c in _chunk_indexes(dst))
    want, _ = _generic_runs(dst)
    with monkeypatch.context() as m:
        walked = _indexed_only(m)
        assert_runs_identical(run_from_recording(dst), want)
    assert len(walked) == len(_chunk_indexes(dst))


def test_indexed_read_mixed_payload_sizes_of_one_vehicle(tmp_path, monkeypatch):
    from crash_analysis.recording import BagWriter

    enc = encoder(STATE_TYPE)
    path = tmp_path / 'mixed.mcap'
    with BagWriter(path, fsync=False, chunk_size_bytes=2048) as bag:
        bag.add_topic('/vehicles/a/state', STATE_TYPE, definition=definition(STATE_TYPE))
        bag.add_topic('/vehicles/b/state', STATE_TYPE, definition=definition(STATE_TYPE))
        for k in range(300):
            ns = START_NS + 10_000_000 * k
            frame = 'world' if k % 97 else 'map_frame_x'  # a few payloads of another size
            for vid in ('a', 'b'):
                bag.write(f'/vehicles/{vid}/state',
                          enc(state_dict(vid, ns, k, -k, 0.1 * k, 1, 2, 3, frame_id=frame)),
                          log_time_ns=ns, publish_time_ns=ns)
    want, unordered = _generic_runs(path)
    with monkeypatch.context() as m:
        walked = _indexed_only(m)
        fast = run_from_recording(path)
    assert walked == []
    assert_runs_identical(fast, want)
    assert_runs_identical(fast, unordered)
    np.testing.assert_array_equal(fast.track('b').position_m[:, 0], np.arange(300.0))
