"""What fitted effects read as together: one cause that two catalog laws fit at once.

Some faults of a rig are, to the data, two catalog laws at once, in a ratio the rig's own values
fix. A user who sees the two fitted should be told which single cause they point at and how to
check it, before fixing two things.

* **A rail that is not level.** Along a rail rising by ``tilt`` toward +x gravity pulls cart and
  pole toward -x with (M + m) g sin(tilt), and the pole, whose angle is read from the rail's normal,
  balances vertical, where it reads ``tilt``. To the model: ``pole_angle_offset`` of the tilt with
  ``cart_bias_force`` of f_b = -(M + m) g sin(offset), to first order; the catalog's
  ``rail_tilt`` is the law itself, and the ladder finds it where the pair, one law at a time, is
  not found (``python bench/tilt_probe.py``, docs/diagnosis.md, "A rail that is not level"). A
  model fitted with the pair (by hand, or before the law) gets this reading.

Each reading is a dict: ``cause``, ``consistent`` (the fitted sizes are in the cause's ratio),
the figures it rests on, and ``text`` (what to conclude and the experiment that checks it).
"""
import math

from pend_plant.effects import CATALOG

RATIO_TOL = 0.25
"""Relative mismatch of the bias against the one the fitted offset's tilt makes, accepted as that
tilt (the size tolerance of issue 8's goal); a mismatch within 2 standard deviations of the fits
is accepted too."""


def rail_tilt(model, std=None):
    """The tilt reading of ``model`` (fitted, a :class:`pend_plant.model.Model`) with 1-sigma
    ``std`` ({param: sigma}); None unless it has both ``cart_bias_force`` and ``pole_angle_offset``."""
    if not (model.has('cart_bias_force') and model.has('pole_angle_offset')):
        return None
    std = std or {}
    p = model.plant
    weight = (p.cart_mass + p.pole_mass) * p.gravity            # N: the slope force per sin(tilt)
    f_b = float(model.get('cart_bias_force.f_b'))
    offset = float(model.get('pole_angle_offset.offset'))
    expected = -weight * math.sin(offset)
    s_b = std.get('cart_bias_force.f_b') or 0.0
    s_e = weight * abs(math.cos(offset)) * (std.get('pole_angle_offset.offset') or 0.0)
    miss = abs(f_b - expected)
    consistent = bool(miss <= RATIO_TOL * abs(expected) or miss <= 2.0 * math.hypot(s_b, s_e))
    tilt_deg = math.degrees(offset)
    rise_mm = 1e3 * p.rail_length * math.sin(offset)
    lower = '-x (the left end)' if offset > 0 else '+x (the right end)'
    # the catalog's experiment for the tilt, with this tilt's size at this rig's rail
    check = (f'a {abs(tilt_deg):.2g} deg tilt is {abs(rise_mm):.2g} mm over the rail\'s {p.rail_length:g} m; '
             + CATALOG['rail_tilt'].tell_apart)
    if consistent:
        text = (f'cart_bias_force ({f_b:+.3g} N) with pole_angle_offset ({tilt_deg:+.2g} deg) is what a '
                f'rail tilted by {tilt_deg:+.2g} deg makes (lower toward {lower}; that tilt pulls '
                f'{expected:+.3g} N): one cause, not two, and the catalog has its law (fit it as one: '
                f'--add rail_tilt). To check: {check}')
    else:
        text = (f'cart_bias_force ({f_b:+.3g} N) with pole_angle_offset ({tilt_deg:+.2g} deg), but not in '
                f'the ratio a tilt makes (a {tilt_deg:+.2g} deg tilt pulls {expected:+.3g} N): more than a '
                f'tilted rail, or not one. To tell: {check}')
    return {'cause': 'rail_tilt', 'consistent': consistent, 'tilt_deg': tilt_deg, 'bias_N': f_b,
            'bias_of_that_tilt_N': expected, 'text': text}


def readings(model, std=None):
    """Every reading that applies to ``model`` (see the module): a list, empty when none does."""
    return [r for r in (rail_tilt(model, std),) if r is not None]
