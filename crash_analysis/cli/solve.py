"""Impact case files (YAML or JSON) and the ``python -m crash_analysis solve`` command.

A case file holds the impact model, its coefficients, the contact plane and two vehicles in
SI units and the world frame (see docs/mechanics.md).  A case in the paper's own convention
(``convention: paper``) may instead give Zalewski's scalar inputs under ``paper_vehicles``.
This module is an adapter: it reads files and prints; the physics is in
:mod:`crash_analysis.core.impact`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path
import sys
from typing import Any

from crash_analysis.bag.case_files import read_mapping
from crash_analysis.core.errors import (
    CommandError,
    EXIT_PHYSICS_CHECK,
    program,
    run_command,
)
from crash_analysis.core.impact import (
    BodyState,
    ContactPlane,
    CONVENTIONS,
    ImpactCheckError,
    ImpactResult,
    ImpactSettings,
    MODELS,
    paper_crash_bodies,
    solve_impact,
)
from crash_analysis.core.units import KMH_PER_MPS


_SETTINGS_KEYS = (
    'model',
    'restitution',
    'friction',
    'impulse_ratio',
    'impulse_ratio_of_critical',
    'convention',
)
_TOP_KEYS = frozenset(_SETTINGS_KEYS) | {'contact', 'vehicles', 'paper_vehicles', 'description'}
_VEHICLE_KEYS = frozenset(
    {
        'id',
        'mass_kg',
        'yaw_inertia_kg_m2',
        'position_m',
        'velocity_mps',
        'yaw_rate_rad_s',
        'yaw_rad',
        'fixed',
    }
)
_PAPER_KEYS = frozenset(
    {
        'id',
        'mass_kg',
        'yaw_inertia_kg_m2',
        'speed_mps',
        'speed_kmh',
        'rho_deg',
        'lever_arm_m',
        'yaw_rate_rad_s',
        'normal_distance_m',
    }
)
_CONTACT_KEYS = frozenset({'point_m', 'normal'})


def _mapping(where: str, value: Any, allowed: frozenset[str]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ValueError(f'{where} must be a mapping, got {value!r}')
    unknown = sorted(set(value) - allowed)
    if unknown:
        raise ValueError(
            f'{where}: unknown key(s) {", ".join(map(str, unknown))}; '
            f'allowed: {", ".join(sorted(allowed))}'
        )
    return value


def _required(where: str, data: dict[str, Any], key: str) -> Any:
    if key not in data:
        raise ValueError(f'{where}: missing key {key!r}')
    return data[key]


def _vehicles(where: str, value: Any) -> list[Any]:
    if not isinstance(value, list) or len(value) != 2:
        raise ValueError(f'{where} must list exactly two vehicles, got {value!r}')
    return value


def _paper_case(data: dict[str, Any]) -> tuple[BodyState, BodyState, ContactPlane]:
    rows = []
    for k, item in enumerate(_vehicles('paper_vehicles', data['paper_vehicles'])):
        where = f'paper_vehicles[{k}]'
        row = _mapping(where, item, _PAPER_KEYS)
        if ('speed_mps' in row) == ('speed_kmh' in row):
            raise ValueError(f'{where}: give exactly one of speed_mps, speed_kmh')
        if 'speed_mps' in row:
            speed = float(row['speed_mps'])
        else:
            speed = float(row['speed_kmh']) / KMH_PER_MPS
        rows.append(
            {
                'id': str(row.get('id', f'vehicle{k + 1}')),
                'speed': speed,
                **{
                    key: _required(where, row, key)
                    for key in (
                        'mass_kg',
                        'yaw_inertia_kg_m2',
                        'rho_deg',
                        'lever_arm_m',
                        'yaw_rate_rad_s',
                    )
                },
                'normal_distance_m': row.get('normal_distance_m', 0.0),
            }
        )

    def pair(key: str) -> tuple[Any, Any]:
        return rows[0][key], rows[1][key]

    return paper_crash_bodies(
        ids=pair('id'),
        mass_kg=pair('mass_kg'),
        yaw_inertia_kg_m2=pair('yaw_inertia_kg_m2'),
        speed_mps=pair('speed'),
        rho_deg=pair('rho_deg'),
        lever_arm_m=pair('lever_arm_m'),
        yaw_rate_rad_s=pair('yaw_rate_rad_s'),
        normal_distance_m=pair('normal_distance_m'),
    )


def load_case(path: str | Path) -> tuple[BodyState, BodyState, ContactPlane, ImpactSettings]:
    """Read an impact case file (YAML, or JSON by the .json suffix).

    Returns:
        (vehicle 1, vehicle 2, contact plane, settings), SI units, world frame.

    Raises:
        ValueError: The file is malformed or a value is invalid (the message names it).
        OSError: The file cannot be read.
    """
    path = Path(path)
    data = _mapping(str(path), read_mapping(path), _TOP_KEYS)
    settings = ImpactSettings(**{k: data[k] for k in _SETTINGS_KEYS if k in data})
    if 'paper_vehicles' in data:
        if 'vehicles' in data or 'contact' in data:
            raise ValueError(f'{path}: give either paper_vehicles or vehicles and contact')
        body1, body2, plane = _paper_case(data)
        return body1, body2, plane, settings
    contact = _mapping('contact', _required(str(path), data, 'contact'), _CONTACT_KEYS)
    plane = ContactPlane(
        _required('contact', contact, 'point_m'), _required('contact', contact, 'normal')
    )
    bodies = []
    for k, item in enumerate(_vehicles('vehicles', _required(str(path), data, 'vehicles'))):
        where = f'vehicles[{k}]'
        row = _mapping(where, item, _VEHICLE_KEYS)
        fixed = bool(row.get('fixed', False))
        bodies.append(
            BodyState(
                id=str(row.get('id', f'vehicle{k + 1}')),
                mass_kg=row.get('mass_kg', math.inf)
                if fixed
                else _required(where, row, 'mass_kg'),
                yaw_inertia_kg_m2=(
                    row.get('yaw_inertia_kg_m2', math.inf)
                    if fixed
                    else _required(where, row, 'yaw_inertia_kg_m2')
                ),
                position_m=_required(where, row, 'position_m'),
                velocity_mps=row.get('velocity_mps', (0.0, 0.0))
                if fixed
                else _required(where, row, 'velocity_mps'),
                yaw_rate_rad_s=row.get('yaw_rate_rad_s', 0.0)
                if fixed
                else _required(where, row, 'yaw_rate_rad_s'),
                yaw_rad=row.get('yaw_rad', 0.0),
                fixed=fixed,
            )
        )
    return bodies[0], bodies[1], plane, settings


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=program('solve'),
        description='Solve one planar vehicle impact from a case file (YAML or JSON).',
    )
    parser.add_argument('case', type=Path, help='case file, SI units, world frame')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')
    parser.add_argument('--model', choices=MODELS)
    parser.add_argument('--convention', choices=CONVENTIONS)
    parser.add_argument('--restitution', type=float, help='coefficient e in [0, 1]')
    parser.add_argument('--friction', type=float, help='inter-vehicle friction (kudlich_slibar)')
    ratio = parser.add_mutually_exclusive_group()
    ratio.add_argument(
        '--impulse-ratio', type=float, help='brach: |Pt/Pn| >= 0, applied against the slip at C'
    )
    ratio.add_argument(
        '--impulse-ratio-of-critical', type=float, help='brach: |Pt/Pn| as a fraction >= 0 of mu0'
    )
    return parser


def _override(settings: ImpactSettings, args: argparse.Namespace) -> ImpactSettings:
    changes: dict[str, Any] = {}
    for key in ('model', 'convention', 'restitution', 'friction'):
        if getattr(args, key) is not None:
            changes[key] = getattr(args, key)
    if args.impulse_ratio is not None:
        changes.update(impulse_ratio=args.impulse_ratio, impulse_ratio_of_critical=None)
    if args.impulse_ratio_of_critical is not None:
        changes.update(
            impulse_ratio_of_critical=args.impulse_ratio_of_critical, impulse_ratio=None
        )
    return dataclasses.replace(settings, **changes) if changes else settings


def format_result(result: ImpactResult) -> str:
    """Return a readable table of an impact result (SI units)."""
    lines = [
        f'model {result.model}, regime {result.regime}, convention {result.convention}, '
        f'restitution {result.restitution:g}'
    ]
    if result.convention == 'paper':
        lines.append(
            "paper convention (Zalewski's own decomposition): NOT momentum-consistent; "
            'vectors are (n, t) components'
        )
    pn, pt = result.normal_impulse_ns, result.tangential_impulse_ns
    lines.append(
        f'impulse on vehicle 2: ({result.impulse_ns[0]:.1f}, {result.impulse_ns[1]:.1f}) '
        f'N s, Pn {pn:.1f} N s, Pt {pt:.1f} N s'
    )
    lines.append(
        f'impulse ratio Pt/Pn {result.impulse_ratio:.4f}, critical mu0 '
        f'{result.critical_impulse_ratio:.4f}'
    )
    ub, ua = result.relative_velocity_before_mps, result.relative_velocity_after_mps
    lines.append(
        f'relative velocity at C (n, t): before ({ub[0]:.3f}, {ub[1]:.3f}) m/s, '
        f'after ({ua[0]:.3f}, {ua[1]:.3f}) m/s'
    )
    header = (
        f'{"vehicle":<12}{"speed km/h":>11}{"vx m/s":>9}{"vy m/s":>9}{"yaw 1/s":>9}'
        f'{"dV km/h":>9}{"dw 1/s":>9}{"PDOF deg":>9}{"clock":>6}{"EES km/h":>9}'
    )
    lines.append(header)
    for v in result.vehicles:
        pdof = f'{v.pdof_deg:9.1f}' if math.isfinite(v.pdof_deg) else f'{"-":>9}'
        ees = f'{v.ees_mps * KMH_PER_MPS:9.1f}' if math.isfinite(v.ees_mps) else f'{"-":>9}'
        clock = f'{v.pdof_clock:6d}' if v.pdof_clock else f'{"-":>6}'
        lines.append(
            f'{v.id:<12}{v.speed_mps * KMH_PER_MPS:11.2f}{v.velocity_mps[0]:9.3f}'
            f'{v.velocity_mps[1]:9.3f}{v.yaw_rate_rad_s:9.3f}'
            f'{v.delta_v_magnitude_mps * KMH_PER_MPS:9.2f}{v.delta_yaw_rate_rad_s:9.3f}'
            f'{pdof}{clock}{ees}'
        )
    e = result.energy
    lines.append(
        f'kinetic energy: before {e.kinetic_before_j:.1f} J, after '
        f'{e.kinetic_after_j:.1f} J, dissipated {e.dissipated_j:.1f} J '
        f'(normal {e.dissipated_normal_j:.1f}, '
        f'tangential {e.dissipated_tangential_j:.1f})'
    )
    r = result.residuals
    lines.append(
        f'residuals: linear momentum {r.linear_momentum:.2e}, angular momentum '
        f'{r.angular_momentum:.2e}, energy {r.energy:.2e}'
    )
    lines.extend(f'warning: {w}' for w in result.warnings)
    lines.extend(f'violation: {v}' for v in result.violations)
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run ``solve CASE [options]``; return 0, 2 on bad input, 3 on a failed physics check."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['solve']:
        argv = argv[1:]
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    return run_command('solve', lambda: _solve(args), bad_input=(ValueError,))


def _solve(args: argparse.Namespace) -> int:
    body1, body2, plane, settings = load_case(args.case)
    settings = _override(settings, args)
    try:
        result = solve_impact(body1, body2, plane, settings)
    except ImpactCheckError as exc:
        raise CommandError(f'impact check failed: {exc}', EXIT_PHYSICS_CHECK) from None
    text = json.dumps(result.to_dict(), indent=2) if args.json else format_result(result)
    # Flushed here, so that a reader that closed the pipe is seen while the command runs.
    print(text, flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
