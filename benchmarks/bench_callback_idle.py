"""The solver's contact callback in one process, hot and after the process has idled.

    ./dev shell python benchmarks/bench_callback_idle.py [--episodes 300]
        [--idle-ms 0,0.1,1,15] [--domain 132]

No second process and no subscriber: a SolverNode is built from bench_solver_node.py's
parameters and its raw state callback is called directly with serialized VehicleState bytes,
the latency episodes of that benchmark (a0, b0, a1, then b1, the sample that completes the
contact). Before b1 the process sleeps --idle-ms (bench_solver_node.py waits 15 ms), then b1's
callback is timed, stage by stage, with time.perf_counter_ns() marks around
ContactDetector.add_sample, solve_contact, impact_msg_from_solved, the compiled serializer
and the impact's publish (to a topic nobody subscribes to). Printed: the median of each stage
in microseconds per idle time.

What it shows: the same Python code takes several times longer after an idle of a few
milliseconds than in a hot loop, with nothing else running in the process, so the stage
times of bench_latency_breakdown.py are set by how much code and data a stage touches
(cold caches), not by competition with the other processes of that benchmark.
"""

import argparse
from collections import defaultdict
import os
from pathlib import Path
import statistics
import sys
import tempfile
import time


HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_solver_node as bench  # noqa: E402  (episode geometry and parameters)


STAGES = ('decode and checks', 'add_sample', 'solve_contact', 'build ImpactResult',
          'serialize', 'publish', 'callback')


def _timed(marks: dict[str, list[int]], name: str, function):
    def wrapper(*args, **kwargs):
        started = time.perf_counter_ns()
        result = function(*args, **kwargs)
        marks[name].append(time.perf_counter_ns() - started)
        return result
    return wrapper


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--episodes', type=int, default=300)
    parser.add_argument('--idle-ms', default='0,0.1,1,15')
    parser.add_argument('--domain', type=int, default=132)
    args = parser.parse_args()
    idles_ms = [float(v) for v in args.idle_ms.split(',')]

    os.environ['ROS_DOMAIN_ID'] = str(args.domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import rclpy
    from rclpy.serialization import serialize_message

    from crash_analysis import solver_node

    params = Path(tempfile.mkdtemp(prefix='bench_callback_idle_')) / 'params.yaml'
    bench.write_params(params, ['a', 'b'], '/idle')
    rclpy.init(args=['--ros-args', '--params-file', str(params), '--log-level', 'warn'])
    marks: dict[str, list[int]] = defaultdict(list)
    add_sample = solver_node.ContactDetector.add_sample

    def marked_add_sample(self, sample):
        started = time.perf_counter_ns()
        events = add_sample(self, sample)
        if events:
            marks['add_sample'].append(time.perf_counter_ns() - started)
            marks['add_sample started'].append(started)
        return events

    solver_node.ContactDetector.add_sample = marked_add_sample
    solver_node.solve_contact = _timed(marks, 'solve_contact', solver_node.solve_contact)
    solver_node.impact_msg_from_solved = _timed(marks, 'build ImpactResult',
                                                solver_node.impact_msg_from_solved)
    node = solver_node.SolverNode(node_name='bench_callback_idle')
    node._serialize_impact = _timed(marks, 'serialize', node._serialize_impact)
    node._impact_pub.publish = _timed(marks, 'publish', node._impact_pub.publish)

    probe = bench.Bench.__new__(bench.Bench)     # only its state() message builder
    probe.VehicleState = solver_node.VehicleState

    def state(vehicle_id: str, stamp_ns: int, x: float, vx: float) -> bytes:
        return serialize_message(bench.Bench.state(probe, vehicle_id, stamp_ns, x, 0.0, vx))

    x0 = 0.5 * (bench.LENGTH + bench.LAT_GAP_M)
    dx = bench.SPEED * bench.LAT_DT_NS / bench.NS
    episode = 0
    print(f'solver callback of the contact-completing sample, {args.episodes} episodes per '
          f'idle time, medians (us)')
    print(f'  {"idle before it":24}' + ''.join(f'{f"{ms:g} ms":>10}' for ms in idles_ms))
    rows: dict[str, list[float]] = {stage: [] for stage in STAGES}
    try:
        for idle_ms in idles_ms:
            marks.clear()
            entered = []
            for _ in range(bench.WARMUP + args.episodes):
                t0 = 10 * bench.NS + episode * bench.EPISODE_JUMP_NS
                t1 = t0 + bench.LAT_DT_NS
                episode += 1
                for vehicle_id, t, x, vx in (('a', t0, -x0, bench.SPEED),
                                             ('b', t0, x0, -bench.SPEED),
                                             ('a', t1, -x0 + dx, bench.SPEED)):
                    node._on_state(state(vehicle_id, t, x, vx), vehicle_id)
                timed = state('b', t1, x0 - dx, -bench.SPEED)
                if idle_ms:
                    time.sleep(idle_ms / 1e3)
                started = time.perf_counter_ns()
                node._on_state(timed, 'b')
                marks['callback'].append(time.perf_counter_ns() - started)
                entered.append(started)
            if len(marks['publish']) != len(entered):
                print(f'FAILED: {len(marks["publish"])} impacts for {len(entered)} contacts',
                      file=sys.stderr)
                return 1
            marks['decode and checks'] = [
                a - e for e, a in zip(entered, marks['add_sample started'], strict=True)]
            for stage in STAGES:
                rows[stage].append(statistics.median(marks[stage][bench.WARMUP:]) / 1e3)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    for stage in STAGES:
        print(f'  {stage:24}' + ''.join(f'{v:10.0f}' for v in rows[stage]))
    print('  (callback: the whole call, the post-impact states published after the result '
          'included)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
