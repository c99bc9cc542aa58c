"""Polynomial input-output models ``A(q) y(t) = sum_i B_i(q) u_i(t) + C(q) e(t)`` and their data.

Conventions (as Matlab's ``idpoly`` and Ljung's book):

* polynomials in the delay operator q^-1, stored as coefficient arrays in increasing powers of q^-1:
  ``A = [1, a1, ..., a_na]``, ``C = [1, c1, ..., c_nc]``;
* ``B[i] = [0]*nk_i + [b_i0, ..., b_i(nb_i - 1)]``: the input delay ``nk_i`` is stored as leading zeros;
* ``Ts`` is the sample time, s; the units of y and u are whatever the data had (the model is linear in
  them: e.g. theta in rad per PWM %).

Data for the estimators is a list of experiments (runs); each is fitted with its own initial conditions and
no regressor spans two experiments (as a merged Matlab ``iddata``). :func:`experiments` accepts
`pend_id.data.Run` objects (with ``input``/``output`` signal names) or ``(y, u)`` array pairs.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..data.runs import DataError, common_sample_time


class IdentificationError(ValueError):
    """The data cannot support the requested model (orders, excitation, sample count)."""


PE_RCOND = 1e-9
"""Smallest eigenvalue ratio of an input's covariance matrix for it to count as exciting that order."""


@dataclass
class Experiment:
    """One run as arrays: output ``y`` (N,), inputs ``u`` (N, nu), and a name."""

    y: np.ndarray
    u: np.ndarray
    name: str = ''


def experiments(data, *, input='u', output='theta'):
    """Normalise ``data`` into a list of :class:`Experiment` and the sample time (None if unknown).

    ``data``: a Run, a list of Runs (signals picked by ``input``, a name or list of names among
    ``u``, ``x``, ``theta``, and ``output``), an ``(y, u)`` pair or a list of pairs.
    """
    if isinstance(data, tuple) and len(data) == 2 and not hasattr(data[0], 'signal'):
        data = [data]
    if hasattr(data, 'signal'):
        data = [data]
    inputs = [input] if isinstance(input, str) else list(input)
    runs = [item for item in data if hasattr(item, 'signal')]
    try:
        Ts = common_sample_time(runs) if runs else None
    except DataError as err:
        raise IdentificationError(str(err)) from None
    exps = []
    for k, item in enumerate(data):
        if hasattr(item, 'signal'):
            y = item.signal(output)
            u = np.column_stack([item.signal(n) for n in inputs])
            name = item.name
        else:
            y, u = item
            u = np.asarray(u, dtype=float)
            u = u[:, None] if u.ndim == 1 else u
            name = f'exp{k + 1}'
        y = np.asarray(y, dtype=float).ravel()
        u = np.asarray(u, dtype=float)
        if len(y) != len(u):
            raise IdentificationError(f'{name}: y has {len(y)} samples but u has {len(u)}')
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(u))):
            raise IdentificationError(f'{name}: data contain NaN or inf')
        exps.append(Experiment(y, u, name))
    if not exps:
        raise IdentificationError('no data: an empty list of experiments')
    nu = {e.u.shape[1] for e in exps}
    if len(nu) > 1:
        raise IdentificationError(f'experiments have different numbers of inputs: {sorted(nu)}')
    return exps, Ts


def per_input(value, nu, what):
    """An order given as an int (same for all inputs) or one per input, as a list of ints."""
    vals = [int(value)] * nu if np.isscalar(value) else [int(v) for v in value]
    if len(vals) != nu:
        raise IdentificationError(f'{what} has {len(vals)} entries for {nu} input(s)')
    if any(v < 0 for v in vals):
        raise IdentificationError(f'{what} must be >= 0, got {vals}')
    return vals


def first_sample(na, nb, nk):
    """Index of the first sample whose regressors all lie inside the experiment."""
    return max([na] + [k + b - 1 for b, k in zip(nb, nk)] + [0])


def regressors(exp, na, nb, nk):
    """ARX regressor matrix and target of one experiment, from sample :func:`first_sample` on.

    Row t: ``[-y(t-1) ... -y(t-na), u_i(t-nk_i) ... u_i(t-nk_i-nb_i+1) for each input i]``.
    """
    t0 = first_sample(na, nb, nk)
    N = len(exp.y)
    n = max(N - t0, 0)
    phi = np.empty((n, na + sum(nb)))
    for i in range(1, na + 1):
        phi[:, i - 1] = -exp.y[t0 - i:N - i]
    col = na
    for i, (b, k) in enumerate(zip(nb, nk)):
        for j in range(b):
            phi[:, col] = exp.u[t0 - k - j:N - k - j, i]
            col += 1
    return phi, exp.y[t0:]


def pe_order(signals, max_order):
    """Order of persistent excitation (up to ``max_order``) of a signal, pooled over experiments.

    The order is the largest n whose n x n sample covariance matrix ``R_n = sum u(t-1..t-n) u(..)^T``
    (lags within each experiment, mean not removed) has eigenvalue ratio above :data:`PE_RCOND`.
    """
    order = 0
    for n in range(1, max_order + 1):
        R = np.zeros((n, n))
        for s in signals:
            if len(s) < n:
                continue
            T = np.lib.stride_tricks.sliding_window_view(s, n)
            R += T.T @ T
        ev = np.linalg.eigvalsh(R)
        if ev[-1] <= 0 or ev[0] / ev[-1] <= PE_RCOND:
            break
        order = n
    return order


def check_data(exps, na, nb, nk, n_extra=0, what='ARX'):
    """Raise :class:`IdentificationError` if the experiments cannot support the model orders.

    Checks: enough usable samples for the parameters, every input non-constant and persistently exciting
    of order ``nb_i`` (needed for its ``nb_i`` B coefficients to be unique). Returns the usable count.
    """
    t0 = first_sample(na, nb, nk)
    n_par = na + sum(nb) + n_extra
    n_use = sum(max(len(e.y) - t0, 0) for e in exps)
    if n_use < n_par + 1:
        lens = ', '.join(str(len(e.y)) for e in exps[:5]) + (', ...' if len(exps) > 5 else '')
        raise IdentificationError(
            f'too few samples for {what}: {n_use} usable samples ({len(exps)} experiment(s) of '
            f'{lens} samples, the first {t0} of each lost to the regressors) for {n_par} parameters; '
            f'at least {n_par + 1} needed')
    for i, b in enumerate(nb):
        if b == 0:
            continue
        sig = [e.u[:, i] for e in exps]
        allu = np.concatenate(sig)
        if np.ptp(allu) == 0:
            raise IdentificationError(
                f'input {i} is constant ({allu[0]:g}) in all experiments: it is persistently exciting of '
                f'order {1 if allu[0] != 0 else 0} only and cannot identify dynamics')
        order = pe_order(sig, b)
        if order < b:
            raise IdentificationError(
                f'input {i} is not persistently exciting of order {b} (needed for nb = {b}); '
                f'it supports order {order}: use nb <= {order} or a richer input')
    return n_use


@dataclass
class PolynomialModel:
    """``A(q) y = sum_i B_i(q) u_i + C(q) e``, polynomials in q^-1 (see the module docstring)."""

    A: np.ndarray
    B: list
    C: np.ndarray
    nk: list
    Ts: float | None = None
    noise_variance: float = float('nan')
    method: str = ''
    input_names: list = field(default_factory=list)
    output_name: str = ''
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        self.A = np.atleast_1d(np.asarray(self.A, dtype=float))
        self.C = np.atleast_1d(np.asarray(self.C, dtype=float))
        self.B = [np.atleast_1d(np.asarray(b, dtype=float)) for b in self.B]
        self.nk = [int(k) for k in np.broadcast_to(self.nk, len(self.B))]

    # orders ---------------------------------------------------------------------------------------
    @property
    def na(self):
        return len(self.A) - 1

    @property
    def nc(self):
        return len(self.C) - 1

    @property
    def nb(self):
        return [len(b) - k for b, k in zip(self.B, self.nk)]

    @property
    def orders(self):
        """``(na, nb, nc, nk)`` with nb, nk lists (one per input)."""
        return self.na, self.nb, self.nc, list(self.nk)

    @property
    def n_inputs(self):
        return len(self.B)

    # transfer functions ---------------------------------------------------------------------------
    def tf(self, input=0):
        """``(num, den)`` of B_i/A as polynomials in z (descending powers), equal lengths."""
        b, a = self.B[input], self.A
        n = max(len(a), len(b))
        num = np.concatenate([b, np.zeros(n - len(b))])
        den = np.concatenate([a, np.zeros(n - len(a))])
        return num, den

    def zpk(self, input=0):
        """``(zeros, poles, gain)`` of B_i/A in z, common roots at z = 0 cancelled.

        ``gain`` multiplies the monic factors: G(z) = gain * prod(z - zeros) / prod(z - poles).
        """
        num, den = self.tf(input)
        nz = np.trim_zeros(num, 'f')
        if nz.size == 0:
            return np.array([]), np.roots(np.trim_zeros(den, 'b')), 0.0
        zeros = np.roots(nz)
        poles = np.roots(den)
        zeros, poles = _cancel_origin(zeros, poles)
        return zeros, poles, float(nz[0] / den[0])

    def poles(self):
        """Poles of the deterministic part (roots of A in z), with the cancellation of :meth:`zpk`."""
        return self.zpk(0)[1]

    def zeros(self, input=0):
        """Zeros of B_i/A in z (roots at z = 0 shared with the poles cancelled)."""
        return self.zpk(input)[0]

    def noise_tf(self):
        """``(num, den)`` of C/A in z."""
        n = max(len(self.A), len(self.C))
        return (np.concatenate([self.C, np.zeros(n - len(self.C))]),
                np.concatenate([self.A, np.zeros(n - len(self.A))]))

    def dcgain(self, input=0):
        """Static gain B_i(1)/A(1) (inf for an integrator)."""
        a = self.A.sum()
        return float(self.B[input].sum() / a) if a != 0 else float('inf')

    def scaled(self, y_scale=1.0, u_scale=None):
        """The same model for signals ``y' = y_scale y``, ``u_i' = u_scale[i] u_i`` (unit conversion)."""
        u_scale = [1.0] * self.n_inputs if u_scale is None else list(np.broadcast_to(u_scale, self.n_inputs))
        return PolynomialModel(self.A.copy(), [b * y_scale / s for b, s in zip(self.B, u_scale)],
                               self.C.copy(), list(self.nk), self.Ts, self.noise_variance * y_scale ** 2, self.method,
                               list(self.input_names), self.output_name, dict(self.info))

    # serialisation --------------------------------------------------------------------------------
    def to_dict(self):
        """JSON-ready description (schema in :mod:`pend_id.cli`)."""
        na, nb, nc, nk = self.orders
        d = {'type': 'polynomial', 'method': self.method, 'Ts': self.Ts,
             'orders': {'na': na, 'nb': nb, 'nc': nc, 'nk': nk},
             'A': self.A.tolist(), 'B': [b.tolist() for b in self.B], 'C': self.C.tolist(),
             'noise_variance': _num(self.noise_variance),
             'input': self.input_names, 'output': self.output_name,
             'info': {k: _jsonable(v) for k, v in self.info.items()}, 'tf': []}
        for i in range(self.n_inputs):
            num, den = self.tf(i)
            z, p, k = self.zpk(i)
            d['tf'].append({'num': num.tolist(), 'den': den.tolist(), 'zeros': _cplx(z),
                            'poles': _cplx(p), 'gain': k})
        return d

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict`."""
        nv = d.get('noise_variance')
        return cls(d['A'], d['B'], d['C'], d['orders']['nk'], d.get('Ts'),
                   float('nan') if nv is None else float(nv), d.get('method', ''),
                   list(d.get('input', [])), d.get('output', ''), dict(d.get('info', {})))


def _cancel_origin(zeros, poles, tol=1e-12):
    z0 = np.abs(zeros) < tol
    p0 = np.abs(poles) < tol
    n = min(z0.sum(), p0.sum())
    if n:
        zeros = np.concatenate([zeros[~z0], np.zeros(z0.sum() - n)])
        poles = np.concatenate([poles[~p0], np.zeros(p0.sum() - n)])
    return zeros, poles


def _num(v):
    return None if v is None or not np.isfinite(v) else float(v)


def _cplx(arr):
    return [[float(np.real(v)), float(np.imag(v))] for v in np.atleast_1d(arr)]


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v
