"""The ``runout`` command: case in, vehicles at rest out (a table or JSON), bad input refused."""

import json
import math
from pathlib import Path
import re
import subprocess
import sys

import pytest
import yaml

from crash_analysis.cli.runout import load_runout_case, main, sample_times
from crash_analysis.core.runout.case import runout_case_from_mapping


ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / 'scenarios' / 'runout_example.yaml'
DOC = ROOT / 'docs' / 'runout.md'
G = 9.80665
VEHICLE_KEYS = {
    'id',
    'rest_position_m',
    'rest_yaw_rad',
    'rest_time_s',
    'path_length_m',
    'at_rest',
    'trajectory',
}
SAMPLE_KEYS = {'t_s', 'position_m', 'yaw_rad', 'velocity_mps', 'yaw_rate_rad_s'}


def car(**changes):
    spec = {
        'id': 'car',
        'mass_kg': 1500.0,
        'yaw_inertia_kg_m2': 2500.0,
        'length_m': 4.5,
        'width_m': 1.8,
        'position_m': [0.0, 0.0],
        'yaw_rad': 0.0,
        'velocity_mps': [15.0, 0.0],
        'wheels': 'locked',
    }
    spec.update(changes)
    return spec


def write(tmp_path, data, name='case.yaml'):
    path = tmp_path / name
    path.write_text(json.dumps(data) if name.endswith('.json') else yaml.safe_dump(data))
    return path


def run_module(*args):
    return subprocess.run(
        [sys.executable, '-m', 'crash_analysis', 'runout', *map(str, args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def run_json(capsys, path, *extra):
    assert main([str(path), '--json', *extra]) == 0
    captured = capsys.readouterr()
    assert captured.err == ''
    return json.loads(captured.out)


@pytest.fixture(scope='module')
def example_json():
    result = run_module(EXAMPLE, '--json')
    assert result.returncode == 0, result.stderr
    return result


def test_json_stdout_is_one_json_document_with_the_documented_keys(example_json):
    assert example_json.stderr == ''
    data = json.loads(example_json.stdout)  # all of stdout, nothing before or after
    assert set(data) == {'vehicles', 'road', 'max_time_s'}
    assert data['road'] == {'friction': 0.8, 'rolling_resistance': 0.015}
    assert data['max_time_s'] == 60.0
    assert [v['id'] for v in data['vehicles']] == ['audi', 'mazda']
    for vehicle in data['vehicles']:
        assert set(vehicle) == VEHICLE_KEYS
        assert len(vehicle['rest_position_m']) == 2
        assert vehicle['at_rest'] is True
        for sample in vehicle['trajectory']:
            assert set(sample) == SAMPLE_KEYS
            assert len(sample['position_m']) == 2 and len(sample['velocity_mps']) == 2


def test_the_trajectory_runs_from_the_start_state_to_rest_every_0_05_s(example_json):
    specs = yaml.safe_load(EXAMPLE.read_text())['vehicles']
    results = json.loads(example_json.stdout)['vehicles']
    for spec, vehicle in zip(specs, results, strict=True):
        trajectory = vehicle['trajectory']
        first, last = trajectory[0], trajectory[-1]
        assert first['t_s'] == 0.0
        assert first['position_m'] == pytest.approx(spec['position_m'])
        assert first['velocity_mps'] == pytest.approx(spec['velocity_mps'])
        assert first['yaw_rad'] == pytest.approx(spec['yaw_rad'])
        assert first['yaw_rate_rad_s'] == pytest.approx(spec['yaw_rate_rad_s'])
        times = [s['t_s'] for s in trajectory]
        assert times[:-1] == pytest.approx([0.05 * k for k in range(len(times) - 1)])
        assert 0.0 < times[-1] - times[-2] <= 0.05 + 1e-12
        assert last['t_s'] == vehicle['rest_time_s']
        assert last['position_m'] == pytest.approx(vehicle['rest_position_m'], abs=1e-12)
        assert last['yaw_rad'] == pytest.approx(vehicle['rest_yaw_rad'], abs=1e-12)
        assert last['velocity_mps'] == [0.0, 0.0] and last['yaw_rate_rad_s'] == 0.0
        # The path is at least the straight line from the start to the rest position.
        chord = math.dist(first['position_m'], last['position_m'])
        assert chord <= vehicle['path_length_m'] + 1e-9
        # The sampled polyline approximates the path from below.
        points = [s['position_m'] for s in trajectory]
        polyline = sum(map(math.dist, points[:-1], points[1:]))
        assert polyline == pytest.approx(vehicle['path_length_m'], rel=0.01)


def test_the_example_prints_a_table(tmp_path):
    result = run_module(EXAMPLE)
    assert result.returncode == 0 and result.stderr == '', result.stderr
    lines = result.stdout.strip().splitlines()
    # docs/runout.md shows this output.
    assert result.stdout.strip() in DOC.read_text()
    assert 'no collisions between them' in lines[0]
    assert lines[1].split() == [
        'vehicle', 'rest', 'x', 'm', 'rest', 'y', 'm', 'heading', 'deg', 'time', 's', 'path',
        'm', 'at', 'rest',
    ]  # fmt: skip
    rows = {line.split()[0]: line.split()[1:] for line in lines[2:]}
    assert set(rows) == {'audi', 'mazda'}
    assert all(row[-1] == 'yes' for row in rows.values())


def test_the_example_of_the_docs_is_the_shipped_example():
    block = re.search(r'```yaml\n(.*?)```', DOC.read_text(), re.DOTALL).group(1)
    documented = runout_case_from_mapping(yaml.safe_load(block))
    shipped = load_runout_case(EXAMPLE)
    assert documented.chassis == shipped.chassis
    assert (documented.road, documented.max_time_s) == (shipped.road, shipped.max_time_s)
    assert (documented.start_state == shipped.start_state).all()


def test_a_locked_car_stops_in_the_textbook_distance(tmp_path, capsys):
    # All four wheels locked: every tyre slides at mu F_z whatever the load transfer, so the
    # car decelerates at mu g: s = v^2 / (2 mu g), t = v / (mu g).
    data = run_json(capsys, write(tmp_path, {'vehicles': [car()]}))
    (vehicle,) = data['vehicles']
    distance = 15.0**2 / (2 * 0.8 * G)
    assert vehicle['rest_position_m'][0] == pytest.approx(distance, rel=0.005)
    assert vehicle['rest_position_m'][1] == pytest.approx(0.0, abs=1e-9)
    assert vehicle['path_length_m'] == pytest.approx(distance, rel=0.005)
    assert vehicle['rest_yaw_rad'] == pytest.approx(0.0, abs=1e-9)
    assert vehicle['rest_time_s'] == pytest.approx(15.0 / (0.8 * G), rel=0.01)
    assert vehicle['at_rest'] is True


def test_the_stopping_distance_does_not_depend_on_the_heading(tmp_path, capsys):
    yaw = math.radians(130.0)
    moving = car(yaw_rad=yaw, velocity_mps=[15.0 * math.cos(yaw), 15.0 * math.sin(yaw)])
    data = run_json(capsys, write(tmp_path, {'vehicles': [moving]}))
    (vehicle,) = data['vehicles']
    rest = vehicle['rest_position_m']
    distance = 15.0**2 / (2 * 0.8 * G)
    assert rest == pytest.approx(
        [distance * math.cos(yaw), distance * math.sin(yaw)], rel=0.005, abs=1e-6
    )


def test_vehicles_of_one_case_move_independently(tmp_path, capsys):
    # On top of each other, as after an impact: the batch moves each as if it were alone.
    spinning = car(id='spinning', wheels='braked', yaw_rate_rad_s=2.0, velocity_mps=[8.0, 3.0])
    together = run_json(capsys, write(tmp_path, {'vehicles': [car(), spinning]}))
    alone = run_json(capsys, write(tmp_path, {'vehicles': [spinning]}, 'alone.yaml'))
    batched, single = together['vehicles'][1], alone['vehicles'][0]
    assert batched.keys() == single.keys()
    for key in ('rest_position_m', 'rest_yaw_rad', 'rest_time_s', 'path_length_m', 'at_rest'):
        assert batched[key] == pytest.approx(single[key], rel=1e-12, abs=1e-12), key
    assert len(batched['trajectory']) == len(single['trajectory'])
    for a, b in zip(batched['trajectory'], single['trajectory'], strict=True):
        for key in SAMPLE_KEYS:
            assert a[key] == pytest.approx(b[key], rel=1e-12, abs=1e-12), key


def test_a_json_case_file_gives_the_same_result(tmp_path, capsys):
    case = {'vehicles': [car(wheels=['locked', 'rolling', 'braked', 0.5])]}
    from_yaml = run_json(capsys, write(tmp_path, case))
    from_json = run_json(capsys, write(tmp_path, case, 'case.json'))
    assert from_json == from_yaml


def test_a_small_time_limit_ends_the_run_out_before_rest(tmp_path, capsys):
    path = write(tmp_path, {'vehicles': [car()], 'max_time_s': 0.5})
    data = run_json(capsys, path)
    (vehicle,) = data['vehicles']
    assert data['max_time_s'] == 0.5
    assert vehicle['at_rest'] is False
    assert vehicle['rest_time_s'] == pytest.approx(0.5)
    assert vehicle['trajectory'][-1]['t_s'] == pytest.approx(0.5)
    # Still moving, at about 15 - 0.8 g * 0.5 m/s.
    speed = math.hypot(*vehicle['trajectory'][-1]['velocity_mps'])
    assert speed == pytest.approx(15.0 - 0.8 * G * 0.5, rel=0.01)
    assert main([str(path)]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[2].split()[-1] == 'no'
    assert 'time limit of 0.5 s' in out


def test_the_sample_period_sets_the_trajectory_spacing(tmp_path, capsys):
    path = write(tmp_path, {'vehicles': [car()]})
    data = run_json(capsys, path, '--sample-period', '0.2')
    (vehicle,) = data['vehicles']
    times = [s['t_s'] for s in vehicle['trajectory']]
    assert times[:-1] == pytest.approx([0.2 * k for k in range(len(times) - 1)])
    assert len(times) == math.ceil(vehicle['rest_time_s'] / 0.2) + 1


def test_sample_times_end_at_the_end():
    assert list(sample_times(0.1, 0.05)) == pytest.approx([0.0, 0.05, 0.1])
    assert list(sample_times(0.12, 0.05)) == pytest.approx([0.0, 0.05, 0.1, 0.12])
    assert list(sample_times(0.0, 0.05)) == [0.0]


def test_a_vehicle_at_rest_at_the_start_stays_there(tmp_path, capsys):
    parked = car(velocity_mps=[0.0, 0.0], position_m=[3.0, 4.0], yaw_rad=1.0)
    (vehicle,) = run_json(capsys, write(tmp_path, {'vehicles': [parked]}))['vehicles']
    assert vehicle['rest_position_m'] == [3.0, 4.0] and vehicle['rest_yaw_rad'] == 1.0
    assert vehicle['rest_time_s'] == 0.0 and vehicle['path_length_m'] == 0.0
    assert vehicle['at_rest'] is True and len(vehicle['trajectory']) == 1


REFUSED = {
    'unknown key': (car(mass=1.0), "vehicle 'car': unknown key 'mass' (did you mean 'mass_kg'?)"),
    'bad wheel word': (car(wheels='jammed'), "vehicle 'car': wheels must be one of rolling"),
    'brake fraction 1.5': (car(wheels=[1.5, 0, 0, 0]), 'wheels[0] (front_left)'),
    'negative mass': (car(mass_kg=-10.0), "vehicle 'car': mass_kg must be a finite number > 0"),
}


def _assert_one_error_line(stderr, *words):
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith('crash_analysis runout: error: '), stderr
    for word in words:
        assert word in lines[0], stderr


@pytest.mark.parametrize(('spec', 'message'), REFUSED.values(), ids=REFUSED.keys())
def test_bad_input_is_one_error_line_and_exit_2(tmp_path, capsys, spec, message):
    path = write(tmp_path, {'vehicles': [spec]})
    assert main([str(path), '--json']) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    _assert_one_error_line(captured.err, str(path), message)


def test_the_values_are_named_in_the_error_line(tmp_path, capsys):
    for spec, value in ((car(wheels='jammed'), "'jammed'"), (car(wheels=1.5), '1.5')):
        assert main([str(write(tmp_path, {'vehicles': [spec]}))]) == 2
        _assert_one_error_line(capsys.readouterr().err, f'got {value}')
    spec = car()
    del spec['velocity_mps']
    assert main([str(write(tmp_path, {'vehicles': [spec]}))]) == 2
    _assert_one_error_line(capsys.readouterr().err, "vehicle 'car': missing 'velocity_mps'")


def test_the_command_exits_2_on_bad_input_as_a_process(tmp_path):
    spec = car()
    del spec['velocity_mps']
    path = write(tmp_path, {'vehicles': [spec]})
    result = run_module(path, '--json')
    assert result.returncode == 2 and result.stdout == ''
    _assert_one_error_line(result.stderr, "missing 'velocity_mps'")
    assert 'Traceback' not in result.stderr
    result = run_module(tmp_path / 'missing.yaml')
    assert result.returncode == 2 and result.stdout == ''
    _assert_one_error_line(result.stderr, 'missing.yaml')


@pytest.mark.parametrize('period', ['0', '-0.1', 'nan', 'soon'])
def test_a_bad_sample_period_is_refused(tmp_path, capsys, period):
    path = write(tmp_path, {'vehicles': [car()]})
    assert main([str(path), '--json', '--sample-period', period]) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    assert captured.err.strip().splitlines()[-1].startswith('crash_analysis runout: error: ')
    assert '--sample-period' in captured.err


def test_a_sample_period_too_short_for_the_time_limit_is_refused(tmp_path, capsys):
    path = write(tmp_path, {'vehicles': [car()]})
    assert main([str(path), '--json', '--sample-period', '1e-9']) == 2
    _assert_one_error_line(capsys.readouterr().err, 'more than 1000000 samples')


def test_bad_yaml_is_refused_naming_the_file(tmp_path, capsys):
    path = tmp_path / 'broken.yaml'
    path.write_text('vehicles: [\n')
    assert main([str(path)]) == 2
    _assert_one_error_line(capsys.readouterr().err, str(path), 'invalid YAML', 'line 2')


def test_into_a_closed_pipe_the_command_ends_quietly():
    # The reader is gone before the command prints (as `runout ... | head` once head exits).
    process = subprocess.Popen(
        [sys.executable, '-m', 'crash_analysis', 'runout', str(EXAMPLE), '--json'],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    process.stdout.close()
    stderr = process.stderr.read()
    assert process.wait(timeout=60) == 0, stderr
    assert stderr == ''
