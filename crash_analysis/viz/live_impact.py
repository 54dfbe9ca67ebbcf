"""An impact for people: the marker of a solved impact and its report, the one log text.

The node logs the impact it solved, not a decoded copy of the ROS message it published; the
marker holds the same values as `run_data.impact_from_message` of that message (a test keeps
the two equal). `impact_report` is the text of the solver node's log line and of the Rerun
event log alike; speeds and delta-V in it are km/h, as everywhere people read them.
"""

from datetime import datetime, timezone
import math

import numpy as np

from crash_analysis.core.pipeline import SolvedImpact
from crash_analysis.core.units import KMH_PER_MPS
from crash_analysis.viz.run_data import ImpactMarker


def marker_from_solved(solved: SolvedImpact) -> ImpactMarker:
    """Return the ImpactMarker of a solved impact (world frame; index 0/1 = vehicle 1/2)."""
    event, result = solved.event, solved.result
    outcomes = result.vehicles
    before = event.states
    after = solved.post_impact_states()
    return ImpactMarker(
        stamp_ns=int(event.stamp_ns),
        vehicle_ids=(str(event.vehicle_ids[0]), str(event.vehicle_ids[1])),
        point_m=np.array(event.point_m, dtype=float),
        normal=np.array(event.normal, dtype=float),
        impulse_ns=np.array(result.impulse_ns, dtype=float),
        normal_impulse_ns=float(result.normal_impulse_ns),
        tangential_impulse_ns=float(result.tangential_impulse_ns),
        model=str(result.model),
        regime=str(result.regime),
        restitution=float(solved.settings.restitution),
        delta_v_mps=np.array([o.delta_v_mps for o in outcomes], dtype=float),
        delta_v_magnitude_mps=np.array([o.delta_v_magnitude_mps for o in outcomes], dtype=float),
        pdof_deg=np.array([o.pdof_deg for o in outcomes], dtype=float),
        post_velocity_mps=np.array([s.velocity_mps for s in after], dtype=float),
        post_yaw_rate_rad_s=np.array([s.yaw_rate_rad_s for s in after], dtype=float),
        energy_dissipated_j=float(result.energy.dissipated_j),
        pre_velocity_mps=np.array([s.velocity_mps for s in before], dtype=float),
        pre_yaw_rate_rad_s=np.array([s.yaw_rate_rad_s for s in before], dtype=float),
    )


# Stamps from this on are read as wall-clock time (after 1973) and written as UTC; smaller
# ones are a simulation clock's seconds.
WALL_CLOCK_FROM_NS = 100_000_000 * 1_000_000_000


def stamp_text(stamp_ns: int) -> str:
    """Return a stamp for people: `1.404 s` on a simulation clock, UTC ISO 8601 on a wall clock."""
    if stamp_ns < WALL_CLOCK_FROM_NS:
        return f'{stamp_ns / 1e9:.3f} s'
    when = datetime.fromtimestamp(stamp_ns // 1_000_000 / 1e3, tz=timezone.utc)
    return when.isoformat(timespec='milliseconds').replace('+00:00', 'Z')


def _pair(values: np.ndarray, fmt: str) -> str:
    return ' / '.join('-' if math.isnan(v) else format(v, fmt) for v in map(float, values))


def impact_report(marker: ImpactMarker, index: int) -> tuple[str, str, str]:
    """Return an impact's report, key numbers first: headline, model line, post-impact line.

    For example `impact 0 audi-mazda at 1.404 s: delta-V 42.8 / 56.3 km/h, P 27.4 kN*s,
    PDOF 333 / 5 deg, E 319.0 kJ`, then the model, regime, restitution and impulse components,
    then each vehicle's speed (km/h) and yaw rate (rad/s) after it. The time is the contact
    stamp (`stamp_text`); a PDOF a fixed barrier has not is `-`.
    """
    v1, v2 = marker.vehicle_ids
    p_kns = math.hypot(*marker.impulse_ns) / 1e3
    headline = (
        f'impact {index} {v1}-{v2} at {stamp_text(marker.stamp_ns)}: delta-V '
        f'{_pair(marker.delta_v_magnitude_mps * KMH_PER_MPS, ".1f")} km/h, P {p_kns:.1f} kN*s, '
        f'PDOF {_pair(marker.pdof_deg, ".0f")} deg, E {marker.energy_dissipated_j / 1e3:.1f} kJ'
    )
    model = (
        f'{marker.model} ({marker.regime}), e = {marker.restitution:g}: '
        f'Pn {marker.normal_impulse_ns / 1e3:.2f} kN*s, '
        f'Pt {marker.tangential_impulse_ns / 1e3:.2f} kN*s'
    )
    after = 'after: ' + '; '.join(
        f'{vid} {math.hypot(*marker.post_velocity_mps[k]) * KMH_PER_MPS:.1f} km/h, '
        f'{marker.post_yaw_rate_rad_s[k]:.2f} rad/s'
        for k, vid in enumerate(marker.vehicle_ids)
    )
    return headline, model, after
