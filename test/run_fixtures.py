"""Synthetic runs and MCAP fixtures for the run-data, Rerun and command-line tests.

`synth_crash_run` makes a plausible oblique frontal crash in the spirit of the paper (Audi A8,
2300 kg, 54 km/h vs Mazda 6, 1750 kg, 43 km/h): straight approach, one impact solved here with
a smooth (normal-only) impulse, then a run-out to rest at constant friction deceleration.
`write_run_mcap` writes a run with the project's message schemas through
crash_analysis.bag.writer.BagWriter.
"""

import math
from pathlib import Path
import sys

from mcap.records import Schema
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory
import numpy as np


REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from crash_analysis.viz.run_data import (  # noqa: E402
    ImpactMarker,
    RunData,
    VehicleTrack,
)


MSG_DIR = REPO / 'msg_defs' / 'msg'
DELIMITER = '=' * 80
EXTERNAL_DEFS = {
    'std_msgs/Header': 'builtin_interfaces/Time stamp\nstring frame_id\n',
    'builtin_interfaces/Time': 'int32 sec\nuint32 nanosec\n',
    'geometry_msgs/Point': 'float64 x\nfloat64 y\nfloat64 z\n',
    'geometry_msgs/Vector3': 'float64 x\nfloat64 y\nfloat64 z\n',
}
PRIMITIVES = {
    'bool',
    'byte',
    'char',
    'float32',
    'float64',
    'int8',
    'uint8',
    'int16',
    'uint16',
    'int32',
    'uint32',
    'int64',
    'uint64',
    'string',
    'wstring',
}
STATE_TYPE = 'crash_analysis_msgs/msg/VehicleState'
PROPERTIES_TYPE = 'crash_analysis_msgs/msg/VehicleProperties'
IMPACT_TYPE = 'crash_analysis_msgs/msg/ImpactResult'


def _text(short: str) -> str:
    if short in EXTERNAL_DEFS:
        return EXTERNAL_DEFS[short]
    package, name = short.split('/')
    assert package == 'crash_analysis_msgs', short
    return (MSG_DIR / f'{name}.msg').read_text()


def _deps(text: str, package: str) -> list[str]:
    found = set()
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = line.split()[0].split('[')[0]
        if field_type in PRIMITIVES:
            continue
        if '/' not in field_type:
            field_type = 'std_msgs/Header' if field_type == 'Header' else f'{package}/{field_type}'
        found.add(field_type)
    return sorted(found)


def definition(type_name: str) -> str:
    """Return the concatenated ros2msg text (short-form delimiters, as rosbag2 writes)."""
    package, _, name = type_name.split('/')
    seen: set[str] = set()

    def append(short: str) -> str:
        text = _text(short)
        out = text
        for dep in _deps(text, short.split('/')[0]):
            if dep not in seen:
                seen.add(dep)
                out += '\n' + DELIMITER + '\n' + f'MSG: {dep}\n' + append(dep)
        return out

    return append(f'{package}/{name}')


def encoder(type_name: str):
    return serialize_dynamic(type_name, definition(type_name))[type_name]


def decoder(type_name: str):
    schema = Schema(id=1, name=type_name, encoding='ros2msg', data=definition(type_name).encode())
    return DecoderFactory().decoder_for('cdr', schema)


# --- a synthetic crash ------------------------------------------------------------------------

AUDI = dict(vehicle_id='audi', mass=2300.0, yaw_inertia=4277.0, length=5.06, width=1.89)
MAZDA = dict(vehicle_id='mazda', mass=1750.0, yaw_inertia=2730.0, length=4.75, width=1.80)
START_NS = 1_765_000_000_000_000_000


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def synth_crash_run(
    restitution: float = 0.1,
    *,
    name: str | None = None,
    rate_hz: float = 100.0,
    approach_s: float = 1.5,
    friction_g: float = 0.7,
) -> RunData:
    """Return a plausible two-car oblique frontal crash (smooth model) with run-out to rest."""
    dt_ns = int(round(1e9 / rate_hz))
    t_impact_ns = START_NS + int(approach_s * 1e9)
    yaw_a, yaw_m = math.radians(-5.0), math.radians(190.0)
    v_a = 54 / 3.6 * np.array([math.cos(yaw_a), math.sin(yaw_a)])
    v_m = 43 / 3.6 * np.array([math.cos(yaw_m), math.sin(yaw_m)])
    pos_a = np.zeros(2)
    point = pos_a + _rot(yaw_a) @ np.array([AUDI['length'] / 2, AUDI['width'] / 2 - 0.35])
    # The Mazda's front face touches C 0.5 m inboard of its left front corner.
    pos_m = point - _rot(yaw_m) @ np.array([MAZDA['length'] / 2, MAZDA['width'] / 2 - 0.5])
    normal = np.array([math.cos(math.radians(18.0)), math.sin(math.radians(18.0))])
    r_a, r_m = point - pos_a, point - pos_m
    w_a = w_m = 0.0
    u = (v_m + np.array([-w_m * r_m[1], w_m * r_m[0]])) - (
        v_a + np.array([-w_a * r_a[1], w_a * r_a[0]])
    )
    un = float(u @ normal)
    assert un < 0, un
    k = (
        1 / AUDI['mass']
        + 1 / MAZDA['mass']
        + _cross(r_a, normal) ** 2 / AUDI['yaw_inertia']
        + _cross(r_m, normal) ** 2 / MAZDA['yaw_inertia']
    )
    pn = -(1 + restitution) * un / k
    impulse = pn * normal  # on the Mazda (vehicle 2)
    post = {
        'audi': (v_a - impulse / AUDI['mass'], w_a - _cross(r_a, impulse) / AUDI['yaw_inertia']),
        'mazda': (
            v_m + impulse / MAZDA['mass'],
            w_m + _cross(r_m, impulse) / MAZDA['yaw_inertia'],
        ),
    }
    e_before = 0.5 * (AUDI['mass'] * v_a @ v_a + MAZDA['mass'] * v_m @ v_m)
    e_after = sum(
        0.5
        * (
            spec['mass'] * post[spec['vehicle_id']][0] @ post[spec['vehicle_id']][0]
            + spec['yaw_inertia'] * post[spec['vehicle_id']][1] ** 2
        )
        for spec in (AUDI, MAZDA)
    )
    tracks = []
    for spec, p0, yaw0, v0 in ((AUDI, pos_a, yaw_a, v_a), (MAZDA, pos_m, yaw_m, v_m)):
        v1, w1 = post[spec['vehicle_id']]
        decel = friction_g * 9.81
        stop_s = float(np.hypot(*v1)) / decel
        n_pre = int(approach_s * rate_hz)
        n_post = int(math.ceil((stop_s + 0.5) * rate_hz))
        t_pre = (np.arange(-n_pre, 0) * dt_ns) / 1e9
        t_post = (np.arange(0, n_post + 1) * dt_ns) / 1e9
        pre_pos = p0 + t_pre[:, None] * v0
        pre_yaw = np.full(n_pre, yaw0)
        pre_vel = np.repeat(v0[None, :], n_pre, 0)
        tau = np.minimum(t_post, stop_s)
        frac = 1 - tau / stop_s  # speed and yaw rate fall linearly to 0 at stop_s
        direction = v1 / np.hypot(*v1)
        travelled = np.hypot(*v1) * (tau - tau**2 / (2 * stop_s))
        post_pos = p0 + travelled[:, None] * direction
        post_yaw = yaw0 + w1 * (tau - tau**2 / (2 * stop_s))
        post_vel = frac[:, None] * v1
        stamps = (
            t_impact_ns + np.concatenate([np.arange(-n_pre, 0), np.arange(0, n_post + 1)]) * dt_ns
        )
        tracks.append(
            VehicleTrack(
                spec['vehicle_id'],
                spec['length'],
                spec['width'],
                None,
                None,
                stamps.astype(np.int64),
                np.concatenate([pre_pos, post_pos]),
                np.concatenate([pre_yaw, post_yaw]),
                np.concatenate([pre_vel, post_vel]),
                np.concatenate([np.full(n_pre, 0.0), w1 * frac]),
                mass_kg=spec['mass'],
                yaw_inertia_kg_m2=spec['yaw_inertia'],
            )
        )
    dv = np.array([post['audi'][0] - v_a, post['mazda'][0] - v_m])
    pdof = []
    for yaw, d in zip((yaw_a, yaw_m), dv, strict=True):
        body = _rot(yaw).T @ -d  # PDOF: where the force comes from, clockwise from the nose
        pdof.append(-math.degrees(math.atan2(body[1], body[0])) % 360.0)
    impact = ImpactMarker(
        stamp_ns=t_impact_ns,
        vehicle_ids=('audi', 'mazda'),
        point_m=point,
        normal=normal,
        impulse_ns=impulse,
        normal_impulse_ns=pn,
        tangential_impulse_ns=0.0,
        model='smooth',
        regime='smooth',
        restitution=restitution,
        delta_v_mps=dv,
        delta_v_magnitude_mps=np.hypot(dv[:, 0], dv[:, 1]),
        pdof_deg=np.array(pdof),
        post_velocity_mps=np.array([post['audi'][0], post['mazda'][0]]),
        post_yaw_rate_rad_s=np.array([post['audi'][1], post['mazda'][1]]),
        energy_dissipated_j=float(e_before - e_after),
        pre_velocity_mps=np.array([v_a, v_m]),
        pre_yaw_rate_rad_s=np.zeros(2),
    )
    return RunData(
        name=name or f'paper_R{restitution:g}',
        start_ns=START_NS,
        tracks=tuple(tracks),
        impacts=(impact,),
        properties={
            'model': 'smooth',
            'restitution': f'{restitution:g}',
            'scenario': 'synthetic oblique frontal (paper-like)',
        },
    )


# --- writing a run as MCAP --------------------------------------------------------------------


def _stamp(ns: int) -> dict:
    return {'sec': int(ns // 1_000_000_000), 'nanosec': int(ns % 1_000_000_000)}


def state_dict(vehicle_id: str, ns: int, x, y, yaw, vx, vy, w, frame_id='world') -> dict:
    return {
        'header': {'stamp': _stamp(ns), 'frame_id': frame_id},
        'vehicle_id': vehicle_id,
        'x': float(x),
        'y': float(y),
        'yaw': float(yaw),
        'vx': float(vx),
        'vy': float(vy),
        'yaw_rate': float(w),
    }


def planar_dict(x, y, yaw, vx, vy, w) -> dict:
    return {
        'x': float(x),
        'y': float(y),
        'yaw': float(yaw),
        'vx': float(vx),
        'vy': float(vy),
        'yaw_rate': float(w),
    }


def _vec(v) -> dict:
    return {'x': float(v[0]), 'y': float(v[1]), 'z': 0.0}


def impact_dict(run: RunData, imp: ImpactMarker) -> dict:
    vehicles = []
    for k, vid in enumerate(imp.vehicle_ids):
        track = run.track(vid)
        i = int(np.searchsorted(track.stamp_ns, imp.stamp_ns))
        x, y = track.position_m[i]
        yaw = track.yaw_rad[i]
        pre = planar_dict(x, y, yaw, *imp.pre_velocity_mps[k], imp.pre_yaw_rate_rad_s[k])
        post = planar_dict(x, y, yaw, *imp.post_velocity_mps[k], imp.post_yaw_rate_rad_s[k])
        vehicles.append(
            {
                'vehicle_id': vid,
                'pre_impact': pre,
                'post_impact': post,
                'lever_arm': _vec(imp.point_m - track.position_m[i]),
                'delta_v': _vec(imp.delta_v_mps[k]),
                'delta_v_magnitude': float(imp.delta_v_magnitude_mps[k]),
                'pdof': float(imp.pdof_deg[k]),
                'pdof_clock': 12,
                'delta_yaw_rate': float(imp.post_yaw_rate_rad_s[k] - imp.pre_yaw_rate_rad_s[k]),
                'ees': 0.0,
                'kinetic_energy_before': 0.0,
                'kinetic_energy_after': 0.0,
                'fixed': False,
            }
        )
    return {
        'header': {'stamp': _stamp(imp.stamp_ns), 'frame_id': 'world'},
        'impact_index': 0,
        'episode': 0,
        'model': imp.model,
        'convention': 'world',
        'regime': imp.regime,
        'restitution': imp.restitution,
        'friction': 0.0,
        'impulse_ratio': 0.0,
        'critical_impulse_ratio': 0.0,
        'contact_point': _vec(imp.point_m),
        'first_contact_point': _vec(imp.point_m),
        'contact_normal': _vec(imp.normal),
        'contact_feature': 'corner_of_1_on_side_of_2',
        'impulse': _vec(imp.impulse_ns),
        'normal_impulse': imp.normal_impulse_ns,
        'tangential_impulse': imp.tangential_impulse_ns,
        'relative_normal_velocity_before': 0.0,
        'relative_tangential_velocity_before': 0.0,
        'relative_normal_velocity_after': 0.0,
        'relative_tangential_velocity_after': 0.0,
        'vehicle_1': vehicles[0],
        'vehicle_2': vehicles[1],
        'kinetic_energy_before': 0.0,
        'kinetic_energy_after': 0.0,
        'energy_dissipated': imp.energy_dissipated_j,
        'energy_dissipated_normal': 0.0,
        'energy_dissipated_tangential': 0.0,
        'linear_momentum_residual': 0.0,
        'angular_momentum_residual': 0.0,
        'energy_residual': 0.0,
        'solve_time': 0.0,
        'warnings': [],
    }


def chassis_dict(track: VehicleTrack) -> dict:
    """Return the chassis fields of a track's VehicleProperties message (None as NaN)."""

    def nan_if_none(value):
        return math.nan if value is None else float(value)

    return {
        'wheelbase': nan_if_none(track.wheelbase_m),
        'cg_to_front_axle': nan_if_none(track.cg_to_front_axle_m),
        'track': nan_if_none(track.track_m),
        'cg_height': nan_if_none(track.cg_height_m),
        'tyre_cornering_stiffness': nan_if_none(track.tyre_cornering_stiffness_n_per_rad),
        'wheel_brake': [float(fraction) for fraction in track.wheels],
        'steer': float(track.steer_rad),
    }


def write_run_mcap(
    run: RunData, path: Path, *, metadata: dict | None = None, **bag_options
) -> Path:
    """Write `run` as the project's rosbag2-dialect MCAP (states, properties, impacts).

    `bag_options` go to BagWriter (compression, chunk_size_bytes).
    """
    from crash_analysis.bag.writer import BagWriter

    enc_state, enc_props, enc_impact = (
        encoder(t) for t in (STATE_TYPE, PROPERTIES_TYPE, IMPACT_TYPE)
    )
    with BagWriter(path, fsync=False, **bag_options) as bag:
        for track in run.tracks:
            bag.add_topic(
                f'/vehicles/{track.vehicle_id}/properties',
                PROPERTIES_TYPE,
                definition=definition(PROPERTIES_TYPE),
            )
            bag.add_topic(
                f'/vehicles/{track.vehicle_id}/state',
                STATE_TYPE,
                definition=definition(STATE_TYPE),
            )
        bag.add_topic('/crash_analysis/impacts', IMPACT_TYPE, definition=definition(IMPACT_TYPE))
        for track in run.tracks:
            props = {
                'vehicle_id': track.vehicle_id,
                'mass': track.mass_kg,
                'yaw_inertia': track.yaw_inertia_kg_m2,
                'length': track.length_m,
                'width': track.width_m,
                'cg_to_front': math.nan if track.cg_to_front_m is None else track.cg_to_front_m,
                'cg_to_left': math.nan if track.cg_to_left_m is None else track.cg_to_left_m,
                **chassis_dict(track),
            }
            bag.write(
                f'/vehicles/{track.vehicle_id}/properties',
                enc_props(props),
                log_time_ns=run.start_ns,
                publish_time_ns=run.start_ns,
            )
        events = []
        for track in run.tracks:
            for i in range(track.stamp_ns.shape[0]):
                events.append((int(track.stamp_ns[i]), 0, track, i))
        for imp in run.impacts:
            events.append((imp.stamp_ns, 1, imp, 0))
        events.sort(key=lambda e: (e[0], e[1]))
        for ns, kind, obj, i in events:
            if kind == 0:
                msg = state_dict(
                    obj.vehicle_id,
                    ns,
                    *obj.position_m[i],
                    obj.yaw_rad[i],
                    *obj.velocity_mps[i],
                    obj.yaw_rate_rad_s[i],
                )
                bag.write(
                    f'/vehicles/{obj.vehicle_id}/state',
                    enc_state(msg),
                    log_time_ns=ns,
                    publish_time_ns=ns,
                )
            else:
                bag.write(
                    '/crash_analysis/impacts',
                    enc_impact(impact_dict(run, obj)),
                    log_time_ns=ns,
                    publish_time_ns=ns,
                )
        bag.add_metadata(
            'crash_analysis/run', metadata if metadata is not None else dict(run.properties)
        )
    return path


def write_run_with_topics(
    run: RunData,
    path: Path,
    *,
    state_topics: dict | None = None,
    odometry: bool = False,
    impacts_topic: str = '/crash_analysis/impacts',
    parameters: dict | None = None,
) -> Path:
    """Write `run` with its inputs on other topics or as nav_msgs/Odometry (rclpy serializes).

    `parameters` is written as the recorder writes a node's parameters (JSON values).
    """
    import json

    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    from crash_analysis.bag.schemas import message_definition
    from crash_analysis.bag.writer import BagWriter

    odom_type = 'nav_msgs/msg/Odometry'
    kind = 'odom' if odometry else 'state'
    topics = state_topics or {t.vehicle_id: f'/vehicles/{t.vehicle_id}/{kind}' for t in run.tracks}
    enc_state, enc_props, enc_impact = (
        encoder(t) for t in (STATE_TYPE, PROPERTIES_TYPE, IMPACT_TYPE)
    )
    with BagWriter(path, fsync=False) as bag:
        if parameters:
            bag.add_metadata(
                'crash_analysis/parameters', {k: json.dumps(v) for k, v in parameters.items()}
            )
        for track in run.tracks:
            props_topic = f'/vehicles/{track.vehicle_id}/properties'
            bag.add_topic(props_topic, PROPERTIES_TYPE, definition=definition(PROPERTIES_TYPE))
            type_name = odom_type if odometry else STATE_TYPE
            text = message_definition(odom_type) if odometry else definition(STATE_TYPE)
            bag.add_topic(topics[track.vehicle_id], type_name, definition=text)
            props = {
                'vehicle_id': track.vehicle_id,
                'mass': track.mass_kg,
                'yaw_inertia': track.yaw_inertia_kg_m2,
                'length': track.length_m,
                'width': track.width_m,
                'cg_to_front': math.nan if track.cg_to_front_m is None else track.cg_to_front_m,
                'cg_to_left': math.nan if track.cg_to_left_m is None else track.cg_to_left_m,
                **chassis_dict(track),
            }
            bag.write(
                props_topic,
                enc_props(props),
                log_time_ns=run.start_ns,
                publish_time_ns=run.start_ns,
            )
        bag.add_topic(impacts_topic, IMPACT_TYPE, definition=definition(IMPACT_TYPE))
        for track in run.tracks:
            for i in range(track.stamp_ns.shape[0]):
                ns = int(track.stamp_ns[i])
                x, y = track.position_m[i]
                yaw = float(track.yaw_rad[i])
                vx, vy = track.velocity_mps[i]
                w = float(track.yaw_rate_rad_s[i])
                if odometry:
                    msg = Odometry(child_frame_id=f'{track.vehicle_id}/base_link')
                    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
                    msg.header.frame_id = 'world'
                    msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
                    msg.pose.pose.orientation.z = math.sin(yaw / 2)
                    msg.pose.pose.orientation.w = math.cos(yaw / 2)
                    body = _rot(yaw).T @ np.array([vx, vy])  # twist in the body frame
                    msg.twist.twist.linear.x, msg.twist.twist.linear.y = map(float, body)
                    msg.twist.twist.angular.z = w
                    data = bytes(serialize_message(msg))
                else:
                    data = enc_state(state_dict(track.vehicle_id, ns, x, y, yaw, vx, vy, w))
                bag.write(topics[track.vehicle_id], data, log_time_ns=ns, publish_time_ns=ns)
        for imp in run.impacts:
            data = enc_impact(impact_dict(run, imp))
            bag.write(impacts_topic, data, log_time_ns=imp.stamp_ns, publish_time_ns=imp.stamp_ns)
    return path


# --- tests ------------------------------------------------------------------------------------
