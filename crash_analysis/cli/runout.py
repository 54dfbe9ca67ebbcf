"""The ``python -m crash_analysis runout`` command: move a case's vehicles to rest on their tyres.

A run-out case (YAML or JSON, docs/runout.md) gives each vehicle's chassis and its state at
the start of its run-out; every vehicle is moved on its own (the vehicles of a case do not
interact), all of them in one batch call of the integrator. This module is an adapter: it
reads the file and prints; the physics is in :mod:`crash_analysis.core.runout`.
"""

import argparse
import json
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np

from crash_analysis.bag.case_files import read_mapping
from crash_analysis.core.errors import CommandError, program, run_command
from crash_analysis.core.runout import ChassisArrays, integrate_runouts, RunOutResult, Trajectory
from crash_analysis.core.runout.case import runout_case_from_mapping, RunOutCase
from crash_analysis.core.runout.dynamics import OMEGA, VX, VY, X, Y, YAW


DEFAULT_SAMPLE_PERIOD_S = 0.05
MAX_SAMPLES_PER_VEHICLE = 1_000_000


def load_runout_case(path: str | Path) -> RunOutCase:
    """Read a run-out case file (YAML, or JSON by the .json suffix).

    Raises:
        ValueError: The file is malformed or a value is invalid (the message names the file,
            the key and the value).
        OSError: The file cannot be read.
    """
    path = Path(path)
    try:
        data = read_mapping(path)
    except ValueError as error:
        # The YAML parser's message spans lines (a caret under the spot): one error line.
        raise ValueError(' '.join(str(error).split())) from None
    try:
        return runout_case_from_mapping(data)
    except ValueError as error:
        raise ValueError(f'{path}: {error}') from None


def run_case(case: RunOutCase) -> RunOutResult:
    """Move every vehicle of `case` to rest (or its time limit), recording its trajectory."""
    return integrate_runouts(
        ChassisArrays.of(case.chassis), case.start_state, max_time_s=case.max_time_s, record=True
    )


def sample_times(end_s: float, period_s: float) -> np.ndarray:
    """Return 0, period, 2 period, ... before end_s, and end_s itself (s), shape (K,)."""
    count = math.ceil(end_s / period_s) if end_s > 0.0 else 0
    times = period_s * np.arange(count)
    # A sample within a nanosecond of the end is the end.
    times = times[times < end_s - 1e-9]
    return np.append(times, end_s)


def _state_dict(t_s: float, state: np.ndarray) -> dict[str, Any]:
    return {
        't_s': float(t_s),
        'position_m': [float(state[X]), float(state[Y])],
        'yaw_rad': float(state[YAW]),
        'velocity_mps': [float(state[VX]), float(state[VY])],
        'yaw_rate_rad_s': float(state[OMEGA]),
    }


def _trajectory(trajectory: Trajectory, end_s: float, period_s: float) -> list[dict[str, Any]]:
    return [_state_dict(t, trajectory.at(float(t))) for t in sample_times(end_s, period_s)]


def result_dict(case: RunOutCase, result: RunOutResult, sample_period_s: float) -> dict[str, Any]:
    """Return the JSON document of a run-out: per vehicle its rest and trajectory (SI units)."""
    assert result.trajectories is not None
    vehicles = []
    for i, vehicle_id in enumerate(case.vehicle_ids):
        end_s = float(result.end_time_s[i])
        vehicles.append(
            {
                'id': vehicle_id,
                'rest_position_m': [float(v) for v in result.rest_position_m[i]],
                'rest_yaw_rad': float(result.rest_yaw_rad[i]),
                'rest_time_s': end_s,
                'path_length_m': float(result.path_length_m[i]),
                'at_rest': bool(result.at_rest[i]),
                'trajectory': _trajectory(result.trajectories[i], end_s, sample_period_s),
            }
        )
    return {
        'vehicles': vehicles,
        'road': {
            'friction': case.road.friction,
            'rolling_resistance': case.road.rolling_resistance,
        },
        'max_time_s': case.max_time_s,
    }


def format_result(case: RunOutCase, result: RunOutResult) -> str:
    """Return a readable table of where each vehicle came to rest (SI units, heading in deg)."""
    width = max(12, *(len(i) + 2 for i in case.vehicle_ids))
    lines = [
        f'road friction {case.road.friction:g}, rolling resistance '
        f'{case.road.rolling_resistance:g}, time limit {case.max_time_s:g} s; '
        'each vehicle on its own (no collisions between them)',
        f'{"vehicle":<{width}}{"rest x m":>10}{"rest y m":>10}{"heading deg":>13}'
        f'{"time s":>9}{"path m":>9}{"at rest":>9}',
    ]
    for i, vehicle_id in enumerate(case.vehicle_ids):
        x, y = result.rest_position_m[i]
        lines.append(
            f'{vehicle_id:<{width}}{x:10.3f}{y:10.3f}'
            f'{math.degrees(result.rest_yaw_rad[i]):13.2f}{result.end_time_s[i]:9.3f}'
            f'{result.path_length_m[i]:9.3f}{"yes" if result.at_rest[i] else "no":>9}'
        )
    if not np.all(result.at_rest):
        lines.append(
            f'at rest "no": still moving when the time limit of {case.max_time_s:g} s ended '
            'the run-out (max_time_s)'
        )
    return '\n'.join(lines)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=program('runout'),
        description=(
            'Move each vehicle of a run-out case (YAML or JSON) from its start state to rest '
            'on its four tyres (brush tyre model, no ROS). Every vehicle moves on its own: '
            'the vehicles of one case do not collide with each other (resolve and the scenario '
            'player search for secondary impacts). Format: docs/runout.md.'
        ),
    )
    parser.add_argument('case', type=Path, help='run-out case file, SI units, world frame')
    parser.add_argument(
        '--json', action='store_true', help='print the result and trajectories as JSON'
    )
    parser.add_argument(
        '--sample-period',
        type=float,
        default=DEFAULT_SAMPLE_PERIOD_S,
        metavar='S',
        help=f'period of the JSON trajectory samples, s (default {DEFAULT_SAMPLE_PERIOD_S})',
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``runout CASE [--json] [--sample-period S]``; return 0, or 2 on bad input."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['runout']:
        argv = argv[1:]
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    return run_command('runout', lambda: _runout(args), bad_input=(ValueError,))


def _runout(args: argparse.Namespace) -> int:
    period = args.sample_period
    if not (math.isfinite(period) and period > 0.0):
        raise CommandError(f'--sample-period must be a finite number of seconds > 0, got {period}')
    case = load_runout_case(args.case)
    if case.max_time_s / period > MAX_SAMPLES_PER_VEHICLE:
        raise CommandError(
            f'--sample-period {period:g} s gives more than {MAX_SAMPLES_PER_VEHICLE} samples per '
            f'vehicle over max_time_s {case.max_time_s:g} s: take a longer period'
        )
    result = run_case(case)
    if args.json:
        text = json.dumps(result_dict(case, result, period), indent=2, allow_nan=False)
    else:
        text = format_result(case, result)
    # Flushed here, so that a reader that closed the pipe is seen while the command runs.
    print(text, flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
