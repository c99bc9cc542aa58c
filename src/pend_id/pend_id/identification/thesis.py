"""The thesis' identification protocol (seed 000, SPEC section 3), reproduced on its 28 real runs.

What the authors' Matlab code does (``Modelo_CaixaPreta.m`` + ``ident_ARMAX.m``), step by step:

1. read each sheet, drop its first sample (``data{1,j}(i+1, ...)``), columns PWM %, x %, theta %;
2. cut the run before its first |theta| > acos(1/1.2) = 18.64 % of 180 deg; if no sample exceeds, the
   loop ends without ``break`` and the *last* sample is deleted all the same;
3. the buffer ``data_col`` is never cleared between runs: a run shorter than the previous kept segment
   keeps that segment's trailing rows after its own (runs 8-11 and 13-14 of this data set carry 8-48
   samples of the run before them). With ``matlab_quirks=True`` (default) steps 1-3 are reproduced
   exactly; ``False`` uses the clean :func:`pend_id.data.select` cut instead;
4. for each segment alone: estimate the model, ``compare`` it (free-run simulation, initial state
   estimated) and keep the segment if its fit exceeds 50 %;
5. estimate the model on the kept segments (merged ``iddata``), ``compare`` it. Matlab's compare
   figure shows the first experiment of a merged data set: that figure's number is what the thesis
   prints (checked: our ARX reproduces 91.76 % and 37.53 % to the digit, and the thesis' own printed
   ARMAX models score 94.25 % / 95.88 % on our first kept segment against the printed 94.26 % / 95.94 %).

The fits are done in the thesis' units (PWM %, x % of the rail, theta % of 180 deg): the Runs (SI) are
converted back with :mod:`pend_plant.units` here, at the boundary. Models are returned in both units.
Fits are unit-free; poles are unit-free; gains are not.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pend_plant.units import angle_pct_to_rad, angle_rad_to_pct, cart_m_to_pct, cart_pct_to_m

from .armax import armax
from .arx import arx
from ..data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
from .metrics import compare

KEEP_FIT_PCT = 50.0
"""Segments whose own fit is at or below this are dropped (``ident_ARMAX.m``: ``if Fit>50``)."""

MODELS = (
    # key, structure, (na, nb, nc, nk), input, output
    ('arx_theta_u', 'arx', (2, 2, 0, 1), 'pwm', 'theta'),
    ('arx_x_theta', 'arx', (2, 3, 0, 0), 'theta', 'x'),
    ('armax_theta_u', 'armax', (3, 3, 2, 1), 'pwm', 'theta'),
    ('armax_x_theta', 'armax', (3, 3, 2, 0), 'theta', 'x'),
)

SPEC = {
    'arx_theta_u': {'fit_pct': 91.76},
    'arx_x_theta': {'fit_pct': 37.53},
    'armax_theta_u': {'fit_pct': 94.26, 'poles': [1.062, 0.9349 + 0.025j, 0.9349 - 0.025j],
                      'zeros': [0.9888, -0.4058], 'gain': -0.0019922},
    'armax_x_theta': {'fit_pct': 95.94, 'poles': [0.0771, 1.0 + 0.0007j, 1.0 - 0.0007j],
                      'zeros': [1.072, 0.9344], 'gain': -0.72342},
}
"""The thesis' numbers (SPEC section 3, Tables 9-11, eqs. 95-96)."""

_COL = {'pwm': 0, 'x': 1, 'theta': 2}
_SI_SCALE = {'pwm': 1.0, 'x': float(cart_pct_to_m(1.0)), 'theta': float(angle_pct_to_rad(1.0))}
_SI_NAME = {'pwm': 'u', 'x': 'x', 'theta': 'theta'}


@dataclass
class Segment:
    """A run as the thesis used it, percent units: columns ``pwm, x, theta`` of ``data``."""

    name: str
    data: np.ndarray


@dataclass
class ModelResult:
    """One of the four thesis models (percent units) and its fits."""

    key: str
    structure: str
    orders: tuple
    input: str
    output: str
    model: object
    kept: list
    own_fits: list
    fit_first: float
    fit_sim_pooled: float
    fit_1step_pooled: float
    fit_1step_first: float
    spec: dict = field(default_factory=dict)

    @property
    def model_si(self):
        """The model for SI signals (rad, m; PWM stays %), via :mod:`pend_plant.units`."""
        m = self.model.scaled(_SI_SCALE[self.output], [_SI_SCALE[self.input]])
        m.input_names, m.output_name = [_SI_NAME[self.input]], _SI_NAME[self.output]
        return m

    def to_dict(self):
        z, p, k = self.model.zpk()
        return {'key': self.key, 'structure': self.structure, 'orders': list(self.orders),
                'input': self.input, 'output': self.output, 'units': 'percent',
                'kept': self.kept, 'n_kept': len(self.kept), 'own_fits_pct': self.own_fits,
                'fit_first_pct': self.fit_first, 'fit_sim_pooled_pct': self.fit_sim_pooled,
                'fit_1step_pooled_pct': self.fit_1step_pooled, 'fit_1step_first_pct': self.fit_1step_first,
                'zeros': [[float(v.real), float(v.imag)] for v in z],
                'poles': [[float(v.real), float(v.imag)] for v in p], 'gain': k,
                'model_percent': self.model.to_dict(), 'model_si': self.model_si.to_dict(),
                'spec': {k2: ([[float(np.real(v)), float(np.imag(v))] for v in val]
                              if isinstance(val, list) else val) for k2, val in self.spec.items()}}


def segments(runs, *, matlab_quirks=True, angle_limit_pct=THESIS_ANGLE_LIMIT_PCT):
    """The thesis' data selection of ``runs`` (SI Runs) as percent :class:`Segment` s (module doc)."""
    def pct(run):
        return np.column_stack([run.u, cart_m_to_pct(run.x), angle_rad_to_pct(run.theta)])

    if not matlab_quirks:
        return [Segment(r.name, pct(r)) for r in select(runs, angle_limit_pct)]
    out, buf = [], np.zeros((0, 3))
    for run in runs:
        rows = pct(run)[1:]                                   # Matlab: data{1,j}(i+1, ...)
        if len(buf) < len(rows):
            buf = np.vstack([buf, np.zeros((len(rows) - len(buf), 3))])
        buf[:len(rows)] = rows                                # data_col never cleared
        over = np.flatnonzero(np.abs(buf[:, 2]) > angle_limit_pct)
        cut = over[0] if over.size else len(buf) - 1          # no break: i = numel, last row deleted
        buf = buf[:cut].copy()
        out.append(Segment(run.name, buf.copy()))
    return out


def _fit(structure, orders, data, progress=None):
    na, nb, nc, nk = orders
    if structure == 'arx':
        return arx(data, na, nb, nk)
    return armax(data, na, nb, nc, nk, progress=progress)


def identify(segs, key, structure, orders, inp, out, progress=None):
    """Steps 4-5 of the protocol for one model; returns a :class:`ModelResult`."""
    pairs = [(s.data[:, _COL[out]], s.data[:, _COL[inp]]) for s in segs]
    own, kept = [], []
    for s, d in zip(segs, pairs):
        try:
            f = compare(_fit(structure, orders, d), d, None).fits[0]
        except ValueError:
            f = float('nan')
        own.append(float(f))
        if f > KEEP_FIT_PCT:
            kept.append((s.name, d))
    data = [d for _, d in kept]
    model = _fit(structure, orders, data, progress)
    model.input_names, model.output_name = [inp + '_pct'], out + '_pct'
    sim = compare(model, data, None)
    one = compare(model, data, 1)
    return ModelResult(key, structure, orders, inp, out, model, [n for n, _ in kept], own, sim.fits[0],
                       sim.pooled_fit, one.pooled_fit, one.fits[0], SPEC.get(key, {}))


def reproduce(path, *, matlab_quirks=True, progress=None):
    """Run the whole protocol on the CSV runs in ``path``; returns ``{key: ModelResult}``. The runs
    are read as recorded (``load_runs(..., as_recorded=True)``): the document's script saw every
    sample as written, exp10's last angle reading too (a glitch the other commands repair)."""
    segs = segments(load_runs(Path(path), kind='csv', as_recorded=True), matlab_quirks=matlab_quirks)
    return {key: identify(segs, key, st, orders, i, o, progress) for key, st, orders, i, o in MODELS}


def report(results):
    """Plain-text table of the reproduction next to SPEC section 3."""
    lines = [f'{"model":15s} {"kept":>5s} {"fit (ours)":>10s} {"SPEC":>7s} {"sim pooled":>10s} '
             f'{"1-step":>7s}  poles (ours) | poles (SPEC)']
    for r in results.values():
        poles = ' '.join(_c(p) for p in r.model.poles())
        sp = ' '.join(_c(p) for p in r.spec.get('poles', [])) or '-'
        lines.append(f'{r.key:15s} {len(r.kept):5d} {r.fit_first:10.2f} {r.spec.get("fit_pct", float("nan")):7.2f} '
                     f'{r.fit_sim_pooled:10.2f} {r.fit_1step_pooled:7.2f}  {poles} | {sp}')
    return '\n'.join(lines)


def _c(v):
    v = complex(v)
    return f'{v.real:.4f}' if abs(v.imag) < 1e-12 else f'{v.real:.4f}{v.imag:+.4f}j'
