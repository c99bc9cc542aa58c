"""The thesis' cascade PI-DF tunings and the linear models they were designed on (seed 000).

Units: the gains are in the units they were designed in and that the firmware ran on, percent:
theta in % of 180 degrees, x in % of the rail, u in % PWM. The inner loop turns the angle error
(%) into PWM (%), the outer loop turns the cart error (%) into the inner reference (% of 180 deg).
:class:`pend_control.cascade.CascadePIDF` converts the SI measurements to percent in one place.

Sign convention: identical to ours (theta > 0 when the pole top leans toward +x, u > 0 pushes the
cart toward +x). The thesis' G_theta/u has the same negative gain as our B[3] = -4.772 per N, so
the negative inner gains (u = -Kp theta = +92 theta with Kp = -92.2) push the cart under the pole.

Unit caveat of the white-box design: G_theta/u (eq. 87) is in rad per N and G_x/theta (eq. 88) in
m per rad, but the designed controllers ran on % signals. Read in percent, the white-box inner loop
gain is (100/pi) rad->% times the actuator gain (N per % PWM) larger than designed: 31.8 x 0.262 =
8.3 times with our default actuator gain. The ARMAX models were identified from percent data, so the
ARMAX tuning is consistent. See docs/control.md.
"""

TS = 0.01
"""Sample time of every tuning, s."""

# Thesis transfer functions, descending powers of z: (num, den). Source: seed 000 eqs. 87-88
# (white box, rad/N and m/rad) and eqs. 95-96 (ARMAX, identified from percent data: %/% PWM, %/%).
MODELS = {
    'whitebox': {
        'G_theta_u': ([-2.387e-4, -2.387e-4], [1.0, -2.003, 1.0]),
        'G_x_theta': ([-0.3057, 0.3057 * 2.001, -0.3057 * 0.998], [1.0, -2.0, 1.0]),
        'units': 'G_theta_u rad/N, G_x_theta m/rad',
        'source': 'seed 000 eqs. 87-88 (white box, ZOH at 10 ms)',
    },
    'armax': {
        'G_theta_u': {'zeros': [0.9888, -0.4058], 'poles': [1.062], 'poly': [1.0, -1.87, 0.8747],
                      'k': -0.0019922},
        'G_x_theta': {'zeros': [1.072, 0.9344], 'poles': [0.0771], 'poly': [1.0, -2.0, 1.0],
                      'k': -0.72342},
        'units': 'G_theta_u % of 180 deg per % PWM, G_x_theta % of rail per % of 180 deg',
        'source': 'seed 000 eqs. 95-96 (ARMAX, Table 10 orders)',
    },
}

# Controllers as designed on the root locus: k (z - z1)(z - z2) / ((z - 1)(z - pole)).
ZPK = {
    'whitebox_rootlocus': {
        # Table 5 prints the pole as +0.93; the Matlab script and Table 8 use -0.93 (Tf = 0.0052)
        'inner': {'zeros': [0.96, 0.95], 'pole': -0.93, 'k': -2000.0},   # eq. 89
        'outer': {'zeros': [0.999, 0.98], 'pole': 0.0, 'k': 13.0},       # eq. 92
    },
    'armax_rootlocus': {
        'inner': {'zeros': [0.95, 0.6], 'pole': 0.0, 'k': -222.7},       # eq. 97
        'outer': {'zeros': [0.999, 0.992], 'pole': 0.96, 'k': 0.4},      # eq. 100
    },
}

PRESETS = {
    'whitebox_rootlocus': {
        'inner': {'Kp': -92.2, 'Ki': -207.0, 'Kd': -9.89, 'Tf': 0.0052},
        'outer': {'Kp': 0.273, 'Ki': 0.026, 'Kd': 0.127, 'Tf': 0.01},
        'model': 'whitebox',
        'source': 'seed 000 Table 7 (eqs. 89, 92), root locus on the white-box model',
    },
    'armax_rootlocus': {
        'inner': {'Kp': -95.7, 'Ki': -445.0, 'Kd': -1.27, 'Tf': 0.010},
        'outer': {'Kp': 0.088, 'Ki': 0.008, 'Kd': 0.078, 'Tf': 0.250},
        'model': 'armax',
        'source': 'seed 000 Table 14 (eqs. 97, 100), root locus on the ARMAX model',
    },
    'ziegler_nichols': {
        # outer loop: Tables 17-18 PID row (Kp = 0.24, Ti = 0.665 s, Td = 0.16625 s; the printed
        # Ti and Td follow Pcr = 1.33 s, the text says 1.29 s), Tf = 0.250 s as the thesis chose;
        # the inner loop cannot be tuned by Ziegler-Nichols (section 4.4): ARMAX root-locus inner.
        'inner': {'Kp': -95.7, 'Ki': -445.0, 'Kd': -1.27, 'Tf': 0.010},
        'outer': {'Kp': 0.24, 'Ki': 0.24 / 0.665, 'Kd': 0.24 * 0.16625, 'Tf': 0.250},
        'model': 'armax',
        'source': 'seed 000 section 4.4, Tables 17-18 (Kcr = 0.40); inner loop from Table 14',
    },
}
"""Cascade PI-DF gains by name, percent units (see the module docstring)."""

ZIEGLER_NICHOLS_TEST = {'Kcr': 0.40, 'Pcr': 1.29, 'Pcr_tables': 1.33}
"""The sustained-oscillation test of the outer loop (seed 000 section 4.4, Tables 16-18)."""


def preset(name):
    """A copy of the gains of preset ``name``; a clear error for an unknown name."""
    if name not in PRESETS:
        raise KeyError(f'unknown preset {name!r}; presets: {", ".join(PRESETS)}')
    p = PRESETS[name]
    return {'inner': dict(p['inner']), 'outer': dict(p['outer'])}


def si_design_to_percent(name='whitebox_rootlocus', actuator_gain=0.262, rail_length=0.866):
    """The gains of a preset designed on SI transfer functions (rad/N, m/rad), converted to the
    percent signals the controller runs on, so that the loops have the designed gains.

    inner (u % PWM per theta %): K_SI [N/rad] * (pi/100) [rad/%] / actuator_gain [N/%];
    outer (theta % per x %): K_SI [rad/m] * (rail/100) [m/%] * (100/pi) [%/rad]. Tf unchanged.
    """
    import math
    g = preset(name)
    k_in = (math.pi / 100.0) / float(actuator_gain)
    k_out = (rail_length / 100.0) * (100.0 / math.pi)
    for loop, k in (('inner', k_in), ('outer', k_out)):
        g[loop] = {n: (v if n == 'Tf' else v * k) for n, v in g[loop].items()}
    return g
