"""Benchmark: offline re-solve throughput in recorded samples per second.

Writes a synthetic recording (2 vehicles at 100 Hz for --minutes, driving towards each other
on a long straight so that they meet at the end), then times `resolve`'s stages on it:
reading the MCAP into a run, and re-simulating it for three restitution values (per variant:
the contact detector over every recorded sample, the impact solve, and the tyre run-out of
both vehicles from their post-impact states, searched for secondary impacts). Prints samples/s
per stage and overall.

    ./dev shell python benchmarks/bench_resolve.py [--minutes 10]
"""

import argparse
import math
import pathlib
import tempfile
import time

from crash_analysis_msgs.msg import VehicleProperties, VehicleState
from rclpy.serialization import serialize_message

from crash_analysis.bag.writer import BagWriter
from crash_analysis.cli.resolve_variants import properties_of, runout_factory, solve_variants
from crash_analysis.core.impact import ImpactSettings
from crash_analysis.viz.run_data import run_from_recording


NS = 1_000_000_000
RATE_HZ = 100
SPEED_MPS = 10.0


def write_recording(path: pathlib.Path, minutes: float) -> int:
    """Write the synthetic run; return the number of state samples."""
    samples = int(minutes * 60 * RATE_HZ)
    # The fronts meet 0.5 s before the end; the vehicles then overlap (one contact episode).
    half_gap_m = SPEED_MPS * (samples / RATE_HZ - 0.5)
    with BagWriter(path, fsync=False) as writer:
        for vehicle_id in ('a', 'b'):
            writer.add_topic(
                f'/vehicles/{vehicle_id}/state', 'crash_analysis_msgs/msg/VehicleState'
            )
            writer.add_topic(
                f'/vehicles/{vehicle_id}/properties', 'crash_analysis_msgs/msg/VehicleProperties'
            )
            props = VehicleProperties(
                vehicle_id=vehicle_id,
                mass=1500.0,
                yaw_inertia=2500.0,
                length=4.5,
                width=1.8,
                cg_to_front=math.nan,
                cg_to_left=math.nan,
            )
            writer.write(
                f'/vehicles/{vehicle_id}/properties',
                serialize_message(props),
                log_time_ns=NS,
                publish_time_ns=NS,
            )
        msg = VehicleState()
        msg.header.frame_id = 'map'
        for k in range(samples):
            stamp_ns = NS + k * NS // RATE_HZ
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, NS)
            t_s = k / RATE_HZ
            for vehicle_id, sign in (('a', 1.0), ('b', -1.0)):
                msg.vehicle_id = vehicle_id
                msg.x = sign * (-half_gap_m - 2.25 + SPEED_MPS * t_s)
                msg.y, msg.yaw = 0.0, 0.0 if sign > 0 else math.pi
                msg.vx, msg.vy, msg.yaw_rate = sign * SPEED_MPS, 0.0, 0.0
                writer.write(
                    f'/vehicles/{vehicle_id}/state',
                    serialize_message(msg),
                    log_time_ns=stamp_ns,
                    publish_time_ns=stamp_ns,
                )
    return 2 * samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument('--repeats', type=int, default=3)
    options = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / 'long.mcap'
        count = write_recording(path, options.minutes)
        grid = [ImpactSettings(model='smooth', restitution=e) for e in (0.1, 0.05, 0.01)]
        best: dict[str, float] = {}
        for _ in range(options.repeats):
            t0 = time.perf_counter()
            run = run_from_recording(path)
            t1 = time.perf_counter()
            properties = properties_of(run)
            variants = solve_variants(run, properties, grid, runout_factory())
            t2 = time.perf_counter()
            for name, seconds in (
                ('read', t1 - t0),
                ('variants', t2 - t1),
                ('total', t2 - t0),
            ):
                best[name] = min(best.get(name, math.inf), seconds)
    assert all(len(v.impacts) == 1 for v in variants), [v.impacts for v in variants]
    print(
        f'resolve of {count} recorded state samples ({options.minutes:g} min, 2 vehicles, '
        f'{RATE_HZ} Hz), 1 contact, 3 variants; best of {options.repeats}'
    )
    for name, seconds in best.items():
        suffix = '  (3 variants: detect, solve, run-out each)' if name == 'variants' else ''
        print(
            f'  {name:<8} {seconds * 1e3:9.1f} ms {count / seconds / 1e3:9.1f} k samples/s{suffix}'
        )


if __name__ == '__main__':
    main()
