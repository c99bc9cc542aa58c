"""Conversions between the plant's percent units and SI, in one place.

The real plant, its firmware and the thesis documents use percent:

* cart position: % of the rail, 0-100 % = 0-0.866 m (``RAIL_LENGTH_M``);
* pole angle: % of 180 degrees, 0 % upright, +-100 % hanging down (it wraps past +-100 %);
* actuator command: % of PWM duty, -100...100 %, sign = direction.

The helicopter arm (seed 002) records its angle in degrees (``theta_deg``) and its command in volts
(``voltage_v``, already SI): :func:`deg_to_rad` / :func:`rad_to_deg` convert the angle.

Everything on ROS topics and inside the core is SI (REP 103: m, rad, s). Importers, the serial
bridge and displays call these functions and nothing else to convert.
"""
import math

import numpy as np

RAIL_LENGTH_M = 0.866
"""Usable rail length of the UTFPR plant, m (SPEC section 1: 0-100 % = 0-86.6 cm)."""

PCT_PER_RAD = 100.0 / math.pi
"""Pole angle: percent of 180 degrees per radian."""

PWM_LIMIT_PCT = 100.0
"""Full-scale PWM duty, %."""


def cart_pct_to_m(x_pct, rail_length=RAIL_LENGTH_M):
    """Cart position from % of the rail to metres from the rail's left end."""
    return np.asarray(x_pct, dtype=float) * (rail_length / 100.0)


def cart_m_to_pct(x_m, rail_length=RAIL_LENGTH_M):
    """Cart position from metres (from the rail's left end) to % of the rail."""
    return np.asarray(x_m, dtype=float) * (100.0 / rail_length)


def angle_pct_to_rad(theta_pct):
    """Pole angle from % of 180 degrees to radians (0 upright, +-pi hanging down)."""
    return np.asarray(theta_pct, dtype=float) / PCT_PER_RAD


def angle_rad_to_pct(theta_rad):
    """Pole angle from radians to % of 180 degrees."""
    return np.asarray(theta_rad, dtype=float) * PCT_PER_RAD


def unwrap_angle_pct(theta_pct):
    """Remove the +-100 % wraps of a recorded angle (a swing through the bottom), in %."""
    return angle_rad_to_pct(unwrap_angle_rad(angle_pct_to_rad(theta_pct)))


def unwrap_angle_rad(theta_rad):
    """Remove the +-pi wraps of an angle recorded in radians (a swing through the bottom)."""
    return np.unwrap(np.asarray(theta_rad, dtype=float))


def ms_to_s(t_ms):
    """Time from milliseconds (the firmware's ``t_ms``) to seconds."""
    return np.asarray(t_ms, dtype=float) / 1000.0


def unchanged(values):
    """A quantity recorded in the unit the project keeps it in (``t_s``, ``x_m``, ``theta_rad``;
    ``pwm_pct``, which stays percent): only made an array of floats."""
    return np.asarray(values, dtype=float)


def deg_to_rad(theta_deg):
    """Arm angle from degrees (the arm's CSV files and displays) to radians."""
    return np.radians(np.asarray(theta_deg, dtype=float))


def rad_to_deg(theta_rad):
    """Arm angle from radians to degrees."""
    return np.degrees(np.asarray(theta_rad, dtype=float))


def volts(v):
    """Arm command in V, as recorded (volts are SI: only checked to be an array of floats)."""
    return np.asarray(v, dtype=float)
