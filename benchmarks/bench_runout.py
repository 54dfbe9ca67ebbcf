"""Throughput of the tyre run-out (not a test; run it by hand).

    python benchmarks/bench_runout.py [--pycrash] [--sizes 1 1000 100000] [--loop 200]

Prints run-outs to rest per second of the batch integrator (crash_analysis.core.runout) for
N = 1, 1e3, 1e5 vehicles: the paper's two cars (Audi A8, Mazda 6, chassis of
scenarios/paper_crash.yaml) in random post-impact states (speed 0-20 m/s in any direction,
yaw rate +-3 rad/s, each wheel rolling, braked or locked). In the same run it times, on the
first --loop of those vehicles, a per-vehicle Python loop of the same model (the batch call
with N = 1, one vehicle after another), and prints the ratio of the batch at the largest N
against it, per run-out.

With --pycrash it also puts the two models side by side on two cases: a locked-wheel slide
(textbook distance v^2 / (2 mu g)) and a braked spin (front-left wheel locked, others rolling;
pycrash brakes all four wheels alike, so the peer script wraps pycrash's own tyre function with
a brake fraction per wheel, its 'per_wheel_shim'), printing both rest positions and headings,
and times pycrash on them (4 s of simulated time at its 1 ms step, time to rest prorated)
against a batch of copies of the same two cases. pycrash is GPL: it is never a dependency of
this project; --pycrash installs it into a throwaway virtual environment
(benchmarks/peer_venv.py) and runs it there in its own process (benchmarks/pycrash_peer.py).
"""

import argparse
import math
import os
from pathlib import Path
import sys
import time


for _var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ[_var] = '1'

import numpy as np  # noqa: E402


HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from crash_analysis.core.runout import (  # noqa: E402
    Chassis,
    ChassisArrays,
    integrate_runouts,
    Road,
    STANDARD_GRAVITY_MPS2,
    start_states,
)


ROAD = Road(friction=0.8, rolling_resistance=0.015)
# The paper's cars as scenarios/paper_crash.yaml gives them (manufacturers' data, estimates).
CARS = {
    'audi': dict(
        mass_kg=2300.0,
        yaw_inertia_kg_m2=4277.0,
        cg_to_front_axle_m=1.384,
        cg_to_rear_axle_m=2.944 - 1.384,
        track_m=1.629,
        cg_height_m=0.55,
        cornering_stiffness_n_per_rad=60000.0,
    ),
    'mazda': dict(
        mass_kg=1750.0,
        yaw_inertia_kg_m2=2730.0,
        cg_to_front_axle_m=1.124,
        cg_to_rear_axle_m=2.675 - 1.124,
        track_m=1.540,
        cg_height_m=0.53,
        cornering_stiffness_n_per_rad=50000.0,
    ),
}
WHEEL_SETS = (
    (0.0, 0.0, 0.0, 0.0),
    (1.0, 1.0, 1.0, 1.0),
    (0.15, 0.15, 0.15, 0.15),
    (1.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 1.0, 1.0),
    (0.15, 1.0, 0.15, 0.15),
)


def random_cases(n: int, seed: int = 1) -> tuple[list[Chassis], np.ndarray]:
    """Return n chassis and their (n, 8) start states: random post-impact states."""
    rng = np.random.default_rng(seed)
    names = rng.choice(sorted(CARS), n)
    wheels = rng.integers(0, len(WHEEL_SETS), n)
    chassis = [
        Chassis(vehicle_id=str(name), brake=WHEEL_SETS[w], road=ROAD, **CARS[str(name)])
        for name, w in zip(names, wheels, strict=True)
    ]
    speed = rng.uniform(0.0, 20.0, n)
    direction = rng.uniform(-math.pi, math.pi, n)
    velocity = np.stack([speed * np.cos(direction), speed * np.sin(direction)], axis=1)
    states = start_states(
        rng.normal(0.0, 5.0, (n, 2)),
        rng.uniform(-math.pi, math.pi, n),
        velocity,
        rng.uniform(-3.0, 3.0, n),
    )
    return chassis, states


def time_batch(chassis: list[Chassis], states: np.ndarray) -> float:
    """Return the wall time of one batch call over all vehicles."""
    arrays = ChassisArrays.of(chassis)
    start = time.perf_counter()
    integrate_runouts(arrays, states)
    return time.perf_counter() - start


def time_loop(chassis: list[Chassis], states: np.ndarray) -> float:
    """Return the wall time of the same model called once per vehicle (N = 1 each)."""
    arrays = [ChassisArrays.of([c]) for c in chassis]
    start = time.perf_counter()
    for k, one in enumerate(arrays):
        integrate_runouts(one, states[k : k + 1])
    return time.perf_counter() - start


def peer_case(name: str, car: str, wheels, velocity, yaw, yaw_rate) -> dict:
    """Return a case in the peer script's keys (SI, our world frame)."""
    spec = CARS[car]
    return {
        'name': name,
        'mass_kg': spec['mass_kg'],
        'yaw_inertia_kg_m2': spec['yaw_inertia_kg_m2'],
        'wheelbase_m': spec['cg_to_front_axle_m'] + spec['cg_to_rear_axle_m'],
        'cg_to_front_axle_m': spec['cg_to_front_axle_m'],
        'track_m': spec['track_m'],
        'cg_height_m': spec['cg_height_m'],
        'tyre_cornering_stiffness_n_per_rad': spec['cornering_stiffness_n_per_rad'],
        'friction': ROAD.friction,
        'position_m': [0.0, 0.0],
        'yaw_rad': yaw,
        'velocity_mps': list(velocity),
        'yaw_rate_rad_s': yaw_rate,
        'wheels': list(wheels),
        'steer_rad': 0.0,
        'max_time_s': 60.0,
    }


def ours_case(case: dict) -> tuple[Chassis, np.ndarray]:
    """Return our chassis and (1, 8) start state for a peer case."""
    spec = CARS['audi'] if case['mass_kg'] == CARS['audi']['mass_kg'] else CARS['mazda']
    chassis = Chassis(
        vehicle_id=case['name'],
        brake=tuple(case['wheels']),
        road=Road(case['friction'], ROAD.rolling_resistance),
        **spec,
    )
    state = start_states(
        np.array([case['position_m']]),
        np.array([case['yaw_rad']]),
        np.array([case['velocity_mps']]),
        np.array([case['yaw_rate_rad_s']]),
    )
    return chassis, state


def ours(case: dict) -> tuple[np.ndarray, float, float]:
    """Return our rest position, heading and time for a peer case (no time limit)."""
    chassis, state = ours_case(case)
    result = integrate_runouts(ChassisArrays.of([chassis]), state)
    return result.rest_position_m[0], float(result.rest_yaw_rad[0]), float(result.end_time_s[0])


def main() -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[1, 1000, 100000])
    parser.add_argument('--loop', type=int, default=200, help='vehicles timed in the loops')
    parser.add_argument('--pycrash', action='store_true', help='compare with pycrash 0.0.18')
    parser.add_argument('--pycrash-venv', type=Path, default=None)
    options = parser.parse_args()

    largest = max(options.sizes)
    chassis, states = random_cases(largest)
    print(f'tyre run-out, numpy {np.__version__}, one core; random post-impact states')
    rates = {}
    for n in options.sizes:
        elapsed = time_batch(chassis[:n], states[:n])
        rates[n] = n / elapsed
        print(f'  batch   N = {n:>7}: {elapsed:9.3f} s  {rates[n]:12.1f} run-outs/s')
    loop_n = min(options.loop, largest)
    loop_s = time_loop(chassis[:loop_n], states[:loop_n])
    loop_rate = loop_n / loop_s
    print(f'  per-vehicle Python loop, {loop_n} vehicles: {loop_rate:12.1f} run-outs/s')
    print(f'  batch at N = {largest} / per-vehicle loop: {rates[largest] / loop_rate:8.1f} x')

    if not options.pycrash:
        return 0
    from peer_venv import ensure_pycrash_venv, run_pycrash

    python = ensure_pycrash_venv(options.pycrash_venv)
    if python is None:
        print('  pycrash: not installable here; no peer figures')
        return 1
    # pycrash steps at 1 ms for some 25 ms of wall time a step and runs to its time limit:
    # two run-outs to rest, 4 s of simulated time each, with the time to rest prorated.
    speed = 15.0
    side_by_side = [
        peer_case('locked slide', 'audi', (1.0, 1.0, 1.0, 1.0), (speed, 0.0), 0.0, 0.0),
        peer_case('braked spin', 'audi', (1.0, 0.0, 0.0, 0.0), (12.0, 3.0), 0.2, 1.5),
    ]
    for case in side_by_side:
        case |= {'max_time_s': 4.0, 'timing': 'prorated', 'brake_mapping': 'per_wheel_shim'}
    report = run_pycrash(side_by_side, python)
    peer = {r['name']: r for r in report['results']}
    peer_rate = len(side_by_side) / sum(r['wall_time_s'] for r in report['results'])
    ours_chassis, ours_states = zip(*(ours_case(case) for case in side_by_side), strict=True)
    replicas = largest // len(side_by_side)
    batch_s = time_batch(
        list(ours_chassis) * replicas, np.concatenate([np.concatenate(ours_states)] * replicas)
    )
    same_rate = replicas * len(side_by_side) / batch_s
    print(
        f'\n  the two peer cases below, {len(side_by_side)} run-outs to rest: pycrash '
        f'{report.get("pycrash_version", "?")} {peer_rate:.4f} run-outs/s; ours, a batch of '
        f'{replicas * len(side_by_side)} copies: {same_rate:.1f} run-outs/s'
    )
    print(f'  batch of the same cases / pycrash: {same_rate / peer_rate:12.0f} x')
    print(
        f'  batch of the random mix at N = {largest} / pycrash: '
        f'{rates[largest] / peer_rate:12.0f} x'
    )

    print('\n  side by side (rest x, y in m; heading in deg; time in s):')
    textbook = speed**2 / (2.0 * ROAD.friction * STANDARD_GRAVITY_MPS2)
    for case in side_by_side:
        position, yaw, end = ours(case)
        theirs = peer[case['name']]
        print(
            f'    {case["name"]:<13} ours    ({position[0]:7.2f}, {position[1]:7.2f}) '
            f'{math.degrees(yaw):7.1f} deg {end:6.2f} s'
        )
        tp = theirs['rest_position_m']
        print(
            f'    {"":<13} pycrash ({tp[0]:7.2f}, {tp[1]:7.2f}) '
            f'{math.degrees(theirs["rest_yaw_rad"]):7.1f} deg {theirs["rest_time_s"]:6.2f} s'
        )
        if case['name'] == 'locked slide':
            ours_d, peer_d = math.hypot(*position), math.hypot(*tp)
            print(
                f'    {"":<13} distance: ours {ours_d:.3f} m, pycrash {peer_d:.3f} m, '
                f'textbook v^2/(2 mu g) {textbook:.3f} m; pycrash - ours = '
                f'{100 * (peer_d - ours_d) / ours_d:+.2f} %'
            )
    print('\n  pycrash notes:')
    for case in side_by_side:
        print(f'    {case["name"]}: {peer[case["name"]].get("notes", "")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
