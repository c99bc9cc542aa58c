"""Candidates "this nominal parameter is wrong", beside the missing effects.

A model can fail on real data without any effect missing: a nominal value may be off. Each entry of
:data:`NOMINAL_CANDIDATES` names one such value: the model parameter it frees (dotted name of
:mod:`pend_plant.model`), the prior from the documents (the measured value, its stated
uncertainty, the document's words), the range searched, the physical story, the effects and other
nominal values it looks like to the data, and the experiment that tells them apart.

What the data can see (why the look-alikes are what they are): in the cart-pole equations
(SPEC section 1, eqs. 43-47; :mod:`pend_plant.kernel`) the mechanical parameters enter only as
``M + m``, ``m l`` and ``J = I + m l^2`` (with ``m g l = g * m l``), and the PWM only as
``k u`` (``k`` = actuator gain). Dividing both equations by ``k`` leaves the motion unchanged, so
with the gain free a recording determines three ratios, ``(M + m)/k``, ``m l/k`` and ``J/k``, and
no more: M, m, l, I and k cannot all be tested at once, and m, l and I are look-alikes of each other
(only ``m l`` and ``J`` are seen). A nominal candidate frees one parameter with the others held at
their documented values; its rival candidates free another one of the same ratio.

Encoder scales are not model parameters: see :data:`NOMINAL_CANDIDATES` ``cart_encoder_scale`` and
``pole_encoder_scale`` (``param`` None, ``how`` says how they could be) and :func:`rescaled` to test
a given scale on the data.

Plain Python, no ROS. :func:`nominal_candidate` returns the model with the parameter free, the
bounds and starting values in ``model.meta`` for the estimator (``Session.fit(bounds=...)``; the
starting values go into ``starts`` vectors with the other free parameters at their values).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from pend_plant.model import load_model


@dataclass(frozen=True)
class NominalCandidate:
    """One "nominal value is wrong" hypothesis.

    ``param``: the model parameter freed (None: not a model parameter yet, see ``how``);
    ``unit``; ``document_value`` and ``document_sigma`` (the documents' value and stated
    uncertainty, same unit; None if not stated); ``source`` (document and its words);
    ``bounds_rel`` (lower, upper) factors on the model's value: the range searched;
    ``alternatives_rel``: other starting values (factors on the model's value) the documents
    suggest; ``story``; ``look_alikes`` (effect ids of the catalog and names of other candidates); ``tell_apart``
    (the experiment); ``how`` (for non-parameters: how it could become one).
    """

    name: str
    param: str | None
    unit: str
    document_value: float | None
    document_sigma: float | None
    source: str
    bounds_rel: tuple
    story: str
    look_alikes: tuple
    tell_apart: str
    alternatives_rel: tuple = ()
    how: str = ''

    def to_dict(self):
        return asdict(self)


_ML2 = 0.105 * 0.074 ** 2          # m l^2 of the UTFPR pole, kg m^2 (5.75e-4)

NOMINAL_CANDIDATES = (
    NominalCandidate(
        'cart_mass', 'plant.cart_mass', 'kg', 0.606, 0.002,
        'seed 000 Table 3: "M 6,06e-1 +- 2,00e-3 kg, Massa do carro" (weighed)',
        (0.8, 3.0),
        'the force accelerates more than the weighed cart: the belt, both pulleys and the motor '
        'rotor turn with it, and their inertia reflected to the rail (J/r^2) adds to M; the '
        'scale reading itself is good to 0.3 %',
        ('actuator_gain', 'pole_mass', 'cart_encoder_scale'),
        'the cart equation sees (M + m)/k: rerun an excitation with a known mass (e.g. 0.2 kg) '
        'added to the cart; the gain stays and M moves by the added mass. Free coasting with the '
        'pole removed gives (M_eff)/k alone'),
    NominalCandidate(
        'pole_mass', 'plant.pole_mass', 'kg', 0.105, 0.005,
        'seed 000 Table 3: "m 1,05e-1 +- 5,00e-3 kg, Massa do pendulo" (the rotating assembly, '
        'weighed)',
        (0.7, 1.5),
        'the rotating assembly weighs more or less than the number used (the pole encoder disc, '
        'the shaft and its screws rotate with it, the bearing housing does not)',
        ('pole_com_distance', 'pole_inertia', 'cart_mass'),
        'the motion sees m only in M + m, m l and I + m l^2: weigh the rotating parts together; '
        'the data alone cannot separate m from l'),
    NominalCandidate(
        'pole_com_distance', 'plant.pole_com_distance', 'm', 0.074, 0.001,
        'seed 000 Table 3 and its method: "l 7,40e-2 +- 1,00e-3 m"; "posicionar o conjunto '
        'rotativo na horizontal e equilibra-lo sobre uma ponta suficientemente fina"',
        (0.7, 1.4),
        'the centre of mass found by balancing the assembly on a knife edge is off (the assembly '
        'balanced without its shaft or screws), so m l and the gravity torque m g l are off',
        ('pole_mass', 'pole_inertia'),
        'the data see m l and I + m l^2 only: a hanging small-swing period T gives '
        '(I + m l^2)/(m g l) = (T/2 pi)^2, a static tilt test with a known side force gives m g l'),
    NominalCandidate(
        'pole_inertia', 'plant.pole_inertia', 'kg*m^2', 1.80e-3, 1.0e-4,
        'seed 000 Table 3: "I 1,80e-3 +- 1,00e-4 kgm^2, Momento de inercia do conjunto rotativo", '
        'from eq. 63 I = m g l (T/2 pi)^2 with T = 0.96 +- 0.03 s. The model file (utfpr2022.yaml) '
        'notes: that formula gives the inertia about the PIVOT, but the equations use I about the '
        'centre of mass (they add m l^2); the physical value would be I - m l^2 = 1.225e-3',
        (0.5, 1.3),
        'the documented I is the pivot inertia of the small-swing formula, used where the '
        'equations add m l^2 again: the pole is modelled m l^2 = 5.75e-4 kg m^2 (32 %) too heavy '
        'to swing, so it falls too slowly in the model',
        ('pole_mass', 'pole_com_distance', 'pole_viscous'),
        'a hanging small-swing period (T = 0.96 s documented) fixes I + m l^2 = m g l (T/2 pi)^2 '
        'independently of the cart; with it, the upright fall rate tells I from m l',
        alternatives_rel=((1.80e-3 - _ML2) / 1.80e-3,)),
    NominalCandidate(
        'actuator_gain', 'actuator.gain', 'N/%', 0.262, None,
        'not in the documents; utfpr2022.yaml: the first Markov parameter of the thesis\' ARMAX '
        'theta/PWM model over that of the white-box model gives 0.262 N per % PWM ("pend-id fit '
        're-estimates it")',
        (0.1, 3.0),
        'the force per % PWM of the H-bridge, motor and belt depends on the supply voltage, the '
        'motor constant and the pulley radius, none of which were measured',
        ('cart_mass', 'cart_viscous', 'motor_back_emf', 'pwm_deadband', 'cart_encoder_scale'),
        'a static pull test: the stalled cart held by a spring balance at several PWM levels'),
    NominalCandidate(
        'rail_length', 'plant.rail_length', 'm', 0.866, None,
        'SPEC section 1 and seed 000: "O eixo x tem uma escala entre 0 cm a 86,6 cm" (0-100 % of '
        'the rail)',
        (0.9, 1.1),
        'in the model the rail length only places the end stops; where it matters to the data it '
        'is the scale from % of the rail to metres, i.e. the cart encoder scale (below)',
        ('cart_encoder_scale',),
        'measure the travel between the two referenced end positions with a tape'),
    NominalCandidate(
        'cart_encoder_scale', None, '1', 1.0, None,
        'seed 000: the cart is read "por meio da movimentacao da correia ... faz a polia do encoder '
        'girar"; counts become % of the 86.6 cm rail in the firmware (SPEC section 1)',
        (0.9, 1.1),
        'the counts-to-% constant of the cart encoder (pulley diameter, belt pitch, the rail '
        'length used in the firmware) is off: every recorded x is scaled by s about the '
        'reference (left) end',
        ('actuator_gain', 'cart_mass', 'rail_length'),
        'move the cart a measured distance (tape) and read the encoder',
        how='an output effect "encoder_scale" (x_meas = s_x x, theta_meas = s_theta theta) in '
            'pend_plant.effects.sensor, applied by diagnosis.prediction.Predictor to predicted '
            'positions as belt_backlash is, would make it fittable; it is not in the catalog yet '
            '(adding it changes the candidates every diagnosis ranks). Meanwhile rescaled() tests '
            'a given scale on the data'),
    NominalCandidate(
        'pole_encoder_scale', None, '1', 1.0, None,
        'seed 000: angle in % of 180 deg; data/tcc_identification/README.md: theta steps of 0.083 % ~ '
        '0.15 deg',
        (0.9, 1.1),
        'the counts per revolution of the pole encoder used in the firmware are off (a 4x/2x '
        'decoding mix-up gives exactly 2 or 0.5): every recorded angle is scaled by s',
        ('pole_inertia', 'pole_com_distance', 'actuator_gain'),
        'turn the pole from upright to hanging: the reading must change by exactly 100 % of 180 deg',
        how='the same output effect as cart_encoder_scale (its theta factor)'),
)
"""The catalog of nominal-value candidates (see :class:`NominalCandidate`)."""

BY_NAME = {c.name: c for c in NOMINAL_CANDIDATES}


def nominal_candidate(model, name):
    """``model`` (Model or shipped name) with the parameter of candidate ``name`` free.

    The search range is the candidate's ``bounds_rel`` times the model's current value, clipped
    to the parameter's own bounds. Returned in ``model.meta``: ``bounds`` {param: (lo, hi)} and
    ``starts`` {param: [values]} (the documents' alternative values, e.g. the centre-of-mass
    inertia: put into ``Session.fit``'s ``starts`` vectors with the other free parameters at their
    values), and ``nominal_candidate`` (the candidate's dict); ``bounds`` goes to ``Session.fit``
    as it is. Raises ValueError for an unknown name or a candidate that is not a model
    parameter (the message says how it could be one).
    """
    cand = BY_NAME.get(name)
    if cand is None:
        raise ValueError(f'unknown nominal candidate {name!r}; known: {", ".join(BY_NAME)}')
    if cand.param is None:
        raise ValueError(f'{name} is not a parameter of the model: {cand.how}')
    model = load_model(model)
    value = float(model.get(cand.param))
    lo0, hi0, _ = model.bounds(cand.param)
    if value <= 0:
        raise ValueError(f'{name}: {cand.param} = {value} in {model.name}: a relative prior needs a '
                         f'positive nominal value')
    lo = max(lo0, cand.bounds_rel[0] * value)
    hi = min(hi0, cand.bounds_rel[1] * value)
    starts = [min(max(f * value, lo), hi) for f in cand.alternatives_rel]
    meta = dict(model.meta)
    meta['bounds'] = dict(meta.get('bounds', {}), **{cand.param: (lo, hi)})
    meta['starts'] = dict(meta.get('starts', {}), **{cand.param: starts})
    meta['nominal_candidate'] = cand.to_dict()
    return replace(model.with_free(cand.param), meta=meta)


def fittable():
    """Names of the candidates that are model parameters (those :func:`nominal_candidate` frees)."""
    return [c.name for c in NOMINAL_CANDIDATES if c.param is not None]


def rescaled(runs, cart_scale=1.0, pole_scale=1.0):
    """The runs as they would read with the encoder scales corrected: ``x / cart_scale`` (about the
    rail's left end, the cart encoder's reference), ``theta / pole_scale``. A recorded scale error
    ``s`` is undone by ``rescaled(runs, s)``; comparing a model's fit on a few scales tests the
    encoder-scale candidates until they are an effect of the catalog."""
    if cart_scale <= 0 or pole_scale <= 0:
        raise ValueError(f'scales must be > 0, got cart {cart_scale}, pole {pole_scale}')
    out = []
    for r in runs:
        sp = None if r.setpoint is None else r.setpoint / cart_scale
        out.append(replace(r, x=r.x / cart_scale, theta=r.theta / pole_scale, setpoint=sp))
    return out
