"""Run pycrash 0.0.18's single-vehicle motion model on run-out cases: a benchmark peer only.

pycrash (https://github.com/joe-cormier/pycrash) is GPL-3.0. It is never a dependency of
crash_analysis and none of its code is copied here: this script only imports it, and it runs only
inside a throwaway virtualenv made by ``benchmarks/peer_venv.py`` (``ensure_pycrash_venv``), as a
separate process (``run_pycrash``). It imports pycrash, numpy, pandas (a pycrash dependency) and
the standard library, never crash_analysis.

    <venv>/bin/python -I benchmarks/pycrash_peer.py < cases.json > results.json

stdin: a JSON list of cases in SI units and the REP 103 world frame (x forward/east, y left,
yaw counter-clockwise): name, mass_kg, yaw_inertia_kg_m2, wheelbase_m, cg_to_front_axle_m,
track_m, cg_height_m, tyre_cornering_stiffness_n_per_rad (per tyre), friction, position_m [x, y],
yaw_rad, velocity_mps [vx, vy] (world frame), yaw_rate_rad_s, wheels [FL, FR, RL, RR] (0 rolls,
1 locked, between braked), steer_rad, max_time_s; optional time_step_s (default 0.001, that of
SingleMotion), brake_mapping ('uniform', the default, or 'per_wheel_shim') and timing ('rerun',
the default, or 'prorated'), see below.
stdout: one JSON object {pycrash_version, model, results: [...]}, each result in SI and our
frame. Everything pycrash itself prints goes to stderr.

What runs: ``pycrash.vehicle_model.vehicle_model(vehicle, sim_defaults)``, the planar motion
simulation that ``pycrash.SingleMotion`` runs (SingleMotion is a deepcopy of the vehicle, that
call, then ``position_data_motion``, which only builds plotting geometry in O(n^2) pandas concats
and is skipped here). The model, as read from pycrash 0.0.18's source:

* 3 DOF (body-frame u, v, yaw rate) on four tyres, US units: lengths ft, weight lb, Izz
  lb ft s^2 (slug ft^2), initial speeds mph (converted with 1.46667 ft/s per mph), yaw rate deg/s,
  heading deg, g = 32.2 ft/s^2 hard-coded (mass = weight / 32.2).
* Frame: SAE-like. Body x forward, y right; the world frame's Y is our -y; heading theta and yaw
  rate are positive clockwise seen from above; steer positive to the right. So x = X,
  y = -Y, yaw = -theta, yaw rate = -omega_z, steer = -delta, body v = -v_pycrash.
* Tyres (pycrash.tire.tire_force, after Steffan, SAE 960886): slip angle
  alpha = -atan2(v_lat, max(|v_lon|, 0.5 ft/s)); lateral force linear in alpha, slope
  F_z / alpha_max, saturating at mu F_z at |alpha| = mu alpha_max (linear-saturating, so the
  cornering stiffness of every tyre is proportional to its load). A rolling tyre with brake
  fraction b < 1 gets a longitudinal force b mu F_z against its travel, and the lateral force is
  then clipped to the rest of the friction circle, sqrt((mu F_z)^2 - F_x^2) (longitudinal first).
  b >= 1 locks it: it slides with mu F_z against its contact velocity. Below 0.5 ft/s
  (0.15 m/s) of tyre longitudinal speed the brake / sliding force ramps linearly to zero. No
  rolling resistance.
* Normal loads: static axle loads plus quasi-static longitudinal (m a_u h / L) and lateral
  (m a_v h / t, half on each axle) transfer from the previous step's accelerations; a tyre whose
  load falls to zero gives no force.
* One brake channel (driver input 'brake', a fraction of the available friction) drives all four
  tyres alike; steer acts on the front tyres with Ackermann geometry (the given angle on the
  outer wheel). Inputs are time series on a fixed step dt_motion; the run lasts as long as the
  series: pycrash does not stop at rest.
* Integration: fixed step, the tyre forces of step i from the state of step i - 1, velocities
  and yaw updated with the mean of the accelerations of steps i - 1 and i, positions the
  cumulative trapezoid of the world velocity. The body-frame velocity (which the tyres see) and
  the world-frame one (which moves the CG) are integrated separately and drift apart while the
  car yaws. The result depends on the step: with the A8 spin below (yaw rate 1.5 rad/s) the rest
  heading moves by 0.13 rad and the rest position by metres between 0.01 s and 0.001 s, and at
  0.01 s the stiff low-speed tyre law chatters in a limit cycle near rest instead of stopping.

Mapping (per case, every approximation is stated in the result's ``notes``):

* mass -> weight = (mass / slug) * 32.2 lb, so pycrash's mass is exact (its weight, hence every
  friction force, is m * 9.81456 N, 0.08 % above m * 9.80665 N).
* The one cornering stiffness pycrash can be given is F_z / alpha_max: alpha_max is chosen so
  that the tyre at the mean static load (W / 4) has the given stiffness C; the front tyres then
  have C times their static load over W / 4, the rear ones less (both reported).
* Velocity, yaw rate, heading, position, steer: rotated and sign-flipped as above (exact).
* wheels: all four equal -> pycrash's brake fraction is that value (1 locks every tyre, exact;
  between 0 and 1 pycrash means a brake force of that fraction of mu F_z on a rolling tyre, not
  a slip ratio). Unequal, brake_mapping 'uniform': pycrash cannot brake wheels differently; its
  closest input, the mean fraction on all four, is used (no tyre locks unless all are 1, and the
  yaw moment of one-sided braking is lost). brake_mapping 'per_wheel_shim': pycrash's own
  tire_force is called with each wheel's fraction by a wrapper installed here for that run (a
  change of pycrash's input, not of its model; it is not a pycrash feature).
* Rest: the first sample with CG speed < 0.01 m/s and |yaw rate| < 0.01 rad/s (the criterion of
  crash_analysis.core.runout.integrate), with the speed from pycrash's body-frame velocity (the
  one its tyres see; its world-frame velocity, integrated apart, can stay at some 0.2 m/s after
  a spin at dt = 0.01 s, 0.02 m/s at 0.001 s, and moves Dx, Dy on). pycrash runs to max_time_s;
  if it came to rest earlier, timing 'rerun' runs it a second time, ending at the rest sample,
  and times that (wall_time_s); 'prorated' scales the full run's time by the steps to rest
  instead. The full run's time is wall_time_full_s. Cost: some 20-30 ms per step (pandas
  scalar writes), so about 1 min per simulated 2 s at the default step.
"""

import contextlib
import importlib.metadata
import json
import math
import sys
import time
import warnings

import numpy as np
import pandas as pd


FT_M = 0.3048
LBF_N = 4.4482216152605
SLUG_KG = LBF_N / FT_M  # 1 lbf accelerates 1 slug at 1 ft/s^2
PYCRASH_G_FTPS2 = 32.2  # hard-coded in pycrash (mass = weight / 32.2)
PYCRASH_FTPS_PER_MPH = 1.46667  # pycrash's own conversion factor for the initial speeds
# SingleMotion's default step. At 0.01 s (pycrash's driver-input step) a spinning car's rest
# position moves by metres and its tyres chatter in a limit cycle near rest (see the notes).
DEFAULT_TIME_STEP_S = 0.001
TIMINGS = ('rerun', 'prorated')
CHATTER_STEPS = 20
REST_SPEED_MPS = 0.01
REST_YAW_RATE_RAD_S = 0.01
# Our wheel order is FL, FR, RL, RR; Vehicle.calc_tire_forces calls tire_force for lf, rf, rr, lr.
PYCRASH_CALL_ORDER = (0, 1, 3, 2)
BRAKE_MAPPINGS = ('uniform', 'per_wheel_shim')
REQUIRED = (
    'name',
    'mass_kg',
    'yaw_inertia_kg_m2',
    'wheelbase_m',
    'cg_to_front_axle_m',
    'track_m',
    'cg_height_m',
    'tyre_cornering_stiffness_n_per_rad',
    'friction',
    'position_m',
    'yaw_rad',
    'velocity_mps',
    'yaw_rate_rad_s',
    'wheels',
    'steer_rad',
    'max_time_s',
)
MODEL = (
    'pycrash.vehicle_model.vehicle_model (the motion model of pycrash.SingleMotion, without its '
    'plotting geometry): planar 3 DOF, four tyres, fixed step; tyres linear in slip angle with '
    'slope F_z / alpha_max, saturating at mu F_z; braked rolling tyre b mu F_z with the lateral '
    'force clipped to the friction circle; locked tyre slides with mu F_z; one brake fraction for '
    'all tyres; quasi-static load transfer (lateral half per axle); no rolling resistance; '
    'US units, g = 32.2 ft/s^2, SAE-like frame (y right, yaw clockwise) converted to REP 103.'
)


def _pycrash_quietly(function, *args):
    """Call a pycrash function with its prints sent to stderr and pandas' warnings silenced.

    pycrash writes cells through chained assignment, which pandas 2.x warns about at every
    write (and formatting the warnings costs more time than the writes).
    """
    with contextlib.redirect_stdout(sys.stderr), warnings.catch_warnings():
        warnings.simplefilter('ignore')
        return function(*args)


def _import_pycrash():
    """Import the pycrash modules used here (pycrash prints its defaults on import)."""

    def load():
        import pycrash.tire
        import pycrash.vehicle
        import pycrash.vehicle_model

        return pycrash

    return _pycrash_quietly(load)


def _check(case: dict) -> None:
    """Raise ValueError for a case without the keys and values this script needs."""
    missing = [key for key in REQUIRED if key not in case]
    if missing:
        raise ValueError(f'case {case.get("name")!r}: missing {", ".join(missing)}')
    name = case['name']
    for key in ('mass_kg', 'yaw_inertia_kg_m2', 'wheelbase_m', 'track_m', 'friction'):
        if not float(case[key]) > 0:
            raise ValueError(f'case {name!r}: {key} must be > 0, got {case[key]!r}')
    if not float(case['tyre_cornering_stiffness_n_per_rad']) > 0:
        raise ValueError(f'case {name!r}: tyre_cornering_stiffness_n_per_rad must be > 0')
    if not 0 < float(case['cg_to_front_axle_m']) < float(case['wheelbase_m']):
        raise ValueError(f'case {name!r}: the CG must lie between the axles')
    if float(case['cg_height_m']) < 0:
        raise ValueError(f'case {name!r}: cg_height_m must be >= 0')
    if len(case['wheels']) != 4 or not all(0 <= float(b) <= 1 for b in case['wheels']):
        raise ValueError(f'case {name!r}: wheels must be four fractions in [0, 1]')
    if len(case['position_m']) != 2 or len(case['velocity_mps']) != 2:
        raise ValueError(f'case {name!r}: position_m and velocity_mps must be [x, y]')
    if case.get('brake_mapping', 'uniform') not in BRAKE_MAPPINGS:
        raise ValueError(f'case {name!r}: brake_mapping must be one of {BRAKE_MAPPINGS}')
    if case.get('timing', 'rerun') not in TIMINGS:
        raise ValueError(f'case {name!r}: timing must be one of {TIMINGS}')
    step = float(case.get('time_step_s', DEFAULT_TIME_STEP_S))
    if not (step > 0 and float(case['max_time_s']) >= 2 * step):
        raise ValueError(f'case {name!r}: need time_step_s > 0 and max_time_s >= 2 steps')


def _pycrash_inputs(case: dict) -> tuple[dict, dict, float, list[str]]:
    """Return pycrash's vehicle inputs, sim_defaults, steer (deg) and the mapping notes."""
    notes = []
    mass_slug = float(case['mass_kg']) / SLUG_KG
    weight_lb = mass_slug * PYCRASH_G_FTPS2
    wheelbase_ft = float(case['wheelbase_m']) / FT_M
    front_ft = float(case['cg_to_front_axle_m']) / FT_M
    rear_ft = wheelbase_ft - front_ft
    yaw = float(case['yaw_rad'])
    vx, vy = (float(v) for v in case['velocity_mps'])
    body_u = vx * math.cos(yaw) + vy * math.sin(yaw)
    body_v_left = -vx * math.sin(yaw) + vy * math.cos(yaw)
    x, y = (float(p) for p in case['position_m'])
    vehicle = {
        'weight': weight_lb,
        'izz': float(case['yaw_inertia_kg_m2']) / (SLUG_KG * FT_M**2),
        'wb': wheelbase_ft,
        'lcgf': front_ft,
        'lcgr': rear_ft,
        'track': float(case['track_m']) / FT_M,
        'hcg': float(case['cg_height_m']) / FT_M,
        'steer_ratio': 1.0,
        'init_x_pos': x / FT_M,
        'init_y_pos': _flip(y) / FT_M,
        'head_angle': _flip(math.degrees(yaw)),
        'vx_initial': body_u / FT_M / PYCRASH_FTPS_PER_MPH,
        'vy_initial': _flip(body_v_left) / FT_M / PYCRASH_FTPS_PER_MPH,
        'omega_z': _flip(math.degrees(float(case['yaw_rate_rad_s']))),
        'fwd': 0,
        'rwd': 0,
        'awd': 0,
    }
    notes.append(
        f'weight {weight_lb:.1f} lb = mass / slug * 32.2 (pycrash g = 32.2 ft/s^2 = '
        f'{PYCRASH_G_FTPS2 * FT_M:.5f} m/s^2, friction forces 0.08 % above m * 9.80665).'
    )

    # The lateral slope is F_z / alpha_max for every tyre: match C at the mean static load.
    stiffness_lbf = float(case['tyre_cornering_stiffness_n_per_rad']) / LBF_N
    alpha_max = weight_lb / 4 / stiffness_lbf
    front_load_lb = weight_lb * rear_ft / wheelbase_ft / 2
    rear_load_lb = weight_lb * front_ft / wheelbase_ft / 2
    friction = float(case['friction'])
    sim_defaults = {
        'dt_motion': float(case.get('time_step_s', DEFAULT_TIME_STEP_S)),
        'mu_max': friction,
        'alpha_max': alpha_max,
    }
    front_n_per_rad = front_load_lb * LBF_N / alpha_max
    rear_n_per_rad = rear_load_lb * LBF_N / alpha_max
    notes.append(
        f'cornering stiffness: pycrash gives each tyre F_z / alpha_max (load-proportional); '
        f'alpha_max = (W/4) / C = {alpha_max:.5f} rad, saturation at mu * alpha_max = '
        f'{friction * alpha_max:.5f} rad; static front tyre {front_n_per_rad:.0f} N/rad, rear '
        f'{rear_n_per_rad:.0f} N/rad (given {case["tyre_cornering_stiffness_n_per_rad"]} N/rad '
        'per tyre).'
    )

    steer_deg = _flip(math.degrees(float(case['steer_rad'])))
    if steer_deg != 0:
        notes.append(
            f'steer {steer_deg:+.4f} deg in pycrash (positive right) on the outer front wheel, '
            'the inner one more (Ackermann); not the same angle on both front wheels.'
        )
    notes.append(
        f'initial state: body u = {body_u:.4f} m/s, v (left) = {body_v_left:.4f} m/s, heading and '
        'yaw rate sign-flipped to pycrash (clockwise), position Y flipped (exact).'
    )
    return vehicle, sim_defaults, steer_deg, notes


def _brake_input(case: dict) -> tuple[float, list[float] | None, str]:
    """Return pycrash's brake fraction, the per-wheel fractions for the shim (or None), a note."""
    wheels = [float(b) for b in case['wheels']]
    mapping = case.get('brake_mapping', 'uniform')
    if len(set(wheels)) == 1:
        brake = wheels[0]
        if brake >= 1:
            note = 'brake: all four wheels locked -> pycrash brake 1 (every tyre locked), exact.'
        elif brake == 0:
            note = 'brake: all four wheels free rolling -> pycrash brake 0, exact.'
        else:
            note = (
                f'brake: all four wheels {brake:g} -> pycrash brake {brake:g} on every tyre; '
                'pycrash reads it as a brake force of that fraction of mu F_z on a rolling tyre, '
                'not as a slip ratio.'
            )
        return brake, None, note
    if mapping == 'per_wheel_shim':
        note = (
            f'brake: wheels {wheels} (FL, FR, RL, RR) are not expressible in pycrash (one brake '
            'channel for all tyres); applied per wheel by a wrapper that calls pycrash.tire.'
            "tire_force with each wheel's fraction (1 locks that tyre, a fraction < 1 is a "
            'brake force of that fraction of mu F_z). This is not a pycrash input.'
        )
        return float(np.mean(wheels)), wheels, note
    brake = float(np.mean(wheels))
    note = (
        f'brake: wheels {wheels} (FL, FR, RL, RR) are not expressible in pycrash (one brake '
        f'channel for all tyres); closest input used: the mean, {brake:g}, on all four tyres as '
        'a brake force of that fraction of mu F_z on a rolling tyre'
        + ('' if brake >= 1 else ', so no tyre locks')
        + '; the yaw moment of unequal braking is lost.'
    )
    return brake, None, note


@contextlib.contextmanager
def _per_wheel_brakes(pycrash, wheels: list[float] | None):
    """Let pycrash.tire.tire_force see each wheel's own brake fraction during one run."""
    if wheels is None:
        yield None
        return
    original = pycrash.tire.tire_force
    calls = [0]

    def tire_force(vx, vy, fz, steer_angle, brake, *rest):
        wheel = PYCRASH_CALL_ORDER[calls[0] % 4]
        calls[0] += 1
        return original(vx, vy, fz, steer_angle, wheels[wheel], *rest)

    pycrash.tire.tire_force = tire_force
    try:
        yield calls
    finally:
        pycrash.tire.tire_force = original


def _simulate(pycrash, vehicle: dict, sim_defaults: dict, brake, steer_deg, rows, wheels):
    """Run pycrash's motion model for rows time steps; return its table and the wall time."""
    dt = sim_defaults['dt_motion']
    veh = _pycrash_quietly(pycrash.vehicle.Vehicle, 'peer', vehicle)
    veh.driver_input = pd.DataFrame(
        {
            't': np.round(np.arange(rows) * dt, 9),
            'throttle': np.zeros(rows),
            'brake': np.full(rows, brake),
            'steer': np.full(rows, steer_deg),
        }
    )
    with _per_wheel_brakes(pycrash, wheels) as calls:
        start = time.perf_counter()
        veh = _pycrash_quietly(pycrash.vehicle_model.vehicle_model, veh, sim_defaults)
        wall = time.perf_counter() - start
    if calls is not None and calls[0] != 4 * rows:
        raise RuntimeError(
            f'per-wheel shim: {calls[0]} tire_force calls for {rows} steps, not 4 each'
        )
    if len(veh.model) != rows:
        raise RuntimeError(f'pycrash returned {len(veh.model)} rows, expected {rows}')
    return veh.model, wall


def _flip(value: float) -> float:
    """Return -value (as 0.0, not -0.0, for zero): pycrash's y, yaw and yaw rate to ours."""
    return 0.0 - float(value)


def _state(model, i: int) -> dict:
    """Return row i of pycrash's table in SI units and our frame."""
    return {
        'time_s': float(model.t.iloc[i]),
        'position_m': [float(model.Dx.iloc[i]) * FT_M, _flip(model.Dy.iloc[i]) * FT_M],
        'yaw_rad': _flip(model.theta_rad.iloc[i]),
        'velocity_mps': [float(model.Vx.iloc[i]) * FT_M, _flip(model.Vy.iloc[i]) * FT_M],
        'yaw_rate_rad_s': _flip(model.oz_rad.iloc[i]),
    }


def _body_speed_mps(model) -> np.ndarray:
    """Return the CG speed from pycrash's body-frame velocities (the ones its tyres see)."""
    return np.hypot(model.vx.to_numpy(), model.vy.to_numpy()) * FT_M


def _body_track_m(model, vehicle: dict) -> np.ndarray:
    """Return the CG path from the body-frame velocities rotated by the heading, (n, 2), ours.

    pycrash integrates the body-frame velocities (vx, vy, which its tyre forces use) and the
    world-frame ones (Vx, Vy, which its positions Dx, Dy use) separately; in a spin they drift
    apart. This second path (same trapezoid rule) shows how much that moves the rest position.
    """
    theta = model.theta_rad.to_numpy()
    vx, vy = model.vx.to_numpy(), model.vy.to_numpy()
    world = np.column_stack(
        (vx * np.cos(theta) - vy * np.sin(theta), vx * np.sin(theta) + vy * np.cos(theta))
    )
    step = np.diff(model.t.to_numpy())[:, None]
    path = np.cumsum(step * (world[1:] + world[:-1]) / 2, axis=0)
    path = np.vstack(([0.0, 0.0], path)) + [vehicle['init_x_pos'], vehicle['init_y_pos']]
    return np.column_stack((path[:, 0] * FT_M, (0.0 - path[:, 1]) * FT_M))


def _sign_flips(values: np.ndarray) -> int:
    """Return how often consecutive values change sign."""
    signs = np.sign(values)
    return int(np.count_nonzero(signs[1:] * signs[:-1] < 0))


def _rest_index(model) -> int | None:
    """Return the first sample at rest (body speed and yaw rate), None if there is none."""
    resting = (_body_speed_mps(model) < REST_SPEED_MPS) & (
        np.abs(model.oz_rad.to_numpy()) < REST_YAW_RATE_RAD_S
    )
    return int(np.argmax(resting)) if resting.any() else None


def run_case(pycrash, case: dict) -> dict:
    """Run one case to rest (or max_time_s) and return its result in SI and our frame."""
    _check(case)
    vehicle, sim_defaults, steer_deg, notes = _pycrash_inputs(case)
    brake, wheels, brake_note = _brake_input(case)
    notes.insert(0, brake_note)
    dt = sim_defaults['dt_motion']
    rows = int(math.floor(float(case['max_time_s']) / dt + 1e-9)) + 1
    model, wall_full = _simulate(pycrash, vehicle, sim_defaults, brake, steer_deg, rows, wheels)
    final = _state(model, rows - 1)
    rest = _rest_index(model)
    wall = wall_full
    if rest is None:
        index = rows - 1
        notes.append(f'not at rest by max_time_s = {case["max_time_s"]} s: the last sample given.')
        flips = _sign_flips(model.oz_rad.to_numpy()[-CHATTER_STEPS:])
        if flips > CHATTER_STEPS // 4:
            notes.append(
                f'the yaw rate changes sign {flips} times in the last {CHATTER_STEPS} steps: '
                "pycrash's stiff low-speed tyre law and its explicit step are in a limit cycle "
                '(chatter), so it never comes to rest at this time_step_s; try a smaller one.'
            )
    else:
        index = rest
        if rest < rows - 1 and case.get('timing', 'rerun') == 'prorated':
            wall = wall_full * rest / (rows - 1)
            notes.append('wall_time_s prorated from the full run by steps to rest (not rerun).')
        elif rest < rows - 1:
            rerun, wall = _simulate(
                pycrash, vehicle, sim_defaults, brake, steer_deg, rest + 1, wheels
            )
            if _state(rerun, rest) != _state(model, rest):
                notes.append('the timed run to rest differs from the full run at the rest sample.')
    state = _state(model, index)
    body_track = _body_track_m(model, vehicle)
    world_speed = math.hypot(*state['velocity_mps'])
    notes.append(
        f'pycrash runs a fixed duration (no stop at rest): {rows - 1} steps of {dt:g} s to '
        f'{final["time_s"]:g} s. Rest = first sample with body-frame CG speed < '
        f'{REST_SPEED_MPS} m/s and |yaw rate| < {REST_YAW_RATE_RAD_S} rad/s. Positions are '
        "pycrash's Dx, Dy (its integrated world velocity)."
    )
    if world_speed >= REST_SPEED_MPS:
        notes.append(
            f"at rest pycrash's world-frame velocity is still {world_speed:.4f} m/s (integrated "
            'apart from the body-frame one), so its positions keep moving after rest; '
            'rest_position_body_integrated_m integrates the body velocity instead.'
        )
    return {
        'name': case['name'],
        'rest_position_m': state['position_m'],
        'rest_yaw_rad': state['yaw_rad'],
        'rest_time_s': state['time_s'],
        'at_rest': rest is not None,
        'rest_body_speed_mps': float(_body_speed_mps(model)[index]),
        'rest_yaw_rate_rad_s': state['yaw_rate_rad_s'],
        'rest_world_velocity_mps': state['velocity_mps'],
        'rest_position_body_integrated_m': body_track[index].tolist(),
        'final_state': final,
        'drift_after_rest_m': math.dist(state['position_m'], final['position_m']),
        'wall_time_s': wall,
        'wall_time_full_s': wall_full,
        'steps': index,
        'steps_full': rows - 1,
        'wall_time_per_step_s': wall_full / (rows - 1),
        'time_step_s': dt,
        'brake_mapping': (
            'exact'
            if wheels is None and len(set(case['wheels'])) == 1
            else case.get('brake_mapping', 'uniform')
        ),
        'pycrash_inputs': {
            'vehicle': vehicle,
            'sim_defaults': sim_defaults,
            'driver_brake': brake,
            'driver_steer_deg': steer_deg,
            'per_wheel_brake_shim': wheels,
        },
        'notes': ' '.join(notes),
    }


def main() -> int:
    """Read the cases on stdin, print the results as one JSON object on stdout."""
    cases = json.load(sys.stdin)
    if not isinstance(cases, list):
        raise ValueError('stdin must hold a JSON list of cases')
    pycrash = _import_pycrash()
    results = [run_case(pycrash, case) for case in cases]
    output = {
        'pycrash_version': importlib.metadata.version('pycrash'),
        'numpy_version': np.__version__,
        'pandas_version': pd.__version__,
        'model': MODEL,
        'results': results,
    }
    json.dump(output, sys.stdout)
    sys.stdout.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
