"""Tests of crash_analysis.viz.run_data: tracks, reading recordings (topics, Odometry, schemas)."""

import dataclasses
import math
from pathlib import Path

from mcap_ros2._dynamic import serialize_dynamic
import numpy as np
import pytest
from run_fixtures import (
    AUDI,
    definition,
    encoder,
    MAZDA,
    PROPERTIES_TYPE,
    REPO,
    state_dict,
    STATE_TYPE,
    synth_crash_run,
    write_run_mcap,
    write_run_with_topics,
)

from crash_analysis.viz.run_data import (  # noqa: E402
    footprint_corners_m,
    run_from_recording,
    RunData,
    VehicleTrack,
)


def test_track_validates_shapes():
    with pytest.raises(ValueError, match=r'position_m must be an array of shape \(3, 2\)'):
        VehicleTrack(
            'a',
            4.0,
            2.0,
            None,
            None,
            np.zeros(3, np.int64),
            np.zeros((3, 3)),
            np.zeros(3),
            np.zeros((3, 2)),
            np.zeros(3),
        )
    with pytest.raises(ValueError, match='footprint'):
        VehicleTrack(
            'a',
            0.0,
            2.0,
            None,
            None,
            np.zeros(1, np.int64),
            np.zeros((1, 2)),
            np.zeros(1),
            np.zeros((1, 2)),
            np.zeros(1),
        )


def test_a_nan_cg_offset_is_refused_none_is_centred():
    with pytest.raises(ValueError, match='cg_to_front_m'):
        VehicleTrack(
            'a',
            4.0,
            2.0,
            math.nan,
            None,
            *(np.zeros(1, np.int64),),
            np.zeros((1, 2)),
            np.zeros(1),
            np.zeros((1, 2)),
            np.zeros(1),
        )


def test_footprint_corners_rotate_with_yaw():
    # A 4 x 2 car at (10, 5) facing +y (yaw 90 deg): its front-left corner is at (9, 7).
    t = VehicleTrack(
        'a',
        4.0,
        2.0,
        None,
        None,
        np.zeros(1, np.int64),
        np.array([[10.0, 5.0]]),
        np.array([math.pi / 2]),
        np.zeros((1, 2)),
        np.zeros(1),
    )
    corners = footprint_corners_m(t)[0]
    np.testing.assert_allclose(corners[0], [9.0, 7.0], atol=1e-12)
    np.testing.assert_allclose(corners[0], corners[4])
    np.testing.assert_allclose(corners.mean(0)[0], 10.0 - 0.2, atol=1e-12)  # closed: 5 points
    # Off-centre CG: 3 m to the front means the rear edge is 1 m behind the CG.
    t2 = VehicleTrack(
        'a',
        4.0,
        2.0,
        3.0,
        0.5,
        np.zeros(1, np.int64),
        np.zeros((1, 2)),
        np.zeros(1),
        np.zeros((1, 2)),
        np.zeros(1),
    )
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
        assert (got.length_m, got.width_m, got.mass_kg) == (
            want.length_m,
            want.width_m,
            want.mass_kg,
        )
        assert got.cg_to_front_m is None  # centred: NaN in the message, None in the track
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
    from crash_analysis.bag.errors import RecordingError

    path = write_run_mcap(synth_crash_run(0.1, rate_hz=20.0), tmp_path / 'r.mcap')
    data = path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError):
        run_from_recording(cut)


def _chunk_indexes(path: Path):
    from mcap.reader import make_reader

    with open(path, 'rb') as f:
        return make_reader(f).get_summary().chunk_indexes


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_read_refuses_corrupt_chunk_saying_why(tmp_path, compression):
    from crash_analysis.bag.errors import RecordingError

    path = write_run_mcap(
        synth_crash_run(0.1, rate_hz=50.0),
        tmp_path / 'r.mcap',
        compression=compression,
        chunk_size_bytes=8192,
    )
    chunk = _chunk_indexes(path)[1]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 20] ^= 0x10  # inside the records
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match='recover'):
        run_from_recording(path)


@pytest.mark.parametrize('compression', ['none', 'zstd', 'lz4'])
def test_every_compression_reads_the_same_run(tmp_path, compression):
    run = synth_crash_run(0.1, rate_hz=50.0)
    plain = run_from_recording(write_run_mcap(run, tmp_path / 'a.mcap'))
    path = write_run_mcap(run, tmp_path / 'b.mcap', compression=compression, chunk_size_bytes=4096)
    assert_runs_identical(run_from_recording(path, name='a'), plain)


def test_custom_topics_from_the_parameter_record_show_their_vehicles(tmp_path):
    run = synth_crash_run(0.1, rate_hz=20.0)
    path = write_run_with_topics(
        run,
        tmp_path / 'custom.mcap',
        state_topics={'audi': '/sim/car_a', 'mazda': '/sim/car_b'},
        impacts_topic='/lab/impacts',
        parameters={
            'solver.vehicle_ids': ['audi', 'mazda'],
            'solver.vehicles.audi.topic': '/sim/car_a',
            'solver.vehicles.mazda.topic': '/sim/car_b',
            'solver.impacts_topic': '/lab/impacts',
            'solver.friction': 0.5,
        },
    )
    back = run_from_recording(path)
    assert [t.vehicle_id for t in back.tracks] == ['audi', 'mazda']
    assert dict(back.input_topics) == {'audi': '/sim/car_a', 'mazda': '/sim/car_b'}
    assert back.impacts_topics == ('/lab/impacts',) and len(back.impacts) == 1
    assert back.parameters['friction'] == 0.5
    np.testing.assert_array_equal(back.tracks[0].position_m, run.tracks[0].position_m)


def test_custom_state_topics_without_a_record_are_found_by_type(tmp_path):
    run = synth_crash_run(0.1, rate_hz=20.0)
    path = write_run_with_topics(
        run, tmp_path / 'typed.mcap', state_topics={'audi': '/a/s', 'mazda': '/b/s'}
    )
    back = run_from_recording(path)
    assert dict(back.input_topics) == {'audi': '/a/s', 'mazda': '/b/s'}


def test_odometry_inputs_show_their_vehicles(tmp_path):
    run = synth_crash_run(0.1, rate_hz=20.0)
    path = write_run_with_topics(run, tmp_path / 'odom.mcap', odometry=True)
    back = run_from_recording(path)
    assert [t.vehicle_id for t in back.tracks] == ['audi', 'mazda']
    for got, want in zip(back.tracks, run.tracks, strict=True):
        np.testing.assert_allclose(got.position_m, want.position_m, atol=1e-9)
        yaw_error = np.angle(np.exp(1j * (got.yaw_rad - want.yaw_rad)))
        np.testing.assert_allclose(yaw_error, 0.0, atol=1e-9)
        np.testing.assert_allclose(got.velocity_mps, want.velocity_mps, atol=1e-9)
        np.testing.assert_allclose(got.yaw_rate_rad_s, want.yaw_rate_rad_s, atol=1e-12)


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


def test_run_data_imports_neither_rclpy_nor_rerun():
    import ast

    tree = ast.parse((REPO / 'crash_analysis' / 'viz' / 'run_data.py').read_text())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    names = {a.name for n in top if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in top if isinstance(n, ast.ImportFrom)}
    assert not {m for m in names if m and m.split('.')[0] in ('mcap_ros2', 'rerun', 'rclpy')}


# VehicleProperties.msg before the chassis fields were appended (the definition of older runs).
OLD_PROPERTIES_DEFINITION = """\
# Mass, inertia and footprint of one vehicle; published latched (transient local) on
# /vehicles/<id>/properties, overriding the parameter file.

string vehicle_id        # configured vehicle id
float64 mass             # kg, > 0
float64 yaw_inertia      # kg*m^2, about the vertical axis through the CG, > 0
float64 length           # m, footprint rectangle along body x, > 0
float64 width            # m, footprint rectangle along body y, > 0
float64 cg_to_front      # m, CG to front bumper along body x; NaN = length / 2
float64 cg_to_left       # m, CG to left side along body y; NaN = width / 2
"""

CHASSIS = {
    'audi': dict(
        wheelbase_m=2.944,
        cg_to_front_axle_m=1.384,
        track_m=1.629,
        cg_height_m=0.558,
        wheels=(1.0, 0.0, 0.0, 0.0),
        steer_rad=0.05,
    ),
    'mazda': dict(
        wheelbase_m=2.675,
        track_m=1.54,
        cg_height_m=0.0,
        tyre_cornering_stiffness_n_per_rad=50_000.0,
        wheels=(0.15, 0.15, 0.15, 0.15),
    ),
}


def _with_chassis(run: RunData) -> RunData:
    tracks = tuple(dataclasses.replace(t, **CHASSIS[t.vehicle_id]) for t in run.tracks)
    return dataclasses.replace(run, tracks=tracks)


def _write_with_properties_definition(run: RunData, path: Path, text: str) -> Path:
    """Write the run's states and properties, the properties with definition `text`."""
    from crash_analysis.bag.writer import BagWriter

    encode = serialize_dynamic(PROPERTIES_TYPE, text)[PROPERTIES_TYPE]
    encode_state = encoder(STATE_TYPE)
    with BagWriter(path, fsync=False) as bag:
        for track in run.tracks:
            topic = f'/vehicles/{track.vehicle_id}/properties'
            bag.add_topic(topic, PROPERTIES_TYPE, definition=text)
            old = {
                'vehicle_id': track.vehicle_id,
                'mass': track.mass_kg,
                'yaw_inertia': track.yaw_inertia_kg_m2,
                'length': track.length_m,
                'width': track.width_m,
                'cg_to_front': 2.33,
                'cg_to_left': math.nan,
            }
            bag.write(topic, encode(old), log_time_ns=run.start_ns, publish_time_ns=run.start_ns)
            state_topic = f'/vehicles/{track.vehicle_id}/state'
            bag.add_topic(state_topic, STATE_TYPE, definition=definition(STATE_TYPE))
            for i in range(0, track.stamp_ns.shape[0], 10):
                ns = int(track.stamp_ns[i])
                x, y = track.position_m[i]
                vx, vy = track.velocity_mps[i]
                state = state_dict(
                    track.vehicle_id, ns, x, y, track.yaw_rad[i], vx, vy, track.yaw_rate_rad_s[i]
                )
                bag.write(state_topic, encode_state(state), log_time_ns=ns, publish_time_ns=ns)
    return path


def test_the_chassis_of_the_properties_messages_reaches_the_tracks(tmp_path):
    run = _with_chassis(synth_crash_run(0.1, rate_hz=20.0))
    back = run_from_recording(write_run_mcap(run, tmp_path / 'chassis.mcap'))
    audi, mazda = back.track('audi'), back.track('mazda')
    assert (audi.wheelbase_m, audi.cg_to_front_axle_m, audi.track_m) == (2.944, 1.384, 1.629)
    assert audi.cg_height_m == 0.558 and audi.tyre_cornering_stiffness_n_per_rad is None
    assert audi.wheels == (1.0, 0.0, 0.0, 0.0) and audi.steer_rad == 0.05
    assert mazda.cg_to_front_axle_m is None and mazda.cg_height_m == 0.0
    assert mazda.tyre_cornering_stiffness_n_per_rad == 50_000.0
    assert mazda.wheels == (0.15,) * 4 and mazda.steer_rad == 0.0
    # ... and the properties resolve builds from a recording.
    from crash_analysis.cli.resolve_variants import properties_of

    properties = properties_of(back)
    for vehicle_id, chassis in CHASSIS.items():
        for field, value in chassis.items():
            assert getattr(properties[vehicle_id], field) == value, (vehicle_id, field)


def test_a_run_recorded_with_the_old_properties_definition_reads_with_default_chassis(tmp_path):
    run = synth_crash_run(0.1, rate_hz=20.0)
    path = _write_with_properties_definition(run, tmp_path / 'old.mcap', OLD_PROPERTIES_DEFINITION)
    back = run_from_recording(path)
    for track, want in zip(back.tracks, run.tracks, strict=True):
        assert (track.mass_kg, track.length_m, track.cg_to_front_m) == (
            want.mass_kg,
            want.length_m,
            2.33,
        )
        assert track.cg_to_left_m is None
        assert (track.wheelbase_m, track.cg_to_front_axle_m, track.track_m) == (None,) * 3
        assert track.cg_height_m is None and track.tyre_cornering_stiffness_n_per_rad is None
        assert track.wheels == (0.0, 0.0, 0.0, 0.0) and track.steer_rad == 0.0
    from crash_analysis.cli.resolve_variants import properties_of

    assert properties_of(back)['audi'].wheelbase_m is None


def test_a_newer_properties_definition_with_more_fields_reads_the_known_ones(tmp_path):
    newer = definition(PROPERTIES_TYPE) + 'float64 toe  # rad, a field of a later version\n'
    from crash_analysis.bag.writer import BagWriter

    encode = serialize_dynamic(PROPERTIES_TYPE, newer)[PROPERTIES_TYPE]

    target = tmp_path / 'newer.mcap'
    with BagWriter(target, fsync=False) as bag:
        bag.add_topic('/vehicles/audi/properties', PROPERTIES_TYPE, definition=newer)
        props = {
            'vehicle_id': 'audi',
            'mass': 2300.0,
            'yaw_inertia': 4277.0,
            'length': 5.051,
            'width': 1.894,
            'cg_to_front': 2.33,
            'cg_to_left': math.nan,
            'wheelbase': 2.944,
            'cg_to_front_axle': math.nan,
            'track': 1.629,
            'cg_height': 0.558,
            'tyre_cornering_stiffness': math.nan,
            'wheel_brake': [0.0, 1.0, 0.0, 0.0],
            'steer': 0.0,
            'toe': 0.01,
        }
        bag.write('/vehicles/audi/properties', encode(props), log_time_ns=1, publish_time_ns=1)
        bag.add_topic('/vehicles/audi/state', STATE_TYPE, definition=definition(STATE_TYPE))
        state = encoder(STATE_TYPE)(state_dict('audi', 10, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0))
        bag.write('/vehicles/audi/state', state, log_time_ns=10, publish_time_ns=10)
    audi = run_from_recording(target).track('audi')
    assert (audi.wheelbase_m, audi.track_m, audi.wheels) == (2.944, 1.629, (0.0, 1.0, 0.0, 0.0))


def test_a_properties_definition_of_other_fields_is_refused_naming_them(tmp_path):
    from crash_analysis.bag.errors import RecordingError

    other = OLD_PROPERTIES_DEFINITION.replace('float64 yaw_inertia ', 'float64 yaw_moment ')
    run = synth_crash_run(0.1, rate_hz=20.0)
    path = _write_with_properties_definition(run, tmp_path / 'other.mcap', other)
    with pytest.raises(
        RecordingError,
        match=r'/vehicles/audi/properties: the recorded VehicleProperties definition has the '
        r"fields \['vehicle_id', 'mass', 'yaw_moment', ",
    ):
        run_from_recording(path)


def test_the_recorded_run_out_settings_are_read_typed_and_default_when_absent(tmp_path):
    from crash_analysis.core.runout import Road
    from crash_analysis.viz.run_data import RunOutSettings

    run = synth_crash_run(0.1, rate_hz=20.0)
    bare = run_from_recording(write_run_with_topics(run, tmp_path / 'bare.mcap'))
    assert bare.runout == RunOutSettings() == RunOutSettings('tyres', Road(0.8, 0.015), 60.0)
    recorded = {
        'runout.model': 'simple',
        'runout.friction': 0.5,
        'runout.rolling_resistance': 0.01,
        'runout.max_time_s': 20.0,
        'solver.friction': 0.3,
        'solver.model': 'kudlich_slibar',
    }
    path = write_run_with_topics(run, tmp_path / 'runout.mcap', parameters=recorded)
    back = run_from_recording(path)
    assert back.runout == RunOutSettings('simple', Road(0.5, 0.01), 20.0)
    assert back.runout.parameters() == {k: v for k, v in recorded.items() if 'runout' in k}
    # The road's friction and the run-out model are not the solver's friction and model.
    assert (back.parameters['friction'], back.parameters['model']) == (0.3, 'kudlich_slibar')
    only_friction = write_run_with_topics(
        run, tmp_path / 'friction.mcap', parameters={'runout.friction': 0.5}
    )
    assert run_from_recording(only_friction).runout == RunOutSettings(road=Road(0.5))


@pytest.mark.parametrize(
    ('key', 'value', 'match'),
    [
        ('runout.friction', -0.5, r'runout.friction must be > 0, got -0.5'),
        ('runout.model', 'ice', r"runout.model must be one of tyres, simple, got 'ice'"),
        ('runout.max_time_s', 'long', r"runout: max_time_s must be a finite number, got 'long'"),
    ],
)
def test_a_bad_recorded_run_out_setting_is_refused_naming_it(tmp_path, key, value, match):
    from crash_analysis.bag.errors import RecordingError

    path = write_run_with_topics(
        synth_crash_run(0.1, rate_hz=20.0), tmp_path / 'bad.mcap', parameters={key: value}
    )
    with pytest.raises(RecordingError, match=f'the recorded run-out settings: {match}'):
        run_from_recording(path)


def test_a_track_without_a_properties_message_takes_its_properties_from_the_parameters():
    from crash_analysis.viz.run_data import properties_from_track

    track = dataclasses.replace(synth_crash_run(0.1, rate_hz=20.0).track('audi'), mass_kg=math.nan)
    assert properties_from_track(track) is None
    given = {'vehicles.audi.mass': 2300.0, 'vehicles.audi.yaw_inertia': 4277.0}
    given |= {'vehicles.audi.length': 5.0, 'vehicles.audi.width': 1.9}
    properties = properties_from_track(track, given)
    assert (properties.mass_kg, properties.length_m) == (2300.0, 5.0)
