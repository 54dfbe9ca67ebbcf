"""Tyre marks: where each wheel went over the road and where it slid (the marks it leaves).

A wheel marks the road where its contact patch slides as a whole: where its theoretical slip
(the brush model of :mod:`.dynamics`) reaches the full-sliding slip 3 mu F_z / C at its static
load F_z. That is the slip at which the tyre's force saturates at mu F_z: a locked wheel's skid
mark, a yawing car's curved yaw marks. (The dynamic loads differ from the static ones by the
load transfer; the threshold uses the static ones, documented in docs/runout.md.)
"""

from dataclasses import dataclass

import numpy as np

from crash_analysis.core.runout.dynamics import (
    full_sliding_slip,
    patch_motion,
    theoretical_slip,
    WheelSet,
    X,
    Y,
    YAW,
)


@dataclass(frozen=True)
class WheelMarks:
    """The four wheels of one vehicle over time: world positions and whether they slide."""

    t_s: np.ndarray  # (T,)
    position_m: np.ndarray  # (T, 4, 2), wheels front left, front right, rear left, rear right
    slip: np.ndarray  # (T, 4) theoretical slip |V_s| / |V_r|
    sliding: np.ndarray  # (T, 4) bool: the patch slides, the wheel leaves a mark


def wheel_marks(t_s: np.ndarray, states: np.ndarray, wheels: WheelSet) -> WheelMarks:
    """Return the wheel paths and marks of ONE vehicle (wheels of N = 1) from states (T, 8)."""
    count = states.shape[0]
    repeated = wheels.take(np.zeros(count, dtype=int))
    cos_yaw = np.cos(states[:, YAW])[:, None]
    sin_yaw = np.sin(states[:, YAW])[:, None]
    world_x = states[:, X][:, None] + cos_yaw * repeated.x_m - sin_yaw * repeated.y_m
    world_y = states[:, Y][:, None] + sin_yaw * repeated.x_m + cos_yaw * repeated.y_m
    slip = theoretical_slip(patch_motion(states, repeated), repeated)
    sliding = slip >= full_sliding_slip(repeated)
    return WheelMarks(
        t_s=np.asarray(t_s, dtype=float),
        position_m=np.stack([world_x, world_y], axis=-1),
        slip=slip,
        sliding=sliding,
    )
