"""Benchmark: MCAP run -> .rrd for a 10-minute, 2-vehicle, 100 Hz recording (60 000 frames).

    python benchmarks/bench_rerun.py [--minutes 10] [--rate-hz 100] [--per-row-frames 2000]

1. Untimed: write a synthetic MCAP with the project's VehicleState / VehicleProperties /
   ImpactResult schemas through crash_analysis.bag.writer.BagWriter (states serialized with
   crash_analysis.ros.cdr; the first payloads are checked byte for byte against mcap_ros2's
   encoder).
2. Timed: `run_from_recording` (the mcap library's reader + crash_analysis.ros.cdr's decoder)
   and `save_rrd` (send_columns); for reference, the same states decoded by mcap_ros2's
   decoder instead (the other candidate for the one decoder), on the first 20 000 messages.
3. Timed: the same per-sample entities logged with a per-row `rr.log` loop on the first
   `--per-row-frames` frames (best of `--per-row-repeat`), extrapolated linearly to all frames
   (stated in the output).
Targets: whole conversion < 2 s, >= 100x faster than the per-row loop.
"""

import argparse
import math
import os
from pathlib import Path
import statistics
import sys
import tempfile
import time

import numpy as np


REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'test'))

from crash_analysis_msgs.msg import VehicleState  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
import rerun as rr  # noqa: E402
from run_fixtures import (  # noqa: E402
    decoder,
    definition,
    encoder,
    impact_dict,
    IMPACT_TYPE,
    PROPERTIES_TYPE,
    START_NS,
    state_dict,
    STATE_TYPE,
    synth_crash_run,
)

from crash_analysis.bag.writer import BagWriter  # noqa: E402
from crash_analysis.core.units import KMH_PER_MPS  # noqa: E402
from crash_analysis.ros.cdr import compile_serializer  # noqa: E402
from crash_analysis.viz import rerun_logger as rl  # noqa: E402
from crash_analysis.viz.run_data import footprint_corners_m, run_from_recording  # noqa: E402
from crash_analysis.viz.run_drawing import PLOTS_PREFIX  # noqa: E402


_SERIALIZE_STATE = compile_serializer(VehicleState)


def pack_state(vehicle_id: str, ns: int, values, frame_id: str = 'world') -> bytes:
    """Return the CDR (little endian) bytes of one VehicleState."""
    x, y, yaw, vx, vy, yaw_rate = map(float, values)
    msg = VehicleState(vehicle_id=vehicle_id, x=x, y=y, yaw=yaw, vx=vx, vy=vy, yaw_rate=yaw_rate)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), 1_000_000_000)
    msg.header.frame_id = frame_id
    return _SERIALIZE_STATE(msg)


def synth_tracks(minutes: float, rate_hz: float) -> dict[str, np.ndarray]:
    n = int(minutes * 60 * rate_hz)
    t = np.arange(n) / rate_hz
    out = {}
    for k, vid in enumerate(('audi', 'mazda')):
        radius, omega = 40.0 + 10 * k, (0.25 + 0.05 * k) * (1 if k == 0 else -1)
        phase = omega * t + k * math.pi
        x, y = radius * np.cos(phase), radius * np.sin(phase)
        vx, vy = -radius * omega * np.sin(phase), radius * omega * np.cos(phase)
        yaw = np.arctan2(vy, vx)
        out[vid] = np.stack([x, y, yaw, vx, vy, np.full(n, omega)], -1)
    out['stamp_ns'] = START_NS + (np.arange(n) * (1e9 / rate_hz)).astype(np.int64)
    return out


def write_mcap(path: Path, tracks: dict[str, np.ndarray]) -> int:
    enc_state = encoder(STATE_TYPE)
    enc_props = encoder(PROPERTIES_TYPE)
    stamps = tracks['stamp_ns']
    for i in (0, 1, 12345 % len(stamps)):
        v = tracks['audi'][i]
        assert pack_state('audi', int(stamps[i]), v) == enc_state(
            state_dict('audi', int(stamps[i]), *v)
        ), 'struct packing differs from mcap_ros2'
    impact_run = synth_crash_run(0.1)
    count = 0
    with BagWriter(path, fsync=False, chunk_size_bytes=1 << 20) as bag:
        for vid in ('audi', 'mazda'):
            bag.add_topic(
                f'/vehicles/{vid}/properties',
                PROPERTIES_TYPE,
                definition=definition(PROPERTIES_TYPE),
            )
            bag.add_topic(f'/vehicles/{vid}/state', STATE_TYPE, definition=definition(STATE_TYPE))
            bag.write(
                f'/vehicles/{vid}/properties',
                enc_props(
                    {
                        'vehicle_id': vid,
                        'mass': 1800.0,
                        'yaw_inertia': 3000.0,
                        'length': 4.8,
                        'width': 1.8,
                        'cg_to_front': math.nan,
                        'cg_to_left': math.nan,
                    }
                ),
                log_time_ns=START_NS,
                publish_time_ns=START_NS,
            )
        bag.add_topic('/crash_analysis/impacts', IMPACT_TYPE, definition=definition(IMPACT_TYPE))
        mid = len(stamps) // 2
        for i, ns in enumerate(stamps.tolist()):
            for vid in ('audi', 'mazda'):
                bag.write(
                    f'/vehicles/{vid}/state',
                    pack_state(vid, ns, tracks[vid][i]),
                    log_time_ns=ns,
                    publish_time_ns=ns,
                )
                count += 1
            if i == mid:
                bag.write(
                    '/crash_analysis/impacts',
                    encoder(IMPACT_TYPE)(impact_dict(impact_run, impact_run.impacts[0])),
                    log_time_ns=ns,
                    publish_time_ns=ns,
                )
    return count


def per_row(run, frames: int, path: Path) -> float:
    """Log the per-sample entities of `frames` frames with rr.log; return seconds."""
    rec = rr.RecordingStream('crash_analysis', recording_id='bench-per-row', send_properties=False)
    rec.save(path)
    t0 = time.perf_counter()
    for track in run.tracks:
        corners = footprint_corners_m(track)
        speed_kmh = track.speed_mps * KMH_PER_MPS
        vid = track.vehicle_id
        base = f'/vehicles/{vid}'
        for i in range(min(frames, track.stamp_ns.shape[0])):
            ns = int(track.stamp_ns[i])
            rec.set_time('ros2_timestamp', timestamp=np.datetime64(ns, 'ns'))
            rec.set_time('sim_time', duration=np.timedelta64(ns - run.start_ns, 'ns'))
            rec.log(f'{base}/footprint', rr.LineStrips2D([corners[i]]))
            rec.log(f'{base}/cg', rr.Points2D([track.position_m[i]]))
            rec.log(
                f'{base}/velocity',
                rr.Arrows2D(origins=[track.position_m[i]], vectors=[track.velocity_mps[i] * 0.2]),
            )
            rec.log(f'{PLOTS_PREFIX}/speed_kmh/{vid}', rr.Scalars(float(speed_kmh[i])))
            rec.log(
                f'{PLOTS_PREFIX}/yaw_rate_rad_s/{vid}', rr.Scalars(float(track.yaw_rate_rad_s[i]))
            )
            rec.log(f'{PLOTS_PREFIX}/delta_v_kmh/{vid}', rr.Scalars(0.0))
    rec.flush()
    rec.disconnect()
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument('--rate-hz', type=float, default=100.0)
    parser.add_argument('--per-row-frames', type=int, default=2000)
    parser.add_argument(
        '--per-row-repeat', type=int, default=3, help='timed per-row loops; the best is used'
    )
    parser.add_argument(
        '--repeat', type=int, default=5, help='timed conversions; best and median are reported'
    )
    args = parser.parse_args()
    os.environ.setdefault('TELEMETRY_ENABLED', 'false')
    os.environ.setdefault('CI', '1')
    with tempfile.TemporaryDirectory(prefix='bench_rerun_') as tmp_dir:
        tmp = Path(tmp_dir)
        tracks = synth_tracks(args.minutes, args.rate_hz)
        frames = len(tracks['stamp_ns'])
        t0 = time.perf_counter()
        mcap_path = tmp / 'long.mcap'
        n_msgs = write_mcap(mcap_path, tracks)
        print(
            f'setup (untimed): wrote {n_msgs} states, {frames} frames, '
            f'{mcap_path.stat().st_size / 1e6:.1f} MB MCAP in {time.perf_counter() - t0:.1f} s'
        )

        def load() -> str:
            with open('/proc/loadavg') as f:
                return ' '.join(f.read().split()[:3])

        print(
            f'load average (1/5/15 min) before the timed runs: {load()} on {os.cpu_count()} CPUs'
        )
        reads, builds, totals = [], [], []
        for k in range(args.repeat):
            t0 = time.perf_counter()
            run = run_from_recording(mcap_path)
            t1 = time.perf_counter()
            rrd = rl.save_rrd([run], tmp / f'long{k}.rrd')
            t2 = time.perf_counter()
            reads.append(t1 - t0)
            builds.append(t2 - t1)
            totals.append(t2 - t0)
        assert sum(t.stamp_ns.shape[0] for t in run.tracks) == n_msgs and len(run.impacts) == 1
        with open(mcap_path, 'rb') as stream:
            payloads = [
                m.data
                for _, _, m in make_reader(stream).iter_messages(
                    topics=['/vehicles/audi/state'], log_time_order=False
                )
            ][:20000]
        decode = decoder(STATE_TYPE)
        t0 = time.perf_counter()
        for data in payloads:
            decode(data)
        mcap_ros2_s = (time.perf_counter() - t0) * n_msgs / len(payloads)
        print(f'load average (1/5/15 min) after the timed runs: {load()}')
        print(f'timed runs: {args.repeat}; figures are best / median')
        print(
            f'MCAP read + decode (run_from_recording): {min(reads):.3f} / '
            f'{statistics.median(reads):.3f} s  (the mcap_ros2 decoder would take '
            f'{mcap_ros2_s:.2f} s '
            f'for the states alone, extrapolated from {len(payloads)} messages)'
        )
        print(
            f'.rrd build + write (save_rrd, send_columns): {min(builds):.3f} / '
            f'{statistics.median(builds):.3f} s'
        )
        total, t_rrd = min(totals), min(builds)
        print(
            f'whole conversion: {total:.3f} / {statistics.median(totals):.3f} s  '
            f'(target < 2 s: {"met" if total < 2 else "MISSED"} by the best run)'
        )
        print(f'.rrd size: {rrd.stat().st_size / 1e6:.1f} MB')

        sub = min(args.per_row_frames, frames)
        rows = [per_row(run, sub, tmp / f'per_row{k}.rrd') for k in range(args.per_row_repeat)]
        t_row = min(rows)
        t_row_all = t_row * frames / sub
        print(
            f'per-row rr.log loop: {t_row:.3f} / {statistics.median(rows):.3f} s (best / '
            f'median of {len(rows)}) for {sub} frames x 2 vehicles, extrapolated linearly to '
            f'{frames} frames from the best: {t_row_all:.1f} s'
        )
        print(f'load average (1/5/15 min) at the end: {load()}')
        ratio = t_row_all / total
        print(
            f'speed-up, columnar .rrd build vs per-row loop: {t_row_all / t_rrd:.0f}x; '
            f'whole conversion incl. MCAP read vs per-row logging alone: '
            f'{ratio:.0f}x (target >= 100x: {"met" if ratio >= 100 else "MISSED"})'
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
