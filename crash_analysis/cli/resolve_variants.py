"""The re-solve of a recorded run, one variant per set of impact settings (no ROS graph).

A variant is the run re-simulated from its first impact on (core.pipeline.resimulate) with its
settings and the run-out model: its impacts, secondary ones included, and each vehicle's
motion after them. `resolve` tables and records the variants (cli/resolve_output.py).
"""

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from crash_analysis.core.contact import StateSample
from crash_analysis.core.impact import ImpactSettings
from crash_analysis.core.pipeline import resimulate, Resimulation, RunOutFactory, SolvedImpact
from crash_analysis.core.runout import DEFAULT_MAX_TIME_S, Road, runout_for
from crash_analysis.core.vehicle import VehicleProperties
from crash_analysis.viz.run_data import (
    properties_from_track,
    RunData,
)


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
