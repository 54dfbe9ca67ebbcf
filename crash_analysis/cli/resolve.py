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

from crash_analysis_msgs.msg import ImpactResult, VehicleState
import numpy as np

from crash_analysis.bag.errors import RecordingError
from crash_analysis.bag.reader import read_messages, recording_info, schema_texts
from crash_analysis.bag.writer import BagWriter, PARAMETERS_METADATA_NAME
from crash_analysis.core.contact import StateSample
from crash_analysis.core.errors import CommandError, EXIT_FAILED, program, run_command
from crash_analysis.core.impact import ImpactSettings, MODEL_SETTINGS, MODELS
from crash_analysis.core.parameters import (
    detector_options_from,
    impact_settings_from,
    NODE_PARAMETERS,
)
from crash_analysis.core.pipeline import resimulate, Resimulation, RunOutFactory, SolvedImpact
from crash_analysis.core.runout import DEFAULT_MAX_TIME_S, Road, runout_for, RUNOUT_MODELS
from crash_analysis.core.units import KMH_PER_MPS
from crash_analysis.core.vehicle import VehicleProperties
from crash_analysis.ros.cdr import compile_flat_deserializer, compile_serializer
from crash_analysis.ros.conversion import impact_msg_from_solved, state_msg_from_sample
from crash_analysis.ros.topics import IMPACTS_TOPIC
from crash_analysis.viz.run_data import (
    IMPACT_TYPE,
    properties_from_track,
    run_from_recording,
    RunData,
    RunOutSettings,
    STATE_TYPE,
)


# Which options of the command each model uses (core.impact); the others are not multiplied.
FRICTION_MODELS = frozenset(m for m, used in MODEL_SETTINGS.items() if 'friction' in used)
IMPULSE_RATIO_MODELS = frozenset(
    m for m, used in MODEL_SETTINGS.items() if 'impulse_ratio' in used
)
DEFAULTS = {spec.name: spec.default for spec in NODE_PARAMETERS}


@dataclass(frozen=True)
class Variant:
    """One set of impact settings and the run it gives: its impacts and re-simulated motion."""

    name: str
    settings: ImpactSettings
    resimulation: Resimulation

    @property
    def impacts(self) -> tuple[SolvedImpact, ...]:
        """Return the variant's impacts in the order they happened."""
        return self.resimulation.impacts

    @property
    def errors(self) -> tuple[str, ...]:
        """Return the variant's failed solves."""
        return self.resimulation.errors


_STATE_STAMP = compile_flat_deserializer(VehicleState)
_SERIALIZE_STATE = compile_serializer(VehicleState)
_SERIALIZE_IMPACT = compile_serializer(ImpactResult)


def samples_of(run: RunData) -> list[StateSample]:
    """Return the run's recorded states as core samples, in stamp order."""
    samples = []
    for track in run.tracks:
        for k in range(track.stamp_ns.size):
            samples.append(
                StateSample(
                    vehicle_id=track.vehicle_id,
                    stamp_ns=int(track.stamp_ns[k]),
                    position_m=(float(track.position_m[k, 0]), float(track.position_m[k, 1])),
                    yaw_rad=float(track.yaw_rad[k]),
                    velocity_mps=(
                        float(track.velocity_mps[k, 0]),
                        float(track.velocity_mps[k, 1]),
                    ),
                    yaw_rate_rad_s=float(track.yaw_rate_rad_s[k]),
                )
            )
    samples.sort(key=lambda s: s.stamp_ns)
    return samples


def vehicle_order(run: RunData) -> list[str]:
    """Return the vehicles in the solver's order: its vehicle_ids parameter, else the impacts'."""
    ids = [t.vehicle_id for t in run.tracks]
    listed = list(run.parameters.get('vehicle_ids', []))
    if listed:
        if set(listed) >= set(ids):
            return [v for v in listed if v in ids]
    order: list[str] = []
    for impact in run.impacts:
        order += [v for v in impact.vehicle_ids if v not in order]
    return order + [v for v in ids if v not in order]


def properties_of(run: RunData) -> dict[str, VehicleProperties]:
    """Return each recorded vehicle's properties; raises ValueError naming one that has none."""
    properties = {}
    for track in run.tracks:
        recorded = properties_from_track(track, run.parameters)
        if recorded is None:
            raise ValueError(
                f'vehicle {track.vehicle_id!r}: the recording has no properties '
                f'(mass, yaw inertia) for it on /vehicles/{track.vehicle_id}/'
                'properties'
            )
        properties[track.vehicle_id] = recorded
    return properties


def runout_factory(
    model: str = 'tyres',
    *,
    friction: float = Road().friction,
    rolling_resistance: float = Road().rolling_resistance,
    max_time_s: float = DEFAULT_MAX_TIME_S,
) -> RunOutFactory:
    """Return what moves a vehicle from its post-impact state: the run-out model named."""

    def motion(start: StateSample, properties: VehicleProperties) -> Any:
        return runout_for(
            start,
            properties,
            friction=friction,
            model=model,
            rolling_resistance=rolling_resistance,
            max_time_s=max_time_s,
        )

    return motion


def solve_variants(
    run: RunData,
    properties: dict[str, VehicleProperties],
    settings_list: Sequence[ImpactSettings],
    runout_of: RunOutFactory,
    **detector_options: Any,
) -> list[Variant]:
    """Re-simulate the run once per settings; a failing solve is kept as the variant's error."""
    samples = samples_of(run)
    order = vehicle_order(run)
    period = sample_period_ns(run)
    return [
        Variant(
            variant_name(settings),
            settings,
            resimulate(
                samples,
                properties,
                order,
                settings,
                runout_of,
                extend_period_ns=period,
                **detector_options,
            ),
        )
        for settings in settings_list
    ]


def sample_period_ns(run: RunData) -> int | None:
    """Return the median period between a vehicle's recorded states (None: too few)."""
    gaps = [np.diff(t.stamp_ns) for t in run.tracks if t.stamp_ns.size > 1]
    joined = np.concatenate(gaps) if gaps else np.zeros(0)
    joined = joined[joined > 0]
    return int(np.median(joined)) if joined.size else None


def rest_poses(variant: Variant) -> dict[str, dict[str, Any]]:
    """Return where each vehicle of the variant's impacts ends its last run-out (SI).

    ``rest_time_s`` is the stamp (s) at which it is at rest, or its time limit ran out
    (``at_rest`` false); vehicles in no impact move as recorded and are not listed.
    """
    poses = {}
    for vehicle_id, motions in variant.resimulation.runouts.items():
        last = motions[-1]
        rest = last.state_at(last.rest_ns)
        poses[vehicle_id] = {
            'rest_position_m': list(rest.position_m),
            'rest_yaw_rad': rest.yaw_rad,
            'rest_time_s': last.rest_ns / 1e9,
            'at_rest': bool(getattr(last, 'at_rest', True)),
        }
    return poses


def variant_name(settings: ImpactSettings) -> str:
    """Return a short file-name-safe name of a variant's settings, one per distinct settings.

    It holds the model and the values that model uses: e (all), mu (kudlich_slibar), r or rc
    (brach: the impulse ratio, |Pt/Pn| or a fraction of the critical one).
    """
    parts = [settings.model, f'e{_number(settings.restitution)}']
    if settings.model == 'kudlich_slibar':
        parts.append(f'mu{_number(settings.friction)}')
    if settings.model == 'brach':
        parts.append(
            f'r{_number(settings.impulse_ratio)}'
            if settings.impulse_ratio is not None
            else f'rc{_number(settings.impulse_ratio_of_critical or 1.0)}'
        )
    return '-'.join(parts)


def _number(value: float) -> str:
    # Short as '%g' where that names the value exactly, else every digit: 0.1 and 0.1000001
    # must not share a name.
    short = f'{value:g}'
    return short if float(short) == value else repr(float(value))


def table_rows(variants: Sequence[Variant]) -> list[dict[str, Any]]:
    """Return one flat row per variant and impact: the numbers a comparison needs."""
    rows = []
    for variant in variants:
        for index, solved in enumerate(variant.impacts):
            result = solved.result
            row: dict[str, Any] = {
                'variant': variant.name,
                'impact': index,
                'pair': '-'.join(solved.event.vehicle_ids),
                'model': result.model,
                'restitution': variant.settings.restitution,
                'friction': (
                    variant.settings.friction
                    if variant.settings.model in FRICTION_MODELS
                    else None
                ),
                'contact_time_s': solved.event.stamp_ns / 1e9,
                'regime': result.regime,
                'impulse_ns': math.hypot(*result.impulse_ns),
                'normal_impulse_ns': result.normal_impulse_ns,
                'tangential_impulse_ns': result.tangential_impulse_ns,
                'critical_impulse_ratio': result.critical_impulse_ratio,
                'energy_dissipated_j': result.energy.dissipated_j,
            }
            for k, outcome in enumerate(result.vehicles, start=1):
                row |= {
                    f'vehicle_{k}': outcome.id,
                    f'speed_after_{k}_kmh': math.hypot(*outcome.velocity_mps) * KMH_PER_MPS,
                    f'yaw_rate_after_{k}_rad_s': outcome.yaw_rate_rad_s,
                    f'delta_v_{k}_kmh': outcome.delta_v_magnitude_mps * KMH_PER_MPS,
                    f'pdof_{k}_deg': outcome.pdof_deg,
                    f'ees_{k}_kmh': outcome.ees_mps * KMH_PER_MPS,
                }
            rows.append(row)
    return rows


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """Return the rows as a fixed-width text table."""
    columns = [
        ('variant', 'variant', '{}'),
        ('impact', '#', '{}'),
        ('contact_time_s', 't s', '{:.3f}'),
        ('regime', 'regime', '{}'),
        ('impulse_ns', 'P (N*s)', '{:.0f}'),
        ('speed_after_1_kmh', "v1' km/h", '{:.1f}'),
        ('speed_after_2_kmh', "v2' km/h", '{:.1f}'),
        ('yaw_rate_after_1_rad_s', "w1' 1/s", '{:.2f}'),
        ('yaw_rate_after_2_rad_s', "w2' 1/s", '{:.2f}'),
        ('delta_v_1_kmh', 'dV1 km/h', '{:.1f}'),
        ('delta_v_2_kmh', 'dV2 km/h', '{:.1f}'),
        ('energy_dissipated_j', 'E diss kJ', None),
    ]
    width = max([len(r['variant']) for r in rows] + [8]) + 2
    pair = max([len(r['pair']) for r in rows] + [4]) + 2
    header = f'{"variant":<{width}}{"pair":<{pair}}' + ''.join(
        f'{title:>11}' for _, title, _ in columns[1:]
    )
    lines = [header]
    for row in rows:
        cells = [f'{row["variant"]:<{width}}{row["pair"]:<{pair}}']
        for key, _, fmt in columns[1:]:
            value = row[key]
            cells.append(f'{value / 1e3:>11.1f}' if fmt is None else f'{fmt.format(value):>11}')
        lines.append(''.join(cells))
    return '\n'.join(lines)


def write_variant_recording(
    source: pathlib.Path,
    target: pathlib.Path,
    variant: Variant,
    *,
    world_frame: str,
    run: RunData,
    note: str,
    runout: RunOutSettings,
) -> None:
    """Write a variant's run: recorded inputs up to each vehicle's first impact, then its motion.

    Only VehicleState inputs are re-simulated; Odometry inputs are copied as recorded. States
    sampled past the recording's end (the run-out continued to rest) are appended. The
    parameter record holds the variant's impact settings and the `runout` that moved it.
    """
    info = recording_info(source)
    schemas = schema_texts(source)
    resimulation = variant.resimulation
    skipped = {t.topic for t in info.topics if t.type_name == IMPACT_TYPE}
    skipped |= {t.topic for t in info.topics if t.topic.endswith('/post_impact_state')}
    vehicle_of = {topic: vehicle_id for vehicle_id, topic in run.input_topics.items()}
    state_topics = {t.topic for t in info.topics if t.type_name == STATE_TYPE}
    impacts_topic = run.impacts_topics[0] if run.impacts_topics else IMPACTS_TOPIC
    with BagWriter(target) as writer:
        for topic in info.topics:
            if topic.topic in skipped:
                continue
            writer.add_topic(
                topic.topic,
                topic.type_name,
                definition=schemas.get(topic.type_name, ''),
                offered_qos_profiles=topic.offered_qos_profiles,
                type_hash=topic.type_hash,
            )
        for message in read_messages(source, decode=False):
            if message.topic in skipped:
                continue
            data = message.data
            vehicle_id = vehicle_of.get(message.topic, '')
            if vehicle_id in resimulation.runouts and message.topic in state_topics:
                sec, nanosec = _STATE_STAMP(data)[:2]
                state = resimulation.state_at(vehicle_id, sec * 1_000_000_000 + nanosec)
                if state is not None:
                    data = _SERIALIZE_STATE(state_msg_from_sample(state, world_frame))
            writer.write(
                message.topic,
                data,
                log_time_ns=message.log_time_ns,
                publish_time_ns=message.publish_time_ns,
            )
        for sample in resimulation.extra_samples:
            topic_name = run.input_topics.get(sample.vehicle_id)
            if topic_name in state_topics:
                writer.write(
                    topic_name,
                    _SERIALIZE_STATE(state_msg_from_sample(sample, world_frame)),
                    log_time_ns=sample.stamp_ns,
                    publish_time_ns=sample.stamp_ns,
                )
        if variant.impacts:
            writer.add_topic(impacts_topic, IMPACT_TYPE)
        for index, solved in enumerate(variant.impacts):
            msg = impact_msg_from_solved(
                solved, frame_id=world_frame, impact_index=index, solve_time_s=0.0
            )
            writer.write(
                impacts_topic,
                _SERIALIZE_IMPACT(msg),
                log_time_ns=solved.event.stamp_ns,
                publish_time_ns=solved.event.stamp_ns,
            )
        settings = variant.settings
        recorded = dict(run.parameters) | {
            'model': settings.model,
            'restitution': settings.restitution,
            'friction': settings.friction,
        }
        recorded |= runout.parameters()
        if settings.impulse_ratio_of_critical is not None:  # a model without ratios keeps them
            recorded |= {
                'impulse_ratio': settings.impulse_ratio_of_critical,
                'impulse_ratio_of_critical': True,
            }
        elif settings.impulse_ratio is not None:
            recorded |= {
                'impulse_ratio': settings.impulse_ratio,
                'impulse_ratio_of_critical': False,
            }
        writer.add_metadata(
            PARAMETERS_METADATA_NAME, {k: json.dumps(v) for k, v in recorded.items()}
        )
        writer.add_metadata(
            'crash_analysis/run',
            {'variant': variant.name, 'source': source.name, 'note': note},
        )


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


def _resolve(options: argparse.Namespace) -> int:
    recording = options.recording
    run = run_from_recording(recording)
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
