"""Sway suppression, eqs. (6)-(8): damp roll, pitch and yaw with horizontal thrust from the IMU body rates.

It works because the thrusters sit below the centre of gravity: a surge force there pitches the boat
(nose up for +f_x) and a sway force rolls it (left side up for +f_y, REP-103). So adding K_p w_p to f_x and
subtracting K_r w_r from f_y applies moments against the measured rates, i.e. extra roll/pitch damping.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from pierlio.nav.params import ControllerGains

FloatArray = npt.NDArray[np.float64]


def suppress_sway(f_R_cmd: npt.ArrayLike, body_rates_rad_s: npt.ArrayLike, gains: ControllerGains) -> FloatArray:
    """[f_x, f_y, m_z] after sway suppression, from the commanded one and body rates [w_r, w_p, w_y]."""
    fx, fy, mz = np.asarray(f_R_cmd, dtype=np.float64)
    w_r, w_p, w_y = np.asarray(body_rates_rad_s, dtype=np.float64)
    return np.array([fx + gains.K_p * w_p, fy - gains.K_r * w_r, mz - gains.K_y * w_y])
