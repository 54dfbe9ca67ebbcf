"""Batch work on a Ray cluster started beside the test (`ray start --head`), by its address.

A worker process killed by its PID in the middle of a batch: Ray retries its task and the table
has every row once. The Monte Carlo of `reconstruct --address` is bit-identical to the local
loop's with the same seed and chunking.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import time

from batch_fixtures import REPO, run_command, write_fleet
import psutil
import pyarrow.parquet as pq
import pytest


TASK_PROCESS = 'ray::resolve_recording'
EXAMPLE = REPO / 'scenarios' / 'reconstruction_example.yaml'


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture(scope='module')
def head(tmp_path_factory):
    """A two-CPU Ray head node on 127.0.0.1, stopped (with its workers) at the end."""
    port, client_port = _free_port(), _free_port()
    # `ray start` turns token authentication on; its clients send the token (~/.ray/auth_token)
    # when RAY_AUTH_MODE says so, as a user of such a cluster does.
    os.environ['RAY_AUTH_MODE'] = 'token'
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED='0')
    process = subprocess.Popen(
        [
            os.path.join(os.path.dirname(sys.executable), 'ray'), 'start', '--head', '--block',
            '--node-ip-address', '127.0.0.1', '--port', str(port),
            '--ray-client-server-port', str(client_port), '--num-cpus', '2',
            '--include-dashboard', 'false', '--disable-usage-stats',
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
        start_new_session=True,
    )  # fmt: skip
    address = f'127.0.0.1:{port}'
    try:
        deadline = time.monotonic() + 90
        while True:
            probe = subprocess.run(
                [os.path.join(os.path.dirname(sys.executable), 'ray'), 'status',
                 '--address', address],
                capture_output=True,
                text=True,
                env=env,
            )  # fmt: skip
            if probe.returncode == 0 and 'CPU' in probe.stdout:
                break
            assert process.poll() is None, process.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, f'no Ray head at {address}: {probe.stderr[-2000:]}'
            time.sleep(1)
        yield address
    finally:
        os.environ.pop('RAY_AUTH_MODE', None)
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=40)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        process.stderr.close()


def _task_workers() -> list[psutil.Process]:
    found = []
    for process in psutil.process_iter(['cmdline']):
        cmdline = process.info['cmdline'] or []
        if cmdline and cmdline[0].startswith(TASK_PROCESS):
            found.append(process)
    return found


def test_a_worker_killed_mid_batch_costs_no_row_and_repeats_none(head, tmp_path):
    runs = write_fleet(tmp_path / 'runs', 4)
    for copy in range(1, 9):  # 36 recordings: the batch outlasts the kill
        for path in runs:
            (tmp_path / 'runs' / f'{path.stem}-{copy}.mcap').write_bytes(path.read_bytes())
    recordings = sorted(str(p) for p in (tmp_path / 'runs').glob('*.mcap'))
    batch = subprocess.Popen(
        [
            sys.executable, '-m', 'crash_analysis', 'batch', 'resolve', str(tmp_path / 'runs'),
            '--out', str(tmp_path / 'out'), '--address', head, '--restitution', '0.1', '0.05',
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    killed = None
    deadline = time.monotonic() + 120
    while killed is None and batch.poll() is None and time.monotonic() < deadline:
        for worker in _task_workers():
            try:
                worker.send_signal(signal.SIGKILL)
            except psutil.NoSuchProcess:
                continue
            killed = worker.pid
            break
        time.sleep(0.01)
    stdout, stderr = batch.communicate(timeout=300)
    assert killed is not None, f'no task was seen running: {stderr}'
    assert not psutil.pid_exists(killed) or psutil.Process(killed).status() == 'zombie'
    assert batch.returncode == 0, stderr
    rows = pq.read_table(tmp_path / 'out' / 'batch-resolve.parquet').to_pylist()
    keys = [(r['recording'], r['variant'], r['impact']) for r in rows]
    assert len(keys) == len(set(keys)) == 2 * len(recordings)
    assert sorted({r['recording'] for r in rows}) == recordings
    assert {r['status'] for r in rows} == {'ok'}
    assert f'{len(recordings)}/{len(recordings)} recordings' in stderr


def test_the_monte_carlo_on_the_cluster_is_bit_identical_to_the_local_loop(head):
    mc = [str(EXAMPLE), '--monte-carlo', '24', '--chunk-samples', '8', '--json']
    args = [*mc, '--seed', '7']
    local = run_command('reconstruct', *args)
    assert local.returncode == 0, local.stderr
    remote = run_command('reconstruct', *args, '--address', head)
    assert remote.returncode == 0, remote.stderr
    here, there = json.loads(local.stdout), json.loads(remote.stdout)
    assert here['monte_carlo']['samples'] == 24
    assert there == here  # every percentile, to the last bit (JSON keeps the repr)
    # (that another seed gives other samples: test/reconstruct/test_monte_carlo.py)
