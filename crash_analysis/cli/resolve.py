"""Offline re-solve: a recorded run's inputs through the detector and other impact settings.

`python -m crash_analysis resolve RUN.mcap --restitution 0.1 0.05 0.01 [--model ...]` reads
the recorded vehicle states and properties, finds the contacts again with the contact
detector, solves every impact once per variant (the product of the values given), and writes
a comparison table (stdout, CSV and JSON) and one MCAP per variant. No ROS graph is used.

Each variant is re-simulated from its first impact on (core.pipeline.resimulate): the vehicles
of an impact move from the variant's post-impact states by the run-out model (`--runout-model`,
`--runout-friction`, `--rolling-resistance`; by default the run-out the recording names, else the
tyre model on friction 0.8) at the recorded stamps, and the contact detector runs over that
motion, so an impact of the re-simulated run-out (a secondary impact) is found, solved and
recorded too. In a variant's MCAP the states before a vehicle's first impact are the recorded
ones (bytes copied); after it, its re-simulated run-out, continued past the recording's end at
the recorded sample period until it is at rest.
"""

import argparse
from collections.abc import Sequence
import csv
from dataclasses import dataclass
import itertools
import json
import math
import pathlib
import sys
from typing import Any

import numpy as np

from crash_analysis.bag.errors import RecordingError
from crash_analysis.bag.reader import read_messages
from crash_analysis.cli.resolve_output import (
    format_table,
    FRICTION_MODELS,
    IMPULSE_RATIO_MODELS,
    table_rows,
    write_variant_recording,
)
from crash_analysis.cli.resolve_variants import (
    properties_of,
    rest_poses,
    runout_factory,
    solve_variants,
    Variant,
)
from crash_analysis.core.errors import CommandError, EXIT_FAILED, program, run_command
from crash_analysis.core.impact import ImpactSettings, MODELS
from crash_analysis.core.parameters import (
    detector_options_from,
    impact_settings_from,
    NODE_PARAMETERS,
)
from crash_analysis.core.runout import Road, RUNOUT_MODELS
from crash_analysis.viz.run_data import (
    run_from_recording,
    RunData,
    RunOutSettings,
)


DEFAULTS = {spec.name: spec.default for spec in NODE_PARAMETERS}


def recorded_values(run: RunData) -> dict[str, Any]:
    """Return the solver parameters the run used: the defaults, its record, its first impact.

    The parameter record holds every setting; the first recorded impact's model and
    restitution (set at run time, perhaps after the record was taken) win over it.
    """
    values = DEFAULTS | {k: v for k, v in run.parameters.items() if k in DEFAULTS}
    if run.impacts:
        values |= {'model': run.impacts[0].model, 'restitution': run.impacts[0].restitution}
    elif not run.parameters:  # a run with only a crash_analysis/run record (older files)
        if run.properties.get('model') in MODELS:
            values['model'] = run.properties['model']
        if 'restitution' in run.properties:
            values['restitution'] = float(run.properties['restitution'])
    return values


def runout_settings(options: argparse.Namespace, recorded: RunOutSettings) -> RunOutSettings:
    """Return the run-out of the variants: the options given, else the recording's settings."""
    road = Road(
        recorded.road.friction if options.runout_friction is None else options.runout_friction,
        recorded.road.rolling_resistance
        if options.rolling_resistance is None
        else options.rolling_resistance,
    )
    return RunOutSettings(
        model=options.runout_model or recorded.model,
        road=road,
        max_time_s=recorded.max_time_s,
    )


def settings_grid(options: argparse.Namespace, values: dict[str, Any]) -> list[ImpactSettings]:
    """Return each distinct combination of the values given, per model of the values it uses.

    smooth uses the restitution, kudlich_slibar the restitution and the friction, brach the
    restitution and the impulse ratios (|Pt/Pn| and a fraction of the critical one); a value
    or a model given twice counts once. Raises ValueError naming a value out of range.
    """
    recorded = impact_settings_from(values)
    models = _distinct(options.model or [recorded.model])
    restitutions = _distinct(options.restitution or [recorded.restitution])
    frictions = _distinct(options.friction or [recorded.friction])
    ratios: list[tuple[float | None, float | None]] = _distinct(
        [(r, None) for r in options.impulse_ratio or []]
        + [(None, r) for r in options.impulse_ratio_of_critical or []]
    ) or [(recorded.impulse_ratio, recorded.impulse_ratio_of_critical)]
    grid = []
    for model in models:
        model_frictions = frictions if model in FRICTION_MODELS else [recorded.friction]
        model_ratios = ratios if model in IMPULSE_RATIO_MODELS else [(None, None)]
        for e, mu, (absolute, relative) in itertools.product(
            restitutions, model_frictions, model_ratios
        ):
            grid.append(
                ImpactSettings(
                    model=model,
                    restitution=e,
                    friction=mu,
                    impulse_ratio=absolute,
                    impulse_ratio_of_critical=relative,
                )
            )
    return _distinct(grid)


def _distinct(values: Sequence[Any]) -> list[Any]:
    return list(dict.fromkeys(values))


def unused_options(options: argparse.Namespace, models: Sequence[str]) -> list[str]:
    """Return the options given that none of `models` uses (they change nothing)."""
    unused = []
    if options.friction and not set(models) & FRICTION_MODELS:
        unused.append('--friction')
    for flag, values in (
        ('--impulse-ratio', options.impulse_ratio),
        ('--impulse-ratio-of-critical', options.impulse_ratio_of_critical),
    ):
        if values and not set(models) & IMPULSE_RATIO_MODELS:
            unused.append(flag)
    return unused


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f'must be a number > 0, got {text!r}')
    return value


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f'must be a number >= 0, got {text!r}')
    return value


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=program('resolve'), description=__doc__.splitlines()[0])
    parser.add_argument('recording', type=pathlib.Path, help='a run recorded to MCAP')
    add_variant_arguments(parser)
    parser.add_argument(
        '--out',
        type=pathlib.Path,
        default=None,
        help='directory for the table and the variant MCAPs (default: beside the recording)',
    )
    parser.add_argument('--no-mcap', action='store_true', help='write only the table')
    parser.add_argument(
        '--force',
        action='store_true',
        help='overwrite the table and variant MCAPs of an earlier resolve',
    )
    return parser


def add_variant_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options that make the variants: the impact grid and the run-out after it."""
    parser.add_argument(
        '--model', nargs='+', choices=MODELS, help='impact models (default: the recorded one)'
    )
    parser.add_argument(
        '--restitution',
        nargs='+',
        type=float,
        help='coefficients e in [0, 1] (default: the recorded one)',
    )
    parser.add_argument(
        '--friction',
        nargs='+',
        type=float,
        help='inter-vehicle friction, kudlich_slibar only (default: the recorded one)',
    )
    parser.add_argument(
        '--impulse-ratio',
        nargs='+',
        type=float,
        help='brach only: |Pt/Pn| >= 0, applied against the slip at C',
    )
    parser.add_argument(
        '--impulse-ratio-of-critical',
        nargs='+',
        type=float,
        help='brach only: |Pt/Pn| as a fraction >= 0 of the critical ratio mu0 '
        '(default: the recorded ratio)',
    )
    defaults = RunOutSettings()
    parser.add_argument(
        '--runout-friction',
        type=_positive,
        default=None,
        help='tyre-road friction of the re-simulated run-out (default: the recorded one, '
        f'else {defaults.road.friction:g})',
    )
    parser.add_argument(
        '--runout-model',
        choices=RUNOUT_MODELS,
        default=None,
        help='run-out model after an impact: the vehicle on its tyres or the simple Coulomb '
        f'slide of the CG (default: the recorded one, else {defaults.model})',
    )
    parser.add_argument(
        '--rolling-resistance',
        type=_non_negative,
        default=None,
        help='tyres model: rolling-resistance coefficient (default: the recorded one, else '
        f'{defaults.road.rolling_resistance:g})',
    )


def main(argv: list[str] | None = None) -> int:
    """Re-solve a recording; exit 0, 2 on bad input, 1 when a variant's solve failed."""
    options = _parser().parse_args(argv)
    return run_command(
        'resolve', lambda: _resolve(options), bad_input=(RecordingError, ValueError)
    )


def output_paths(
    out: pathlib.Path, stem: str, variants: Sequence[Variant], *, mcap: bool
) -> list[pathlib.Path]:
    """Return every file a resolve writes into `out`: the table (CSV, JSON), the MCAPs."""
    paths = [out / f'{stem}-resolve.csv', out / f'{stem}-resolve.json']
    if mcap:
        paths += [out / f'{stem}-{variant.name}.mcap' for variant in variants]
    return paths


def _check_outputs(paths: Sequence[pathlib.Path], recording: pathlib.Path, *, force: bool) -> None:
    """Refuse, before anything is written, outputs that exist (unless forced) or leave `out`."""
    for path in paths:
        if path.parent.resolve() != paths[0].parent.resolve():
            raise CommandError(f'output {str(path)!r} leaves the output folder')
        if path.resolve() == recording.resolve():
            raise CommandError(f'output {str(path)!r} is the recording itself')
    existing = [str(p) for p in paths if p.exists()]
    if existing and not force:
        raise CommandError(
            f'refusing to overwrite {", ".join(existing)} (an earlier resolve?); '
            'give --force to overwrite all of it, or another --out'
        )


@dataclass(frozen=True)
class Resolved:
    """A run re-solved: its variants, the grid they came from, the run-out, the values used."""

    variants: list[Variant]
    grid: list[ImpactSettings]
    runout: RunOutSettings
    values: dict[str, Any]


def resolve_run(run: RunData, options: argparse.Namespace) -> Resolved:
    """Re-simulate `run` once per variant of the options (`add_variant_arguments`).

    Raises ValueError naming a value out of range.
    """
    properties = properties_of(run)
    values = recorded_values(run)
    grid = settings_grid(options, values)
    runout = runout_settings(options, run.runout)
    runout_of = runout_factory(
        runout.model,
        friction=runout.road.friction,
        rolling_resistance=runout.road.rolling_resistance,
        max_time_s=runout.max_time_s,
    )
    variants = solve_variants(run, properties, grid, runout_of, **detector_options_from(values))
    return Resolved(variants, grid, runout, values)


def _resolve(options: argparse.Namespace) -> int:
    recording = options.recording
    run = run_from_recording(recording)
    resolved = resolve_run(run, options)
    variants, grid, runout, values = (
        resolved.variants,
        resolved.grid,
        resolved.runout,
        resolved.values,
    )
    if not any(v.impacts or v.errors for v in variants):
        raise CommandError(
            f'{recording}: the detector finds no impact in the recorded states', EXIT_FAILED
        )
    if not options.no_mcap:
        # The run's own topics were read (and their chunks checked) above; a variant's MCAP
        # copies every topic, so every chunk must be readable before anything is written.
        for _ in read_messages(recording, decode=False):
            pass
    out = options.out or recording.parent
    stem = recording.stem
    paths = output_paths(out, stem, variants, mcap=not options.no_mcap)
    _check_outputs(paths, recording, force=options.force)
    models = _distinct([settings.model for settings in grid])
    for flag in unused_options(options, models):
        print(
            f'{program("resolve")}: warning: {flag} applies to none of the models '
            f'{", ".join(models)}; ignored',
            file=sys.stderr,
        )
    out.mkdir(parents=True, exist_ok=True)
    rows = table_rows(variants)
    csv_path, json_path, *mcap_paths = paths
    with open(csv_path, 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]) if rows else ['variant'])
        writer.writeheader()
        writer.writerows(rows)
    json_path.write_text(
        json.dumps(
            {
                'recording': str(recording),
                'rows': rows,
                'errors': {v.name: list(v.errors) for v in variants if v.errors},
                'rest': {v.name: rest_poses(v) for v in variants},
            },
            indent=2,
            default=lambda v: float(v) if isinstance(v, np.floating) else str(v),
        )
    )
    written = [csv_path, json_path]
    frame = str(values['world_frame'])
    for variant, target in zip(variants if mcap_paths else (), mcap_paths, strict=True):
        target.unlink(missing_ok=True)  # checked above: an earlier resolve's, and --force
        if variant.errors:
            continue  # a variant with a failed solve has no run to show
        try:
            write_variant_recording(
                recording,
                target,
                variant,
                world_frame=frame,
                run=run,
                note=f'states after each impact re-simulated: run-out model '
                f'{runout.model}, road friction {runout.road.friction:g}'
                + (
                    f', rolling resistance {runout.road.rolling_resistance:g}'
                    if runout.model == 'tyres'
                    else ''
                ),
                runout=runout,
            )
        except BaseException:
            target.unlink(missing_ok=True)
            raise
        written.append(target)
    failed = [v for v in variants if v.errors]
    for variant in failed:
        print(
            f'{program("resolve")}: error: variant {variant.name}: {"; ".join(variant.errors)}',
            file=sys.stderr,
        )
    # Printed last: a reader that stops early (`resolve ... | head`) costs no file and no error.
    counts = sorted({len(v.impacts) for v in variants})
    print(
        f'{recording}: {"/".join(map(str, counts))} impact(s), {len(variants)} variant(s), '
        f'run-out model {runout.model}\n'
    )
    print(format_table(rows))
    print()
    for path in written:
        print(f'{program("resolve")}: wrote {path}')
    sys.stdout.flush()
    return EXIT_FAILED if failed else 0
