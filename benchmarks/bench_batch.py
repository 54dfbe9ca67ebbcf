"""Batch work on Ray against the plain loop (not a test; run it by hand).

    python benchmarks/bench_batch.py [--recordings 500] [--samples 10000] [--skip-mc]
        [--skip-resolve] [--loop-samples N] [--mc-workers 1 2]

1. Writes --recordings simulated runs of the paper crash (scenarios/paper_crash.yaml) with each
   vehicle's speed scaled by a random 0.8..1.2 (crash_analysis.cli.scenario_runs: the
   recorder's MCAP format, no ROS graph), then re-solves all of them with a 3 x 3 grid
   (kudlich_slibar, restitution 0.1 0.05 0.01 x friction 0.2 0.3 0.4) as `batch resolve` does:
   (a) the plain local loop, (b) Ray with 1 worker, (c) Ray with 2 workers, in the same run.
   Prints recordings/s of each, the speed-up of (c) over (b) (the target is >= 1.7 on two
   cores) and of (c) over (a), the cluster's start-up, and Ray's overhead per task: the mean
   round trip of an empty task, and (b)'s time per recording minus (a)'s.
2. Reads the same recordings with the package's reader (a task's first step), and with
   `ray.data.read_mcap`, grouping the messages by file (what a resolve needs before it can
   start: all of a recording), each against (c)'s whole re-solve.
3. Times `reconstruct --monte-carlo --samples` of the worked example
   (scenarios/reconstruction_example.yaml) after one fit: the local loop, Ray with 1 and 2
   workers (chunks of 1024 samples; --mc-workers), samples/s, and checks that the samples
   agree bit for bit (with --loop-samples below --samples, the loop's are the runs' prefix).

OMP/BLAS threads are pinned to one, as the rest of the package's benchmarks do.
"""

import argparse
import os
from pathlib import Path
import sys
import tempfile
import time


for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'
os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')

import numpy as np  # noqa: E402


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from crash_analysis.bag.case_files import load_scenario, read_mapping  # noqa: E402
from crash_analysis.batch.cluster import connected, LOCAL  # noqa: E402
from crash_analysis.batch.tasks import Failed, map_local, map_on_ray  # noqa: E402
from crash_analysis.cli.batch import _parser, resolve_recording  # noqa: E402
from crash_analysis.cli.scenario_runs import write_fleet  # noqa: E402
from crash_analysis.core.impact import ImpactSettings  # noqa: E402
from crash_analysis.core.reconstruct.case import case_from_mapping  # noqa: E402
from crash_analysis.reconstruct.fit import fit, Problem  # noqa: E402
from crash_analysis.reconstruct.monte_carlo import monte_carlo  # noqa: E402
from crash_analysis.viz.run_data import run_from_recording  # noqa: E402


GRID = ['--model', 'kudlich_slibar', '--restitution', '0.1', '0.05', '0.01']
GRID += ['--friction', '0.2', '0.3', '0.4']


def empty_task(item, shared):
    """A task that does nothing: its round trip is Ray's overhead per task."""
    return item


def _rows(results: list) -> list:
    failed = [r for r in results if isinstance(r, Failed)]
    assert not failed, failed[:3]
    return sorted(
        (r['recording'], r['variant'], r['impact'], r['status'], r.get('impulse_ns'))
        for rows in results
        for r in rows
    )


def bench_resolve(paths: list[Path]) -> float:
    options = _parser().parse_args(['resolve', *map(str, paths), '--out', '/nonexistent', *GRID])
    count = len(paths)
    print(f'\n== re-solve {count} recordings x 9 variants ({" ".join(GRID)})')
    start = time.perf_counter()
    local = _rows(map_local(resolve_recording, paths, options))
    t_local = time.perf_counter() - start
    print(f'(a) plain loop        {t_local:8.1f} s  {count / t_local:7.2f} recordings/s')
    times = {}
    for workers in (1, 2):
        start = time.perf_counter()
        with connected(LOCAL, workers=workers) as ray:
            started = time.perf_counter() - start
            # Every worker imports the package once, before the timing.
            map_on_ray(ray, empty_task, list(range(4 * workers)), None)
            start = time.perf_counter()
            rows = _rows(map_on_ray(ray, resolve_recording, paths, options))
            times[workers] = time.perf_counter() - start
            if workers == 1:
                n_empty = 2000
                start = time.perf_counter()
                map_on_ray(ray, empty_task, list(range(n_empty)), None)
                empty = (time.perf_counter() - start) / n_empty
        assert rows == local, 'Ray and the plain loop disagree'
        label = f'({"bc"[workers - 1]}) Ray, {workers} worker{"s" * (workers > 1)}'
        print(
            f'{label:<21} {times[workers]:8.1f} s  {count / times[workers]:7.2f} recordings/s'
            f'   (cluster start-up {started:.1f} s, not counted)'
        )
    print(f'speed-up (c) over (b): {times[1] / times[2]:.2f}x (target >= 1.7x)')
    print(f'speed-up (c) over (a): {t_local / times[2]:.2f}x')
    print(f'empty-task round trip on 1 worker: {empty * 1e3:.2f} ms')
    print(f'(b) - (a) per recording: {(times[1] - t_local) / count * 1e3:.1f} ms')
    print(f'rows: {len(local)}, identical in (a), (b), (c)')
    return times[2]


def bench_read_mcap(paths: list[Path], resolve_s: float) -> None:
    print(f'\n== reading the same {len(paths)} recordings')
    start = time.perf_counter()
    for path in paths:
        run_from_recording(path)
    own = time.perf_counter() - start
    print(
        f"the package's reader, one file after the other (a task's first step): {own:.1f} s "
        f'({len(paths) / own:.1f} recordings/s), {own / resolve_s:.2f}x of the re-solve (c)'
    )
    with connected(LOCAL, workers=2) as ray:
        start = time.perf_counter()
        dataset = ray.data.read_mcap([str(p) for p in paths], include_paths=True)
        groups = dataset.groupby('path').count().take_all()
        elapsed = time.perf_counter() - start
    messages = sum(g['count()'] for g in groups)
    print(
        f'ray.data.read_mcap + group by file, 2 workers: {elapsed:.1f} s for {messages} '
        f'messages in {len(groups)} files ({len(paths) / elapsed:.1f} recordings/s), '
        f"{elapsed / own:.2f}x the package's reader on one core, "
        f'{elapsed / resolve_s:.2f}x of the whole re-solve (c), before any decoding or solving'
    )


def bench_monte_carlo(samples: int, loop_samples: int, workers_list: list[int]) -> None:
    case = case_from_mapping(read_mapping(ROOT / 'scenarios' / 'reconstruction_example.yaml'))
    print(f'\n== Monte Carlo, {samples} samples of the worked example (one fit first)')
    start = time.perf_counter()
    result = fit(Problem.of(case), seed=1)
    print(f'fit: {time.perf_counter() - start:.1f} s')
    start = time.perf_counter()
    here = monte_carlo(result, loop_samples, seed=1)
    t_local = time.perf_counter() - start
    print(
        f'plain loop        {t_local:8.1f} s  {loop_samples / t_local:7.1f} samples/s'
        f'   ({loop_samples} samples)'
    )
    rates = {}
    for workers in workers_list:
        start = time.perf_counter()
        with connected(LOCAL, workers=workers) as ray:
            started = time.perf_counter() - start

            def map_chunks(function, work, shared, done, ray=ray):
                return map_on_ray(ray, function, work, shared, done)

            start = time.perf_counter()
            there = monte_carlo(result, samples, seed=1, map_chunks=map_chunks)
            elapsed = time.perf_counter() - start
        rates[workers] = samples / elapsed
        # The loop's samples are a prefix of the run's (chunks are seeded by their index).
        same = all(
            np.array_equal(there.columns[k][:loop_samples], here.columns[k], equal_nan=True)
            for k in here.columns
        ) and (loop_samples < samples or there.percentiles == here.percentiles)
        print(
            f'Ray, {workers} worker{"s" * (workers > 1)}    {elapsed:8.1f} s  '
            f'{rates[workers]:7.1f} samples/s   (start-up {started:.1f} s; '
            f'bit-identical to the loop: {same})'
        )
    loop_rate = loop_samples / t_local
    for workers, rate in rates.items():
        print(f'speed-up {workers} worker(s) over the loop: {rate / loop_rate:.2f}x')
    if 1 in rates and 2 in rates:
        print(f'speed-up 2 over 1 worker: {rates[2] / rates[1]:.2f}x')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--recordings', type=int, default=500)
    parser.add_argument('--samples', type=int, default=10_000)
    parser.add_argument('--skip-mc', action='store_true')
    parser.add_argument('--skip-resolve', action='store_true')
    parser.add_argument(
        '--loop-samples',
        type=int,
        default=None,
        help='samples of the plain-loop baseline (default --samples; a multiple of 1024 to '
        'compare its samples with the prefix of the Ray runs)',
    )
    parser.add_argument('--mc-workers', type=int, nargs='+', default=[1, 2])
    args = parser.parse_args()
    print(f'{os.cpu_count()} CPUs; Ray {__import__("ray").__version__}')
    if not args.skip_mc and args.skip_resolve:
        bench_monte_carlo(args.samples, args.loop_samples or args.samples, args.mc_workers)
        return 0
    with tempfile.TemporaryDirectory(prefix='bench_batch_') as folder:
        start = time.perf_counter()
        scenario = load_scenario(ROOT / 'scenarios' / 'paper_crash.yaml')
        settings = ImpactSettings(model='kudlich_slibar', restitution=0.1, friction=0.3)
        paths = write_fleet(scenario, Path(folder), args.recordings, settings, seed=2026)
        size = sum(p.stat().st_size for p in paths) / 1e6
        print(
            f'wrote {len(paths)} recordings ({size:.0f} MB) in {time.perf_counter() - start:.1f} s'
        )
        resolve_s = bench_resolve(paths)
        bench_read_mcap(paths, resolve_s)
    if not args.skip_mc:
        bench_monte_carlo(args.samples, args.loop_samples or args.samples, args.mc_workers)
    return 0


if __name__ == '__main__':
    sys.exit(main())
