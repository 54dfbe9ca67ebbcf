"""Batch progress lines and result tables, read back by pyarrow and the csv module."""

import csv
import io
import math

import pyarrow.parquet as pq

from crash_analysis.batch.progress import Progress
from crash_analysis.batch.table import columns_of, write_tables


def test_progress_off_a_terminal_says_each_tenth_and_the_end_with_rate_and_eta():
    stream = io.StringIO()
    progress = Progress('batch', 20, 'recordings', stream=stream)
    for _ in range(20):
        progress.update()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 10, lines  # 2/20, 4/20, ... 20/20
    assert lines[0].startswith('batch: 2/20 recordings, ') and 'ETA' in lines[0]
    assert lines[-1].startswith('batch: 20/20 recordings, ') and lines[-1].endswith(' in all')
    rate = float(lines[-1].split(', ')[1].removesuffix('/s'))
    assert rate > 0


def test_tables_hold_the_union_of_the_columns_and_nulls_where_a_row_has_none(tmp_path):
    rows = [
        {'recording': 'a.mcap', 'status': 'error', 'error': 'not an MCAP file'},
        {'recording': 'b.mcap', 'status': 'ok', 'impact': 0, 'speed_kmh': 42.5},
        {'recording': 'b.mcap', 'status': 'ok', 'impact': 1, 'speed_kmh': 3.25, 'error': None},
    ]
    assert columns_of(rows) == ['recording', 'status', 'error', 'impact', 'speed_kmh']
    write_tables(rows, tmp_path / 't.parquet', tmp_path / 't.csv')
    table = pq.read_table(tmp_path / 't.parquet').to_pylist()
    assert table[0] == {
        'recording': 'a.mcap',
        'status': 'error',
        'error': 'not an MCAP file',
        'impact': None,
        'speed_kmh': None,
    }
    assert [r['speed_kmh'] for r in table[1:]] == [42.5, 3.25]
    with open(tmp_path / 't.csv', newline='') as stream:
        read = list(csv.DictReader(stream))
    assert [r['impact'] for r in read] == ['', '0', '1']
    assert math.isclose(float(read[1]['speed_kmh']), 42.5)
    assert not list(tmp_path.glob('*.partial'))
