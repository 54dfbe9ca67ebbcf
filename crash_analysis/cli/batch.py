"""Batch work over many runs: `python -m crash_analysis batch resolve RUNS... --out DIR`.

`batch resolve` applies the `resolve` grid (the same options) to many recordings: files,
folders (every `*.mcap` below them) and glob patterns. Each recording is one Ray task on a
local cluster of this machine's CPUs (`--workers N` of them), on the cluster at `--address`
(`auto`, `HOST:PORT`, `ray://HOST:10001`), or, with `--local`, one after the other in this
process without Ray. Every result goes into one table, `DIR/batch-resolve.parquet` and
`DIR/batch-resolve.csv`: one row per recording x variant x impact with the recording's path and
SHA-256, the variant's parameters, the seed (empty: a re-solve draws nothing at random), the
package version that computed it and the `resolve` command that gives the row again. A
recording that cannot be read, or a variant whose solve failed, becomes a row with status
`error` and the reason; a recording without an impact one with status `no_impact`; the batch
goes on. Progress goes to stderr. Exit 0, 1 when a row is an error, 2 on bad input.
"""

import argparse
from collections.abc import Sequence
import glob
import hashlib
import pathlib
import shlex
import sys
from typing import Any

from crash_analysis import __version__
from crash_analysis.bag.errors import RecordingError
from crash_analysis.batch.cluster import check_options, connected, LOCAL
from crash_analysis.batch.progress import Progress
from crash_analysis.batch.table import write_tables
from crash_analysis.batch.tasks import Failed, map_local, map_on_ray
from crash_analysis.cli.batch_options import add_cluster_arguments
from crash_analysis.cli.resolve import add_variant_arguments, DEFAULTS, resolve_run, settings_grid
from crash_analysis.cli.resolve_output import FRICTION_MODELS, IMPULSE_RATIO_MODELS, table_rows
from crash_analysis.core.errors import CommandError, EXIT_FAILED, program, run_command
from crash_analysis.viz.run_data import run_from_recording


COMMAND = 'batch resolve'
TABLE_STEM = 'batch-resolve'
GLOB_CHARACTERS = frozenset('*?[')
# The columns every row starts with, in this order; the results follow (resolve's table).
KEY_COLUMNS = (
    'recording',
    'recording_sha256',
    'status',
    'error',
    'variant',
    'impact',
    'pair',
    'model',
    'restitution',
    'friction',
    'impulse_ratio',
    'impulse_ratio_of_critical',
    'runout_model',
    'runout_friction',
    'rolling_resistance',
    'seed',
    'package_version',
    'rerun',
)


def recordings_of(paths: Sequence[str]) -> list[pathlib.Path]:
    """Return the recordings the arguments name, each once, in the order given.

    A folder gives its `*.mcap` files (recursively, sorted); a pattern with `*?[` the files it
    matches (sorted). A path that does not exist, or a folder or pattern with no recording,
    raises CommandError naming it.
    """
    found: dict[pathlib.Path, None] = {}
    for text in paths:
        path = pathlib.Path(text)
        if path.is_dir():
            matches = sorted(p for p in path.rglob('*.mcap') if p.is_file())
            if not matches:
                raise CommandError(f'folder {text!r} holds no *.mcap recording')
        elif path.exists():
            matches = [path]
        elif GLOB_CHARACTERS & set(text):
            matches = sorted(pathlib.Path(p) for p in glob.glob(text, recursive=True))
            matches = [p for p in matches if p.is_file()]
            if not matches:
                raise CommandError(f'pattern {text!r} matches no file')
        else:
            raise CommandError(f'recording {text!r} does not exist')
        for match in matches:
            found.setdefault(match, None)
    return list(found)


def file_sha256(path: pathlib.Path) -> str:
    """Return the SHA-256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, 'rb') as stream:
        while block := stream.read(1 << 20):
            digest.update(block)
    return digest.hexdigest()


def rerun_command(path: str, settings: Any, runout: Any) -> str:
    """Return the `resolve` command that computes a variant's rows again (a shell line)."""
    args = ['python', '-m', 'crash_analysis', 'resolve', path, '--model', settings.model]
    args += ['--restitution', repr(settings.restitution)]
    if settings.model in FRICTION_MODELS:
        args += ['--friction', repr(settings.friction)]
    if settings.model in IMPULSE_RATIO_MODELS:
        if settings.impulse_ratio is not None:
            args += ['--impulse-ratio', repr(settings.impulse_ratio)]
        else:
            args += [
                '--impulse-ratio-of-critical',
                repr(settings.impulse_ratio_of_critical or 1.0),
            ]
    args += ['--runout-model', runout.model, '--runout-friction', repr(runout.road.friction)]
    args += ['--rolling-resistance', repr(runout.road.rolling_resistance), '--no-mcap']
    return shlex.join(args)


def resolve_recording(path: pathlib.Path, options: argparse.Namespace) -> list[dict[str, Any]]:
    """Return the rows of one recording re-solved with the options' grid (a Ray task).

    Never raises for a bad recording: what cannot be read or solved is an `error` row.
    """
    base: dict[str, Any] = dict.fromkeys(KEY_COLUMNS)
    base |= {'recording': str(path), 'package_version': __version__}
    try:
        base['recording_sha256'] = file_sha256(path)
        resolved = resolve_run(run_from_recording(path), options)
    except (RecordingError, ValueError, OSError) as error:
        return [base | {'status': 'error', 'error': str(error)}]
    except Exception as error:  # a bug: still one row, the batch goes on
        return [base | {'status': 'error', 'error': f'{type(error).__name__}: {error}'}]
    runout = resolved.runout
    rows = []
    for variant in resolved.variants:
        settings = variant.settings
        ratios = settings.model in IMPULSE_RATIO_MODELS
        row = base | {
            'variant': variant.name,
            'model': settings.model,
            'restitution': settings.restitution,
            'friction': settings.friction if settings.model in FRICTION_MODELS else None,
            'impulse_ratio': settings.impulse_ratio if ratios else None,
            'impulse_ratio_of_critical': settings.impulse_ratio_of_critical if ratios else None,
            'runout_model': runout.model,
            'runout_friction': runout.road.friction,
            'rolling_resistance': runout.road.rolling_resistance,
            'rerun': rerun_command(str(path), settings, runout),
        }
        for result in table_rows([variant]):
            rows.append(
                row
                | {k: v for k, v in result.items() if k not in row}
                | {
                    'status': 'ok',
                    'impact': result['impact'],
                    'pair': result['pair'],
                }
            )
        for reason in variant.errors:
            rows.append(row | {'status': 'error', 'error': reason})
        if not variant.impacts and not variant.errors:
            rows.append(row | {'status': 'no_impact'})
    return rows


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=program('batch'), description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest='command', required=True, metavar='resolve')
    resolve = commands.add_parser(
        'resolve',
        prog=program(COMMAND),
        help='re-solve many recordings with the resolve grid',
        description='re-solve many recordings with the options of resolve; one table of rows',
    )
    resolve.add_argument(
        'runs', nargs='+', help='recordings: MCAP files, folders of them, glob patterns'
    )
    resolve.add_argument(
        '--out', type=pathlib.Path, required=True, help='folder for batch-resolve.parquet/.csv'
    )
    add_cluster_arguments(resolve)
    resolve.add_argument(
        '--force', action='store_true', help='overwrite the tables of an earlier batch'
    )
    add_variant_arguments(resolve)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run a batch command; exit 0, 1 when a row is an error, 2 on bad input."""
    options = _parser().parse_args(argv)
    return run_command(COMMAND, lambda: _batch_resolve(options), bad_input=(ValueError,))


def _batch_resolve(options: argparse.Namespace) -> int:
    check_options(options.address, options.workers)
    if options.local and (
        options.address != LOCAL or options.workers is not None or options.dashboard
    ):
        raise CommandError('--local runs without Ray: it takes no --address/--workers/--dashboard')
    settings_grid(options, DEFAULTS)  # a value out of range is refused before any work
    recordings = recordings_of(options.runs)
    out: pathlib.Path = options.out
    paths = out / f'{TABLE_STEM}.parquet', out / f'{TABLE_STEM}.csv'
    existing = [str(p) for p in paths if p.exists()]
    if existing and not options.force:
        raise CommandError(
            f'refusing to overwrite {", ".join(existing)} (an earlier batch?); '
            'give --force, or another --out'
        )
    out.mkdir(parents=True, exist_ok=True)
    progress = Progress(program(COMMAND), len(recordings), 'recordings')
    if options.local:
        results = map_local(resolve_recording, recordings, options, lambda _: progress.update())
    else:
        with connected(
            options.address, workers=options.workers, dashboard=options.dashboard
        ) as ray:
            results = map_on_ray(
                ray, resolve_recording, recordings, options, lambda _: progress.update()
            )
    rows: list[dict[str, Any]] = []
    for recording, result in zip(recordings, results, strict=True):
        if isinstance(result, Failed):
            result = [
                dict.fromkeys(KEY_COLUMNS)
                | {'recording': str(recording), 'status': 'error', 'error': result.reason}
            ]
        rows.extend(result)
    write_tables(rows, *paths)
    failed = sorted({row['recording'] for row in rows if row['status'] == 'error'})
    for row in rows:
        if row['status'] == 'error':
            where = row['recording'] + (f' ({row["variant"]})' if row['variant'] else '')
            reason = str(row['error']).removeprefix(f'{row["recording"]}: ')
            print(f'{program(COMMAND)}: error: {where}: {reason}', file=sys.stderr)
    solved = sum(1 for row in rows if row['status'] == 'ok')
    print(
        f'{len(recordings)} recording(s): {solved} impact row(s), '
        f'{sum(row["status"] == "no_impact" for row in rows)} without an impact, '
        f'{len(failed)} with an error'
    )
    for path in paths:
        print(f'{program(COMMAND)}: wrote {path}')
    return EXIT_FAILED if failed else 0
