"""The main job: the paper's crash played through a live ROS 2 graph, recorded and visualised.

Starts the installed `solver`, `recorder` and `scenario` executables on a private ROS domain,
collects the impact result, stops everything cleanly, prints the result next to the paper's
Tables 1 and 2, and writes `runs/<scenario>-<UTC time>.mcap` with its `.rrd` beside it.
"""

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import datetime
import json
import math
import os
import pathlib
import shutil
import signal
import subprocess
import sys

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from crash_analysis_msgs.msg import ImpactResult, PlanarState

from crash_analysis.bag.case_files import load_scenario
from crash_analysis.core.contact import StateSample
from crash_analysis.core.errors import CommandError, print_error, program, run_command
from crash_analysis.core.impact import ImpactSettings, paper
from crash_analysis.core.pipeline import solve_contact
from crash_analysis.core.runout import runout_for, TyreRunOut
from crash_analysis.core.units import KMH_PER_MPS
from crash_analysis.nodes.impact_collector import ImpactCollector
from crash_analysis.ros.conversion import contact_event_from_impact_msg
from crash_analysis.ros.domain import DomainLease, explicit_domain_id, lease_domain
from crash_analysis.ros.topics import IMPACTS_TOPIC
from crash_analysis.viz.rerun_logger import save_rrd
from crash_analysis.viz.run_data import run_from_recording, RunOutSettings


NS_PER_S = 1_000_000_000
W = 16  # column width of the comparison table
SHUTDOWN_TIMEOUT_S = 15.0
DOMAIN_ID_RANGE = range(0, 233)  # rmw's limit, as ROS_DOMAIN_ID is checked


def _installed(executable: str) -> pathlib.Path:
    prefix = pathlib.Path(get_package_prefix('crash_analysis'))
    path = prefix / 'lib' / 'crash_analysis' / executable
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path} is not an executable: build the package first (./dev)')
    return path


def _share(relative: str) -> pathlib.Path:
    return pathlib.Path(get_package_share_directory('crash_analysis')) / relative


@dataclass(frozen=True)
class RunDomain:
    """The ROS domain of a run, why it is that one, and the lease held on it (if leased)."""

    domain_id: int
    description: str
    lease: DomainLease | None = None


def choose_domain(domain_id: int | None, *, environ: Mapping[str, str] | None = None) -> RunDomain:
    """Return the run's domain: ``domain_id`` (--domain-id), else ROS_DOMAIN_ID, else a lease.

    The lease (held until released or this process exits) keeps every other run on this host
    that leases its domain off this one. Raises ValueError naming a bad --domain-id or
    ROS_DOMAIN_ID.
    """
    if domain_id is not None:
        if domain_id not in DOMAIN_ID_RANGE:
            raise ValueError(f'--domain-id must be in 0-232, got {domain_id}')
        return RunDomain(domain_id, 'from --domain-id')
    explicit = explicit_domain_id(dict(os.environ if environ is None else environ))
    if explicit is not None:
        return RunDomain(explicit, 'from ROS_DOMAIN_ID')
    lease = lease_domain()
    return RunDomain(lease.domain_id, 'leased: no other run on this host uses it', lease)


def private_ros_environment(
    domain_id: int, *, environ: Mapping[str, str] | None = None
) -> dict[str, str]:
    """Return ``environ`` (default: this process's) on ``domain_id``, discovery on localhost."""
    env = dict(os.environ if environ is None else environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['TELEMETRY_ENABLED'] = 'false'
    return env


def viewer_command(rrd_path: pathlib.Path, *, search_path: str | None = None) -> str:
    """Return the command that opens ``rrd_path`` in Rerun: ``rerun`` when it is on the PATH.

    Otherwise the viewer is the one of the project's virtual environment, reached through
    ``./dev shell``. ``search_path`` replaces PATH (for tests).
    """
    if shutil.which('rerun', path=search_path) is not None:
        return f'rerun {rrd_path}'
    return f'./dev shell rerun {rrd_path}'


def _stop(name: str, process: subprocess.Popen) -> int:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=SHUTDOWN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        process.kill()
        print(
            f'main: {name} did not stop on SIGINT within {SHUTDOWN_TIMEOUT_S} s: killed',
            file=sys.stderr,
        )
        return -9


def _fmt(value: float | None, digits: int = 2) -> str:
    return (
        '-'
        if value is None or (isinstance(value, float) and math.isnan(value))
        else (f'{value:.{digits}f}')
    )


def comparison_table(impact: ImpactResult, scenario_path: pathlib.Path) -> str:
    """Return the run's impact next to the paper's Tables 1 and 2 and a smooth-model solve."""
    e = impact.restitution
    vehicles = (impact.vehicle_1, impact.vehicle_2)
    tab1 = paper.published_row(paper.TABLE_1_PC_CRASH, e)
    tab2 = paper.published_row(paper.TABLE_2_SMOOTH, e)
    # The same detected contact through the paper's model family, momentum-consistent.
    smooth = None
    try:
        scenario = load_scenario(scenario_path)
        properties = {v.properties.vehicle_id: v.properties for v in scenario.vehicles}
        event = contact_event_from_impact_msg(impact)
        smooth = solve_contact(
            event, properties, ImpactSettings(model='smooth', restitution=e)
        ).result
    except (ValueError, RuntimeError) as error:
        print(f'main: smooth-model comparison not available: {error}', file=sys.stderr)

    def speed(state: PlanarState) -> float:
        return math.hypot(state.vx, state.vy) * KMH_PER_MPS

    header = (
        f'{"":34}{"this run":>{W}}{"smooth":>{W}}{"paper T1":>{W}}{"paper T2":>{W}}\n'
        f'{"":34}{impact.model:>{W}}{"world":>{W}}{"PC-Crash":>{W}}{"smooth":>{W}}\n'
    )
    rows = []
    for k, vehicle in enumerate(vehicles):
        name = vehicle.vehicle_id
        smooth_vehicle = smooth.vehicles[k] if smooth else None
        smooth_speed = (
            math.hypot(*smooth_vehicle.velocity_mps) * KMH_PER_MPS if smooth_vehicle else None
        )
        smooth_yaw = smooth_vehicle.yaw_rate_rad_s if smooth_vehicle else None
        smooth_dv = smooth_vehicle.delta_v_magnitude_mps * KMH_PER_MPS if smooth_vehicle else None
        rows.append(
            f'{name + " speed before (km/h)":34}{_fmt(speed(vehicle.pre_impact), 1):>{W}}'
            f'{"":>{W}}{_fmt(paper.SPEED_BEFORE_KMH[k], 1):>{W}}'
            f'{_fmt(paper.SPEED_BEFORE_KMH[k], 1):>{W}}'
        )
        rows.append(
            f'{name + " speed after (km/h)":34}{_fmt(speed(vehicle.post_impact), 1):>{W}}'
            f'{_fmt(smooth_speed, 1):>{W}}'
            f'{_fmt(tab1.speed_after_kmh[k] if tab1 else None, 1):>{W}}'
            f'{_fmt(tab2.speed_after_kmh[k] if tab2 else None, 1):>{W}}'
        )
        rows.append(
            f'{name + " yaw rate after (1/s)":34}{_fmt(vehicle.post_impact.yaw_rate):>{W}}'
            f'{_fmt(smooth_yaw):>{W}}'
            f'{_fmt(tab1.yaw_rate_after_rad_s[k] if tab1 else None):>{W}}'
            f'{_fmt(tab2.yaw_rate_after_rad_s[k] if tab2 else None):>{W}}'
        )
        rows.append(
            f'{name + " delta-V (km/h)":34}'
            f'{_fmt(vehicle.delta_v_magnitude * KMH_PER_MPS, 1):>{W}}'
            f'{_fmt(smooth_dv, 1):>{W}}'
        )
    impulse = math.hypot(impact.impulse.x, impact.impulse.y)
    rows.append(
        f'{"impulse (N*s)":34}{_fmt(impulse, 0):>{W}}'
        f'{_fmt(math.hypot(*smooth.impulse_ns) if smooth else None, 0):>{W}}'
        f'{_fmt(tab1.impulse_ns if tab1 else None, 0):>{W}}'
        f'{_fmt(tab2.impulse_ns if tab2 else None, 0):>{W}}'
    )
    rows.append(
        f'{"energy dissipated (kJ)":34}{_fmt(impact.energy_dissipated / 1e3, 1):>{W}}'
        f'{_fmt(smooth.energy.dissipated_j / 1e3 if smooth else None, 1):>{W}}'
    )
    normal_deg = math.degrees(math.atan2(impact.contact_normal.y, impact.contact_normal.x))
    arms = [
        v.lever_arm.x * impact.contact_normal.y - v.lever_arm.y * impact.contact_normal.x
        for v in vehicles
    ]
    contact = (
        f'contact at {impact.header.stamp.sec + impact.header.stamp.nanosec / NS_PER_S:.6f} s '
        f'({impact.contact_feature}); regime {impact.regime}, e = {e}\n'
        f'  normal {normal_deg:.2f} deg (paper: {paper.NORMAL_ANGLE_DEG:.0f} deg); lever arms '
        f'r x n: {arms[0]:.3f} m, {arms[1]:.3f} m (paper, from Tab. 2: '
        f'{paper.LEVER_ARM_M[0]:.3f} m, {paper.LEVER_ARM_M[1]:.3f} m)\n'
        f'  residuals: linear {impact.linear_momentum_residual:.1e}, angular '
        f'{impact.angular_momentum_residual:.1e}, energy {impact.energy_residual:.1e}\n'
    )
    return contact + header + '\n'.join(rows)


def rest_table(impacts: Sequence[ImpactResult], scenario_path: pathlib.Path) -> str:
    """Return where each vehicle comes to rest after its last impact, by the scenario's run-out.

    The run-out is the scenario player's (same model, road and post-impact states), computed
    here from the published post-impact states, so it is the rest pose even when the played
    duration ended before the vehicles stopped.
    """
    scenario = load_scenario(scenario_path)
    properties = {v.properties.vehicle_id: v.properties for v in scenario.vehicles}
    last: dict[str, StateSample] = {}
    for impact in impacts:
        stamp_ns = impact.header.stamp.sec * NS_PER_S + impact.header.stamp.nanosec
        for vehicle in (impact.vehicle_1, impact.vehicle_2):
            state = vehicle.post_impact
            last[vehicle.vehicle_id] = StateSample(
                vehicle.vehicle_id,
                stamp_ns,
                (state.x, state.y),
                state.yaw,
                (state.vx, state.vy),
                state.yaw_rate,
            )
    road = f'road friction {scenario.runout_friction:g}'
    if scenario.runout_model == 'tyres':
        road += f', rolling resistance {scenario.rolling_resistance:g}'
    lines = [
        f'rest positions ({scenario.runout_model} run-out, {road}):',
        f'{"":14}{"x (m)":>9}{"y (m)":>9}{"heading (deg)":>15}{"rest after (s)":>16}'
        f'{"path (m)":>10}',
    ]
    for vehicle_id, start in last.items():
        if vehicle_id not in properties:
            lines.append(f'  {vehicle_id:<12}not in the scenario')
            continue
        runout = runout_for(
            start,
            properties[vehicle_id],
            friction=scenario.runout_friction,
            model=scenario.runout_model,
            rolling_resistance=scenario.rolling_resistance,
            max_time_s=scenario.runout_max_time_s,
        )
        rest = runout.state_at(runout.rest_ns)
        after_s = (runout.rest_ns - start.stamp_ns) / NS_PER_S
        moving = isinstance(runout, TyreRunOut) and not runout.at_rest
        path = f'{runout.path_length_m:>10.2f}' if isinstance(runout, TyreRunOut) else f'{"-":>10}'
        lines.append(
            f'  {vehicle_id:<12}{rest.position_m[0]:>9.2f}{rest.position_m[1]:>9.2f}'
            f'{math.degrees(rest.yaw_rad):>15.1f}{after_s:>16.2f}{path}'
            + ('  (still moving at the time limit)' if moving else '')
        )
    return '\n'.join(lines)


def build_parser() -> argparse.ArgumentParser:
    """Return the main job's command-line parser."""
    parser = argparse.ArgumentParser(prog=program('main'), description=__doc__)
    parser.add_argument(
        '--scenario',
        type=pathlib.Path,
        default=None,
        help='scenario YAML (default: the shipped scenarios/paper_crash.yaml)',
    )
    parser.add_argument(
        '--params',
        type=pathlib.Path,
        default=None,
        help='solver parameter file (default: the shipped config/solver.yaml)',
    )
    parser.add_argument(
        '--runs',
        type=pathlib.Path,
        default=pathlib.Path('runs'),
        help='directory for the MCAP and .rrd of the run (default runs/)',
    )
    parser.add_argument(
        '--rate',
        type=float,
        default=1.0,
        help='real-time factor of the scenario player (0 = fast as possible)',
    )
    parser.add_argument('--no-record', action='store_true', help='do not record the run')
    parser.add_argument(
        '--domain-id',
        type=int,
        default=None,
        help='ROS domain id of the run, 0-232 (default: ROS_DOMAIN_ID when '
        'set, else a domain no other run on this host uses)',
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the main job; exit 0 when the run produced an impact and every process stopped."""
    return run_command('main', lambda: _run(build_parser().parse_args(argv)))


def _checked_inputs(options: argparse.Namespace) -> tuple[pathlib.Path, pathlib.Path]:
    """Return the scenario and parameter files; CommandError naming a bad option."""
    scenario = options.scenario or _share('scenarios/paper_crash.yaml')
    params = options.params or _share('config/solver.yaml')
    try:
        load_scenario(scenario)
    except ValueError as error:
        raise CommandError(str(error)) from None
    if not params.is_file():
        raise CommandError(f'--params: no such file {str(params)!r}')
    if not options.rate >= 0.0:
        raise CommandError(f'--rate must be >= 0, got {options.rate}')
    return scenario, params


def _run(options: argparse.Namespace) -> int:
    scenario, params = _checked_inputs(options)
    try:
        domain = choose_domain(options.domain_id)
    except ValueError as error:
        raise CommandError(str(error)) from None
    try:
        return _run_on(domain, options, scenario, params)
    finally:
        if domain.lease is not None:
            domain.lease.release()


def _run_on(
    domain: RunDomain, options: argparse.Namespace, scenario: pathlib.Path, params: pathlib.Path
) -> int:
    env = private_ros_environment(domain.domain_id)
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    options.runs.mkdir(parents=True, exist_ok=True)
    mcap_path = options.runs / f'{scenario.stem}-{stamp}.mcap'
    print(
        f'main: ROS_DOMAIN_ID={domain.domain_id} ({domain.description}), scenario {scenario}, '
        f'parameters {params}'
    )

    collector = ImpactCollector(IMPACTS_TOPIC)
    processes: dict[str, subprocess.Popen] = {}
    codes: dict[str, int] = {}
    try:
        processes['solver'] = subprocess.Popen(
            [
                str(_installed('solver')),
                '--ros-args',
                '--params-file',
                str(params),
                '-p',
                'use_sim_time:=true',
            ],
            env=env,
        )
        if not options.no_record:
            # The run's own record of what moved the vehicles after an impact: view draws the
            # tyre marks on that road, resolve re-simulates with it by default.
            runout = RunOutSettings.of_scenario(load_scenario(scenario)).parameters()
            processes['recorder'] = subprocess.Popen(
                [
                    str(_installed('recorder')),
                    '--output',
                    str(mcap_path),
                    '--parameters-from',
                    'solver',
                    *(
                        arg
                        for name, value in runout.items()
                        for arg in ('--param', f'{name}={json.dumps(value)}')
                    ),
                ],
                env=env,
            )
        if not collector.wait_for_publisher(timeout_s=30.0):
            print_error('main', 'the solver did not come up within 30 s')
        # The player starts once the solver (and the recorder) subscribe to every state topic.
        subscribers = 1 if options.no_record else 2
        player = subprocess.Popen(
            [
                str(_installed('scenario')),
                str(scenario),
                '--rate',
                str(options.rate),
                '--subscribers',
                str(subscribers),
            ],
            env=env,
        )
        collector.spin_while(player, timeout_s=120.0)
        codes['scenario'] = _stop('scenario', player)
        collector.spin_until_impact(timeout_s=5.0)
        collector.spin_for(0.2)
    finally:
        for name in ('recorder', 'solver'):
            if name in processes:
                codes[name] = _stop(name, processes[name])
        impacts = list(collector.impacts)
        collector.close()
    failed = {name: code for name, code in codes.items() if code != 0}
    if not impacts:
        print_error('main', 'no impact result was published')
        return 1
    print(f'\nmain: {len(impacts)} impact result(s) on /crash_analysis/impacts\n')
    print(comparison_table(impacts[0], scenario))
    print()
    print(rest_table(impacts, scenario))
    if not options.no_record and 'recorder' not in failed:
        print(f'\nmain: recorded {mcap_path}')
        rrd_path = mcap_path.with_suffix('.rrd')
        try:
            save_rrd([run_from_recording(mcap_path)], rrd_path)
            print(
                f'main: Rerun recording {rrd_path}\nmain: open it with: {viewer_command(rrd_path)}'
            )
        except (ValueError, OSError) as error:
            print_error('main', f'could not write {rrd_path}: {error}')
            failed['rerun'] = 1
    if failed:
        print_error('main', f'exit codes {failed}')
        return 1
    return 0
