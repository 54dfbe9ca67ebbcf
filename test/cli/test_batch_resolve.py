"""`batch resolve` on a real local Ray cluster and in the plain loop: one table of every row."""

import csv
import hashlib
import math
import shlex
import shutil
import subprocess
import sys

from batch_fixtures import run_command, write_fleet, write_miss
import pyarrow.parquet as pq
import pytest

from crash_analysis import __version__
from crash_analysis.core.units import KMH_PER_MPS
from crash_analysis.viz.run_data import run_from_recording


RESTITUTIONS = ('0.1', '0.05')


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    folder = tmp_path_factory.mktemp('fleet')
    good = write_fleet(folder / 'runs', 3)
    miss = write_miss(folder / 'runs' / 'nested' / 'miss.mcap')
    broken = folder / 'runs' / 'broken.mcap'
    broken.write_bytes(b'not a recording at all')
    truncated = folder / 'runs' / 'truncated.mcap'
    truncated.write_bytes(good[0].read_bytes()[:5000])
    return folder, good, miss, broken, truncated


@pytest.fixture(scope='module')
def on_ray(fleet):
    folder = fleet[0]
    result = run_command(
        'batch', 'resolve', str(folder / 'runs'), '--out', str(folder / 'ray'),
        '--restitution', *RESTITUTIONS, '--workers', '2',
    )  # fmt: skip
    return result, pq.read_table(folder / 'ray' / 'batch-resolve.parquet').to_pylist()


def _key(row):
    return row['recording'], row['variant'] or '', -1 if row['impact'] is None else row['impact']


def test_every_recording_and_variant_has_its_rows_and_the_bad_ones_error_rows(fleet, on_ray):
    folder, good, miss, broken, truncated = fleet
    result, rows = on_ray
    assert result.returncode == 1, result.stderr  # two recordings could not be read
    by_recording = {}
    for row in rows:
        by_recording.setdefault(row['recording'], []).append(row)
    assert sorted(by_recording) == sorted(str(p) for p in (*good, miss, broken, truncated))
    for path in good:
        ok = by_recording[str(path)]
        assert [(r['status'], r['variant'], r['impact']) for r in ok] == [
            ('ok', 'smooth-e0.1', 0),
            ('ok', 'smooth-e0.05', 0),
        ]
    assert [r['status'] for r in by_recording[str(miss)]] == ['no_impact', 'no_impact']
    for bad, words in ((broken, 'not an MCAP file'), (truncated, '')):
        (row,) = by_recording[str(bad)]
        assert row['status'] == 'error' and words in row['error'] and row['error'], row
        assert f'error: {bad}: ' in result.stderr
    assert len({_key(r) for r in rows}) == len(rows)  # no duplicates
    assert '9/9 recordings' not in result.stderr and '6/6 recordings' in result.stderr


def test_rows_name_the_recording_its_hash_parameters_seed_and_version(fleet, on_ray):
    _, rows = on_ray
    for row in rows:
        with open(row['recording'], 'rb') as stream:
            assert row['recording_sha256'] == hashlib.sha256(stream.read()).hexdigest()
        assert row['package_version'] == __version__ and row['seed'] is None
    ok = [r for r in rows if r['status'] == 'ok']
    assert {r['restitution'] for r in ok} == {0.1, 0.05}
    assert {(r['model'], r['runout_model'], r['runout_friction']) for r in ok} == {
        ('smooth', 'tyres', 0.8)
    }


def test_each_row_conserves_momentum_with_the_recorded_masses(on_ray):
    # Independent of the solver's formulas: equal and opposite impulses on the two vehicles,
    # m1 |dV1| = m2 |dV2| = |P|, with the masses the recording holds.
    _, rows = on_ray
    ok = [r for r in rows if r['status'] == 'ok']
    masses = {t.vehicle_id: t.mass_kg for t in run_from_recording(ok[0]['recording']).tracks}
    for row in ok:
        p1 = masses[row['vehicle_1']] * row['delta_v_1_kmh'] / KMH_PER_MPS
        p2 = masses[row['vehicle_2']] * row['delta_v_2_kmh'] / KMH_PER_MPS
        assert math.isclose(p1, row['impulse_ns'], rel_tol=1e-9)
        assert math.isclose(p2, row['impulse_ns'], rel_tol=1e-9)
    # A lower restitution gives a smaller impulse for the same crash.
    pairs = {}
    for row in ok:
        pairs.setdefault(row['recording'], {})[row['restitution']] = row['impulse_ns']
    assert all(p[0.05] < p[0.1] for p in pairs.values())


def test_the_plain_loop_gives_the_same_rows_and_the_csv_the_same_values(fleet, on_ray):
    folder = fleet[0]
    local = run_command(
        'batch', 'resolve', str(folder / 'runs'), '--out', str(folder / 'local'),
        '--restitution', *RESTITUTIONS, '--local',
    )  # fmt: skip
    assert local.returncode == 1, local.stderr
    local_rows = pq.read_table(folder / 'local' / 'batch-resolve.parquet').to_pylist()
    assert sorted(local_rows, key=_key) == sorted(on_ray[1], key=_key)
    with open(folder / 'ray' / 'batch-resolve.csv', newline='') as stream:
        from_csv = list(csv.DictReader(stream))
    assert len(from_csv) == len(on_ray[1])
    for text, row in zip(from_csv, on_ray[1], strict=True):
        assert text['recording'] == row['recording'] and text['status'] == row['status']
        if row['status'] == 'ok':
            assert float(text['impulse_ns']) == row['impulse_ns']


def test_a_row_is_given_again_by_its_rerun_command(fleet, on_ray, tmp_path):
    row = next(r for r in on_ray[1] if r['status'] == 'ok' and r['restitution'] == 0.05)
    args = shlex.split(row['rerun'])
    assert args[:4] == ['python', '-m', 'crash_analysis', 'resolve']
    again = run_command(*args[3:], '--out', str(tmp_path))
    assert again.returncode == 0, again.stderr
    stem = args[4].rsplit('/', 1)[-1].removesuffix('.mcap')
    with open(tmp_path / f'{stem}-resolve.csv', newline='') as stream:
        (solo,) = list(csv.DictReader(stream))
    assert float(solo['impulse_ns']) == row['impulse_ns']
    assert float(solo['delta_v_2_kmh']) == row['delta_v_2_kmh']


def test_bad_arguments_are_one_error_line_naming_the_value(fleet, tmp_path):
    runs = str(fleet[0] / 'runs')
    cases = [
        (['missing.mcap', '--local'], "'missing.mcap' does not exist"),
        ([str(tmp_path / '*.nothing'), '--local'], 'matches no file'),
        ([str(tmp_path), '--local'], 'holds no *.mcap recording'),
        ([runs, '--restitution', '1.5', '--local'], '1.5'),
        ([runs, '--workers', '0'], '--workers must be >= 1, got 0'),
        ([runs, '--local', '--workers', '2'], '--local runs without Ray'),
        ([runs, '--address', 'auto', '--workers', '2'], '--workers 2 sizes a local cluster'),
    ]
    for args, words in cases:
        result = run_command('batch', 'resolve', *args, '--out', str(tmp_path / 'out'))
        assert result.returncode == 2, (args, result.stderr)
        (line,) = result.stderr.strip().splitlines()
        assert line.startswith('crash_analysis batch resolve: error: ') and words in line, line
    assert not (tmp_path / 'out').exists()


def test_an_earlier_table_is_kept_unless_forced(fleet, tmp_path):
    good = fleet[1]
    shutil.copy(good[0], tmp_path / 'one.mcap')
    args = ('batch', 'resolve', str(tmp_path / 'one.mcap'), '--out', str(tmp_path), '--local')
    assert run_command(*args).returncode == 0
    before = (tmp_path / 'batch-resolve.csv').read_bytes()
    again = run_command(*args)
    assert again.returncode == 2 and 'refusing to overwrite' in again.stderr
    assert (tmp_path / 'batch-resolve.csv').read_bytes() == before
    assert run_command(*args, '--force').returncode == 0


def test_without_ray_installed_the_command_says_how_to_install_it(fleet, tmp_path):
    code = (
        'import sys; sys.modules["ray"] = None\n'  # import ray raises ImportError
        'from crash_analysis.cli.batch import main\n'
        f'sys.exit(main(["resolve", {str(fleet[1][0])!r}, "--out", {str(tmp_path)!r}]))'
    )
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert result.returncode == 2, result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert "Ray is not installed: pip install 'crash_analysis[batch]'" in line, line
    # --local needs no Ray.
    local = subprocess.run(
        [sys.executable, '-c', code.replace('"--out"', '"--local", "--out"')],
        capture_output=True,
        text=True,
    )
    assert local.returncode == 0, local.stderr
