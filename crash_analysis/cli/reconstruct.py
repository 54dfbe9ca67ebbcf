"""Reconstruction: from the evidence to the pre-impact speeds, with their uncertainty.

`python -m crash_analysis reconstruct CASE.yaml [--json] [--monte-carlo N] [--seed S]
[--out DIR] [--report FILE.html]` reads a reconstruction case (docs/reconstruction.md), fits
its unknowns to its evidence (a global search, then a local polish: crash_analysis.reconstruct
.fit), optionally refits N seeded Monte Carlo samples of the uncertain inputs and the evidence's
errors (crash_analysis.reconstruct.monte_carlo), and prints a table (or the JSON document with
``--json``). ``--out`` writes the document, the samples' CSV and the figures; ``--report`` one
self-contained HTML page. `reconstruct RUN.mcap --unknown speed ...` builds the case from a
recorded run (its impact poses and rest poses; cli.reconstruct_recording) and prints the
recorded truth beside the fit. No ROS graph is used.
"""

import argparse
from collections.abc import Callable
import csv
from dataclasses import dataclass
import json
import math
from pathlib import Path
import sys
import tempfile
from typing import Any

import numpy as np

from crash_analysis.bag.case_files import read_mapping
from crash_analysis.bag.errors import RecordingError
from crash_analysis.batch.cluster import check_options
from crash_analysis.cli.batch_options import add_cluster_arguments
from crash_analysis.core.errors import CommandError, EXIT_FAILED, program, run_command
from crash_analysis.core.reconstruct.case import case_from_mapping, ReconstructionCase
from crash_analysis.core.reconstruct.evidence import observed_and_sigma, predicted
from crash_analysis.core.reconstruct.sampling import CHUNK_SAMPLES
from crash_analysis.core.units import KMH_PER_MPS


COMMAND = 'reconstruct'
DEFAULT_SEED = 1
UNITS = {
    'speed_mps': 'm/s',
    'velocity_angle_rad': 'rad',
    'restitution': '',
    'friction': '',
    'road_friction': '',
}
RECORDING_UNKNOWNS = ('speed', 'direction', 'restitution', 'friction', 'road_friction')


def build_parser() -> argparse.ArgumentParser:
    """Return the command's argument parser."""
    parser = argparse.ArgumentParser(
        prog=program(COMMAND),
        description='Fit the unknowns of a crash (speeds, ...) to its evidence (rest positions, '
        '...), with their uncertainty. docs/reconstruction.md.',
    )
    parser.add_argument(
        'case', help='a case file (YAML, or JSON by its suffix) or a recorded run (.mcap)'
    )
    parser.add_argument('--json', action='store_true', help='print the result document as JSON')
    parser.add_argument(
        '--monte-carlo',
        type=int,
        default=0,
        metavar='N',
        help='refit N seeded samples of the uncertain inputs and the evidence errors',
    )
    parser.add_argument(
        '--seed',
        type=int,
        default=DEFAULT_SEED,
        help=f'seed of the global search and the Monte Carlo draws (default {DEFAULT_SEED})',
    )
    parser.add_argument(
        '--chunk-samples',
        type=int,
        default=CHUNK_SAMPLES,
        metavar='K',
        help=f'Monte Carlo samples per seeded chunk, the unit of work (default {CHUNK_SAMPLES}); '
        'the same seed and K give the same samples',
    )
    add_cluster_arguments(parser, default=None)
    parser.add_argument(
        '--out', metavar='DIR', help='write result.json, samples.csv and the PNGs here'
    )
    parser.add_argument('--report', metavar='FILE.html', help='write a self-contained HTML report')
    parser.add_argument(
        '--unknown',
        action='append',
        choices=RECORDING_UNKNOWNS,
        help='with a recording: an unknown to fit (repeatable; default speed)',
    )
    parser.add_argument(
        '--impact-index',
        type=int,
        default=0,
        help='with a recording: which of its impacts (0: the first)',
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command; return its exit status."""
    args = build_parser().parse_args(argv)
    return run_command(COMMAND, lambda: _run(args), bad_input=(ValueError, RecordingError))


def _run(args: argparse.Namespace) -> int:
    if args.monte_carlo < 0:
        raise CommandError(f'--monte-carlo must be >= 0, got {args.monte_carlo}')
    if args.seed < 0:
        raise CommandError(f'--seed must be >= 0, got {args.seed}')
    if args.chunk_samples < 1:
        raise CommandError(f'--chunk-samples must be >= 1, got {args.chunk_samples}')
    if args.address is None and (args.workers is not None or args.dashboard):
        raise CommandError(
            '--workers and --dashboard size a local Ray cluster: give --address local too'
        )
    path = Path(args.case)
    truth = None
    if path.suffix.lower() == '.mcap':
        from crash_analysis.cli.reconstruct_recording import case_from_recording

        mapping, truth = case_from_recording(
            path, unknowns=args.unknown or ['speed'], impact_index=args.impact_index
        )
    else:
        if args.unknown:
            raise CommandError(
                '--unknown is for a recorded run (.mcap); a case file lists its unknowns'
            )
        mapping = read_mapping(path)
    try:
        case = case_from_mapping(mapping)
    except ValueError as error:
        raise CommandError(f'{path}: {error}') from None
    cluster = None
    if args.address is not None:
        check_options(args.address, args.workers)
        cluster = Cluster(args.address, args.workers, args.dashboard)
    result, mc = solve(
        case,
        args.monte_carlo,
        args.seed,
        quiet=args.json,
        chunk_samples=args.chunk_samples,
        cluster=cluster,
    )
    doc = document(case, result, mc, name=str(path), truth=truth)
    if args.out:
        write_outputs(Path(args.out), doc, mc)
    if args.report:
        write_html(Path(args.report), doc, mc)
    if args.json:
        print(json.dumps(doc, indent=2, allow_nan=False, default=_json_default))
    else:
        print(format_table(doc))
    return 0


@dataclass(frozen=True)
class Cluster:
    """The Ray cluster the Monte Carlo chunks run on (crash_analysis.batch.cluster)."""

    address: str
    workers: int | None = None
    dashboard: bool = False

    def map_chunks(
        self,
        function: Callable[[Any, Any], Any],
        work: list[Any],
        shared: Any,
        done: Callable[[int], None],
    ) -> list[Any]:
        """Refit the chunks as Ray tasks; a chunk that fails for good ends the command."""
        from crash_analysis.batch.cluster import connected
        from crash_analysis.batch.tasks import Failed, map_on_ray

        with connected(self.address, workers=self.workers, dashboard=self.dashboard) as ray:
            parts = map_on_ray(ray, function, work, shared, done)
        for index, part in enumerate(parts):
            if isinstance(part, Failed):
                raise CommandError(
                    f'Monte Carlo chunk {index} failed on Ray: {part.reason}', EXIT_FAILED
                )
        return parts


def solve(
    case: ReconstructionCase,
    samples: int,
    seed: int,
    *,
    quiet: bool = False,
    chunk_samples: int = CHUNK_SAMPLES,
    cluster: Cluster | None = None,
) -> tuple[Any, Any]:
    """Fit the case and, for samples > 0, run its Monte Carlo (here, or on `cluster`).

    Progress bars on a terminal (stderr).
    """
    from crash_analysis.reconstruct.fit import fit, Problem
    from crash_analysis.reconstruct.monte_carlo import monte_carlo

    show = not quiet and sys.stderr.isatty()
    problem = Problem.of(case)
    with _bar(show, None, 'fit', 'evaluations') as bar:
        result = fit(problem, seed=seed, progress=bar.update)
    mc = None
    if samples:
        with _bar(show, samples, 'Monte Carlo', 'samples') as bar:
            mc = monte_carlo(
                result,
                samples,
                seed,
                chunk_samples=chunk_samples,
                progress=bar.update,
                map_chunks=None if cluster is None else cluster.map_chunks,
            )
    return result, mc


def _bar(show: bool, total: int | None, label: str, unit: str) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total, desc=label, unit=f' {unit}', file=sys.stderr, disable=not show, leave=False
    )


# --- the result document ------------------------------------------------------------------


def document(
    case: ReconstructionCase,
    result: Any,
    mc: Any,
    *,
    name: str,
    truth: Any = None,
) -> dict[str, Any]:
    """Return the JSON result document (keys: docs/reconstruction.md)."""
    problem = result.problem
    outcome = result.outcome
    values = dict(zip(problem.names, (float(v) for v in result.best.theta), strict=True))
    sigma = dict(zip(problem.names, (float(v) for v in result.sigma), strict=True))
    items = problem.items
    observed, item_sigma = observed_and_sigma(case, items, outcome)
    fitted = predicted(items, outcome)
    evidence = [
        {
            'name': item.name,
            'unit': item.unit,
            'observed': _finite(observed[0, r]),
            'sigma': _finite(item_sigma[0, r]),
            'fitted': _finite(fitted[0, r]),
            'residual_sigma': _finite(result.best.residuals[r]),
        }
        for r, item in enumerate(items)
    ]
    vehicles = [_vehicle_entry(case, result, mc, k, sigma) for k in range(2)]
    return {
        'case': name,
        'description': case.description,
        'impact_model': {
            'model': case.settings.model,
            'restitution': case.settings.restitution,
            'friction': case.settings.friction,
            'contact_point_m': [float(v) for v in problem.model.contact_point_m],
            'contact_normal': [float(v) for v in problem.model.contact_normal],
            'contact_from': 'case' if case.contact_point_m is not None else 'footprints',
        },
        'road': {'friction': case.road_friction, 'rolling_resistance': case.rolling_resistance},
        'vehicles': vehicles,
        'unknowns': [
            {
                'name': unknown,
                'unit': UNITS[unknown.rsplit('.', 1)[-1]],
                'low': float(low),
                'high': float(high),
                'value': values[unknown],
                'sigma': sigma[unknown],
            }
            for unknown, (low, high) in case.unknowns.items()
        ],
        'uncertain': {
            input_name: {'distribution': d.kind, 'parameters': list(d.parameters), 'mean': d.mean}
            for input_name, d in case.uncertain.items()
        },
        'correlated': [list(pair) for pair in case.correlated],
        'evidence': evidence,
        'cost': float(result.best.cost),
        'evaluations': int(result.evaluations),
        'jacobian': {
            'rows': [item.name for item in items],
            'columns': list(problem.names),
            'values': _matrix(result.best.jacobian),
        },
        'covariance': {'names': list(problem.names), 'values': _matrix(result.covariance)},
        'minima': [
            {
                'values': dict(zip(problem.names, map(float, m.theta), strict=True)),
                'cost': float(m.cost),
            }
            for m in result.minima
        ],
        'unique': bool(result.unique),
        'warnings': list(result.warnings),
        'impact': {'dissipated_j': _finite(outcome.dissipated_j[0])},
        'monte_carlo': None if mc is None else _monte_carlo_entry(mc),
        'truth': truth,
    }


def _vehicle_entry(
    case: ReconstructionCase, result: Any, mc: Any, k: int, sigma: dict[str, float]
) -> dict[str, Any]:
    vehicle = case.vehicles[k]
    props = vehicle.properties
    outcome = result.outcome
    vid = vehicle.vehicle_id
    velocity = outcome.velocity_before_mps[0, k]
    speed = float(np.hypot(*velocity))
    evidence = vehicle.evidence
    entry: dict[str, Any] = {
        'id': vid,
        'length_m': props.length_m,
        'width_m': props.width_m,
        'cg_to_front_m': props.cg_to_front_m,
        'cg_to_left_m': props.cg_to_left_m,
        'mass_kg': float(outcome.inputs[f'{vid}.mass_kg'][0]),
        'impact_position_m': list(vehicle.impact_position_m),
        'impact_yaw_rad': vehicle.impact_yaw_rad,
        'speed_mps': speed,
        'speed_kmh': speed * KMH_PER_MPS,
        'speed_sigma_mps': sigma.get(f'{vid}.speed_mps'),
        'velocity_angle_rad': float(math.atan2(velocity[1], velocity[0])),
        'delta_v_mps': _finite(outcome.delta_v_mps[0, k]),
        'pdof_deg': _finite(outcome.pdof_deg[0, k]),
        'ees_mps': _finite(outcome.ees_mps[0, k]),
        'crush_energy_j': None,
        'crush_ees_mps': None,
        'rest_position_m': [float(v) for v in outcome.rest_position_m[0, k]],
        'rest_yaw_rad': _finite(outcome.rest_yaw_rad[0, k]),
        'rest_time_s': _finite(outcome.rest_time_s[0, k]),
        'at_rest': bool(outcome.at_rest[0, k]),
        'evidence_rest_position_m': None,
        'evidence_rest_yaw_rad': None,
        'sigma_position_m': None,
        'sigma_yaw_rad': None,
    }
    if 'rest_position_m' in evidence:
        position, sigma_position = evidence['rest_position_m']
        entry['evidence_rest_position_m'] = [float(v) for v in position]
        entry['sigma_position_m'] = float(sigma_position)
    if 'rest_yaw_rad' in evidence:
        yaw, sigma_yaw = evidence['rest_yaw_rad']
        entry['evidence_rest_yaw_rad'] = float(yaw)
        entry['sigma_yaw_rad'] = float(sigma_yaw)
    if vehicle.crush is not None:
        from crash_analysis.core.reconstruct.evidence import vehicle_crush_energy_j

        energy = float(vehicle_crush_energy_j(case, outcome, k)[0])
        entry['crush_energy_j'] = energy
        entry['crush_ees_mps'] = math.sqrt(2.0 * energy / entry['mass_kg'])
    if mc is not None:
        for quantity, key in (
            ('speed_mps', 'speed'),
            ('delta_v_mps', 'delta_v'),
            ('ees_mps', 'ees'),
        ):
            band = mc.percentiles[f'{vid}.{quantity}']
            for p in ('p05', 'p50', 'p95'):
                entry[f'{key}_{p}_mps'] = _finite(band[p])
    return entry


def _monte_carlo_entry(mc: Any) -> dict[str, Any]:
    return {
        'samples': mc.samples,
        'seed': mc.seed,
        'chunk_samples': mc.chunk_samples,
        'method': 'refit',
        'valid': int(np.count_nonzero(mc.valid)),
        'percentiles': {
            name: {p: _finite(v) for p, v in band.items()} for name, band in mc.percentiles.items()
        },
    }


def _finite(value: Any) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _matrix(values: np.ndarray) -> list[list[float | None]]:
    return [[_finite(v) for v in row] for row in np.atleast_2d(values)]


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f'not JSON serialisable: {value!r}')


# --- outputs ------------------------------------------------------------------------------


def write_outputs(out: Path, doc: dict[str, Any], mc: Any) -> dict[str, Path]:
    """Write result.json, samples.csv (with a Monte Carlo) and the three PNGs into out."""
    from crash_analysis.reconstruct.plots import write_figures

    out.mkdir(parents=True, exist_ok=True)
    written = {'result': out / 'result.json'}
    written['result'].write_text(
        json.dumps(doc, indent=2, allow_nan=False, default=_json_default) + '\n', encoding='utf-8'
    )
    if mc is not None:
        written['samples'] = out / 'samples.csv'
        write_samples(written['samples'], mc.columns)
    written.update(write_figures(doc, None if mc is None else mc.columns, out))
    return written


def write_samples(path: Path, columns: dict[str, np.ndarray]) -> None:
    """Write the Monte Carlo columns as CSV, one row per sample (sample, valid first)."""
    first = ['sample', 'valid', 'iterations', 'cost']
    names = first + sorted(name for name in columns if name not in first)
    with path.open('w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(names)
        for row in zip(*(columns[name] for name in names), strict=True):
            writer.writerow([_csv_value(v) for v in row])


def _csv_value(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return 'true' if value else 'false'
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return repr(float(value))


def write_html(path: Path, doc: dict[str, Any], mc: Any) -> None:
    """Write the self-contained HTML report (figures drawn into a temporary folder)."""
    from crash_analysis.reconstruct.plots import write_figures
    from crash_analysis.reconstruct.report import write_report

    with tempfile.TemporaryDirectory(prefix='crash_analysis-report-') as folder:
        figures = write_figures(doc, None if mc is None else mc.columns, Path(folder))
        write_report(doc, figures, path)


# --- the table ----------------------------------------------------------------------------


def format_table(doc: dict[str, Any]) -> str:
    """Return the human-readable result: unknowns, per vehicle, evidence, Monte Carlo."""
    lines = [
        f'reconstruction of {doc["case"]}'
        + (f': {doc["description"]}' if doc['description'] else '')
    ]
    model = doc['impact_model']
    lines.append(
        f'impact model {model["model"]} (restitution {model["restitution"]:g}, friction '
        f'{model["friction"]:g}), contact plane from the {model["contact_from"]}; road friction '
        f'{doc["road"]["friction"]:g}'
    )
    lines += ['', 'unknowns (fitted +- 1 sigma from the Jacobian; bounds):']
    for unknown in doc['unknowns']:
        extra = (
            f'  ({unknown["value"] * KMH_PER_MPS:.1f} km/h)' if unknown['unit'] == 'm/s' else ''
        )
        lines.append(
            f'  {unknown["name"]:<28} {unknown["value"]:10.4f} +- {unknown["sigma"]:.4f} '
            f'{unknown["unit"]:<4}{extra}  [{unknown["low"]:g}, {unknown["high"]:g}]'
        )
    mc = doc['monte_carlo']
    lines += ['', 'per vehicle (fit):']
    lines.append(
        f'  {"id":<12} {"speed m/s":>10} {"delta-V m/s":>12} {"PDOF deg":>9} {"EES m/s":>8}'
        '  rest x, y m, yaw rad'
    )
    for v in doc['vehicles']:
        rest = v['rest_position_m']
        lines.append(
            f'  {v["id"]:<12} {v["speed_mps"]:10.3f} {_num(v["delta_v_mps"], 12, 3)} '
            f'{_num(v["pdof_deg"], 9, 1)} {_num(v["ees_mps"], 8, 2)}  '
            f'{rest[0]:.3f}, {rest[1]:.3f}, {_num(v["rest_yaw_rad"], 0, 3)}'
            + ('' if v['at_rest'] else '  (not at rest by max_time_s)')
        )
    lines += ['', 'evidence (observed, fitted, residual in sigmas):']
    for item in doc['evidence']:
        lines.append(
            f'  {item["name"]:<28} {_num(item["observed"], 12, 4)} '
            f'{_num(item["fitted"], 12, 4)} {item["unit"]:<4} sigma {_num(item["sigma"], 0, 4)}  '
            f'{_num(item["residual_sigma"], 7, 2)} sigma'
        )
    lines.append(
        f'  cost (sum of squared residuals) {doc["cost"]:.4g} after {doc["evaluations"]} '
        'evaluations'
    )
    if len(doc['minima']) > 1:
        lines += ['', 'minima found (best first):']
        for minimum in doc['minima']:
            shown = ', '.join(f'{n} {v:.4g}' for n, v in minimum['values'].items())
            lines.append(f'  cost {minimum["cost"]:.4g}: {shown}')
    if mc is not None:
        lines += [
            '',
            f'Monte Carlo: {mc["samples"]} samples refitted (seed {mc["seed"]}), '
            f'{mc["valid"]} valid; percentiles 5 / 50 / 95:',
        ]
        for name, band in mc['percentiles'].items():
            lines.append(
                f'  {name:<28} {_num(band["p05"], 12, 4)} {_num(band["p50"], 12, 4)} '
                f'{_num(band["p95"], 12, 4)}'
            )
    truth = doc.get('truth')
    if truth:
        lines += ['', f'recorded truth ({truth.get("recording", "the recording")}):']
        for unknown in doc['unknowns']:
            recorded = truth.get(unknown['name'])
            if isinstance(recorded, (int, float)):
                lines.append(
                    f'  {unknown["name"]:<28} {recorded:10.4f} {unknown["unit"]:<4} fit - truth '
                    f'{unknown["value"] - recorded:+.4f}'
                )
        for warning in truth.get('warnings') or []:
            lines.append(f'warning: {warning}')
    for warning in doc['warnings']:
        lines.append(f'warning: {warning}')
    return '\n'.join(lines)


def _num(value: float | None, width: int, digits: int) -> str:
    text = '-' if value is None else f'{value:.{digits}f}'
    return f'{text:>{width}}'
