"""k-step-ahead prediction of recorded runs by a physical model, over windows (multiple shooting).

The upright pendulum is open-loop unstable, so a free-run simulation of a recording diverges
whatever the model. Instead the recording is cut into windows of ``H`` sample periods; in each
window the model is simulated from an initial state with the *recorded* command (so closed-loop
recordings work too: the command the controller actually sent is known) and compared with the
measured x and theta. The window's initial state is not taken from the data: positions are
quantised and velocities differentiated from them are too noisy to start an unstable prediction
from. It is a nuisance unknown, estimated with the model parameters (see :mod:`.estimate`).

Two uses of the same machinery, told apart by masks:

* **estimation windows** (``make_windows(..., lookback=0)``): consecutive, non-overlapping
  windows; every sample of a window is both fitted (its initial state) and scored;
* **prediction windows** (``lookback=L``): the initial state at ``k - L`` is fitted on the
  samples ``k - L .. k`` only, then the model predicts ``k + 1 .. k + H`` from it; only these
  unseen samples are scored. This is a true H-step-ahead prediction, used for every reported fit.

Conventions: SI (m, rad, s), command in % PWM, measured signals ``y[..., 0] = x``,
``y[..., 1] = theta``. The simulation uses :func:`pend_plant.simulate.simulate_batch` (RK4 with
step ``dt``, which must divide Ts) and applies the output effects the model carries
(``belt_backlash`` to the predicted cart position, ``pole_angle_offset`` to the angle: a window's
state is then read in the encoder's frame, the model simulated from the true angle, the state minus
the offset); encoder quantisation is treated as
measurement noise and not applied to predictions (it would make the cost piecewise constant).
"""
from dataclasses import dataclass, field

import numpy as np

from pend_plant.model import load_model
from pend_plant.simulate import simulate_batch

from ..data.runs import DataError, common_sample_time

LOST_GUARD = 20
"""Samples before a window's start whose command must be recorded (``Run.u_lost``) for the window to
be used: they set the actuator lag's and an input delay's state at the start (a lag of 60 ms keeps
4 % of a command 20 samples old at 100 Hz)."""
KPRE = 40
"""Commands kept before each window: they feed an input delay (up to KPRE * Ts) and the actuator
lag's force at the window start (:meth:`Predictor._lag_force`). 40 at 100 Hz: a 60 ms lag forgets
all but 0.1 % of the force before them (with 12, as before, 14 %)."""

STATE_SCALE = np.array([1e-3, 1e-2, 1e-3, 1e-2])
"""Typical size of an initial-state correction (m, m/s, rad, rad/s): scaling and damping."""


@dataclass
class Windows:
    """Windows cut from runs, stacked for batched simulation.

    u: (N, KPRE + n) commands (the KPRE first are the ones before the window start);
    y: (N, n + 1, 2) measured (x, theta); fit_mask / eval_mask: (N, n + 1) bool;
    s0: (N, 4) initial-state guess at the window start; run: (N,) run index; start: (N,) index of
    the window's first sample in its run; lookback: samples before the prediction origin.
    """

    u: np.ndarray
    y: np.ndarray
    fit_mask: np.ndarray
    eval_mask: np.ndarray
    s0: np.ndarray
    run: np.ndarray
    start: np.ndarray
    Ts: float
    lookback: int = 0
    names: list = field(default_factory=list)
    smoothed: bool = False
    """True when ``s0`` are smoothed measured states (:mod:`.smoothing`)."""
    s0_std: np.ndarray = None
    """(N, 4) standard deviations of smoothed ``s0`` (the prior of the state correction)."""

    def __len__(self):
        return self.u.shape[0]

    @property
    def n(self):
        return self.y.shape[1] - 1

    def head(self, k):
        """These windows cut after their first ``k`` sample periods (the commands and samples
        beyond dropped): what fitting an origin on its lookback needs, when simulating the
        horizon the fit never looks at would only cost time. The model is causal, so a cut
        window's predictions are the first ``k + 1`` samples of the whole one's."""
        k = int(k)
        if k >= self.n:
            return self
        return Windows(self.u[:, :KPRE + k], self.y[:, :k + 1], self.fit_mask[:, :k + 1],
                       self.eval_mask[:, :k + 1], self.s0, self.run, self.start, self.Ts, self.lookback,
                       self.names, self.smoothed, self.s0_std)

    def subset(self, idx):
        idx = np.asarray(idx)
        return Windows(self.u[idx], self.y[idx], self.fit_mask[idx], self.eval_mask[idx],
                       self.s0[idx], self.run[idx], self.start[idx], self.Ts, self.lookback,
                       self.names, self.smoothed, None if self.s0_std is None else self.s0_std[idx])


def _velocity_guess(pos, Ts):
    """Rate at the first sample of a least-squares parabola through the first (up to 8)
    samples: m/s or rad/s (the pole accelerates too fast for a straight line)."""
    k = min(len(pos), 8)
    if k < 2:
        return 0.0
    t = np.arange(k) * Ts
    return float(np.polyfit(t, pos[:k], min(2, k - 1))[-2])


def make_windows(runs, horizon_s, *, lookback_s=0.0, stride_s=None, min_fraction=0.5, smoothed=False,
                 timing=True):
    """Cut ``runs`` into windows of ``horizon_s`` seconds (after ``lookback_s`` seconds of state fit).

    ``stride_s`` defaults to the window length (non-overlapping). Windows of a run shorter than a
    full window are kept (masked) if they hold at least ``min_fraction`` of it. ``smoothed``: the
    initial states are the smoothed measured states (:func:`.smoothing.smoothed_states`) and the
    first sample (the origin itself) is not scored; ``timing``: with the drive's timing read off each
    run (:func:`.smoothing.input_shape`; False: as if the command acted at once, an ablation). A
    window that needs a command the recording lost (``Run.u_lost``, within ``LOST_GUARD`` samples
    before its start or inside it) is left out.
    """
    if smoothed:
        from .smoothing import smoothed_states
        states, stds = zip(*[smoothed_states(r, with_std=True, shape='auto' if timing else None)
                             for r in runs])
    SD = []
    if not runs:
        raise DataError('no runs to cut into windows')
    Ts = common_sample_time(runs)
    H = max(1, int(round(horizon_s / Ts)))
    L = int(round(lookback_s / Ts))
    n = L + H
    stride = n if stride_s is None else max(1, int(round(stride_s / Ts)))
    U, Y, FM, EM, S0, RI, ST = [], [], [], [], [], [], []
    lost_left = 0
    for ri, r in enumerate(runs):
        K = len(r.t)
        u = np.concatenate((np.zeros(KPRE), np.asarray(r.u, float)))
        lost = getattr(r, 'u_lost', None)
        for s in range(0, K - 1, stride):
            avail = min(n, K - 1 - s)
            if avail < max(1, int(np.ceil(min_fraction * n))) or avail <= L:
                break
            if lost is not None and lost[max(0, s - LOST_GUARD):s + avail].any():
                lost_left += 1          # a command it needs is not in the recording: not guessed
                continue
            y = np.full((n + 1, 2), np.nan)
            y[:avail + 1, 0] = r.x[s:s + avail + 1]
            y[:avail + 1, 1] = r.theta[s:s + avail + 1]
            fm = np.zeros(n + 1, bool)
            em = np.zeros(n + 1, bool)
            fm[:min(L, avail) + 1 if L > 0 else avail + 1] = True
            if L > 0:
                em[L + 1:avail + 1] = True
            else:
                em[:avail + 1] = True
            if smoothed:
                fm[0] = em[0] = False
            uw = np.zeros(KPRE + n)
            seg = u[s:s + KPRE + avail]
            uw[:len(seg)] = seg
            U.append(uw)
            Y.append(y)
            FM.append(fm)
            EM.append(em)
            if smoothed:
                S0.append(states[ri][s])
                SD.append(stds[ri][s])
            else:
                S0.append([y[0, 0], _velocity_guess(y[:avail + 1, 0], Ts), y[0, 1],
                           _velocity_guess(y[:avail + 1, 1], Ts)])
            RI.append(ri)
            ST.append(s)
    if not U:
        raise DataError(f'runs are too short for {horizon_s} s windows '
                        f'(longest: {max(len(r.t) for r in runs)} samples at Ts = {Ts:.6g} s, after the '
                        f'angle cut if one was made' + (f'; {lost_left} windows left out for lost commands'
                                                        if lost_left else '') + ')')
    return Windows(np.array(U), np.array(Y), np.array(FM), np.array(EM), np.array(S0, float),
                   np.array(RI), np.array(ST), Ts, L, [r.name for r in runs], smoothed,
                   np.array(SD, float) if smoothed else None)


def measured_initial_states(W):
    """Initial states as naive practice takes them: positions measured, velocities by backward
    difference of the quantised positions (what the firmware logs). For the nuisance-free ablation.
    Windows cut with smoothed states keep them."""
    s0 = W.s0.copy()
    if W.smoothed:
        return s0
    # backward difference needs the sample before the window; use the first forward difference
    s0[:, 1] = (W.y[:, 1, 0] - W.y[:, 0, 0]) / W.Ts
    s0[:, 3] = (W.y[:, 1, 1] - W.y[:, 0, 1]) / W.Ts
    return s0


def backlash(x, gap, y0, side=0.0):
    """Play operator on predicted cart positions x (N, n+1), the pulley reading starting at y0 (N,).

    ``side`` (N,): where the cart sits in the play at the start, -1..1 (+1: at the +x edge, as
    after moving toward +x). The window's origin is the smoothed *reading*; a cart that has been
    moving drags the pulley from one edge of the play, half a gap ahead of the reading. Starting
    it in the middle (side 0) would make every moving window's reading stall for half a gap at
    its start, a cost the gap does not have, and the gap came out about half its size."""
    half = 0.5 * np.asarray(gap, float)
    x = x + (np.asarray(side, float) * half)[..., None]
    out = np.empty_like(x)
    last = np.clip(np.asarray(y0, float), x[:, 0] - half, x[:, 0] + half)
    for i in range(x.shape[1]):
        last = np.clip(last, x[:, i] - half, x[:, i] + half)
        out[:, i] = last
    return out


SIDE_SAMPLES = 7
"""Samples after the origin that place the cart in the play (0.07 s at 10 ms: the forward half of
the smoother's span, data the origin is already read from)."""
SIDES = (-1.0, -0.5, 0.0, 0.5, 1.0)


def backlash_side(x, gap, y, rate_sign):
    """Where the cart sits in the play at each window's origin, -1..1 (see :func:`backlash`): the
    side of :data:`SIDES` whose play reading follows the first :data:`SIDE_SAMPLES` measured
    readings ``y`` (N, n+1) best, the origin's rate sign on ties. The rate sign alone is wrong
    where the reading stalls in the play: there the smoothed rate is near zero while the cart is
    crossing the gap, and starting it at the far edge made every stall too long, so the gap came
    out small (10 PyBullet and hybrid-engine recordings: all but one under, median -16 %)."""
    k = min(SIDE_SAMPLES + 1, x.shape[1])
    xs, ys = x[:, :k], np.nan_to_num(y[:, :k], nan=0.0)
    ok = ~np.isnan(y[:, :k])
    rate_sign = np.asarray(rate_sign, float)
    best = rate_sign.copy()
    best_e = np.sum(np.where(ok, backlash(xs, gap, y[:, 0], rate_sign) - ys, 0.0) ** 2, axis=1)
    for s in SIDES:
        e = np.sum(np.where(ok, backlash(xs, gap, y[:, 0], np.full(len(x), s)) - ys, 0.0) ** 2, axis=1)
        better = e < best_e * (1.0 - 1e-9) - 1e-18
        best = np.where(better, s, best)
        best_e = np.where(better, e, best_e)
    return best


OUTPUT_PARAMS = ('belt_backlash.gap', 'pole_angle_offset.offset')
"""Parameters of output effects: applied to the simulated states here, not inside the kernel."""


class Predictor:
    """Simulates windows of one model with per-window parameter overrides; counts simulations.

    ``names``: parameters varied (dotted model names, e.g. ``actuator.gain``,
    ``cart_coulomb.b_c``, ``belt_backlash.gap``); ``dt``: RK4 step of the estimator, s.
    """

    def __init__(self, model, names=(), dt=2.5e-3):
        self.model = load_model(model)
        self.names = tuple(names)
        self.dt = self._dt = dt
        self.n_sim = 0
        self.dyn_names = tuple(n for n in self.names if n not in OUTPUT_PARAMS)
        self.dyn_cols = [self.names.index(n) for n in self.dyn_names]
        self.gap_col = self.names.index('belt_backlash.gap') if 'belt_backlash.gap' in self.names else None
        self.offset_col = (self.names.index('pole_angle_offset.offset')
                           if 'pole_angle_offset.offset' in self.names else None)

    def for_ts(self, Ts):
        """Simulate at the runs' sample time ``Ts``, with the RK4 step nearest ``dt`` that divides
        it: a bag recorded through the bridge on the host clock has Ts = 9.9989 ms, say, which a
        2.5 ms step does not divide (compare and diagnose refused such bags)."""
        if abs(self.model.plant.sample_time - Ts) > 1e-9:
            self.model = self.model.with_params({'plant.sample_time': Ts})
        # From the model's Ts, not the runs': within 1e-9 s of each other the model keeps its own
        # (a lockstep bag's Ts = 10.0000000003 ms gave a step that did not divide 10 ms).
        Ts = self.model.plant.sample_time
        self.dt = Ts / max(1, round(Ts / self._dt))

    def _lag_force(self, W, idx, values):
        """Actuator-lag force at each window's start: the lag run over the KPRE commands before
        it (the window's state does not carry it, and a lag starting from zero force would look
        like a longer lag), each command through the model's input delay (to the nearest
        sample), dead band and asymmetry as the kernel applies them. None without an actuator lag."""
        def value(eid, name, default=0.0):
            full = f'{eid}.{name}'
            if full in self.names:
                return values[:, self.names.index(full)]
            return np.full(values.shape[0], self.model.effect(eid)[name] if self.model.has(eid) else default)
        if not (self.model.has('actuator_lag') or 'actuator_lag.tau' in self.names):
            return None
        tau = value('actuator_lag', 'tau')
        gain = (values[:, self.names.index('actuator.gain')] if 'actuator.gain' in self.names
                else np.full(values.shape[0], self.model.actuator.gain))
        width = value('pwm_deadband', 'width')
        asym = value('actuator_asymmetry', 'asym')
        shift = np.rint(value('input_delay', 'delay') / W.Ts).astype(int)
        sat = self.model.actuator.saturation
        a = np.exp(-W.Ts / np.maximum(tau, 1e-9))
        f = np.zeros(len(idx))
        for k in range(KPRE):
            j = k - shift                  # the command in force at this earlier sample
            cmd = np.where(j >= 0, W.u[idx, np.clip(j, 0, None)], 0.0)
            cmd = np.where(np.abs(cmd) <= width, 0.0, cmd - width * np.sign(cmd))
            cmd = np.clip(cmd, -sat, sat)
            f = a * f + (1.0 - a) * gain * cmd * (1.0 + asym * np.sign(cmd))
        return f

    def predict(self, W, s0, values, idx=None):
        """Predicted (x, theta) (M, n+1, 2) for windows ``idx`` (default all) from states s0 (M, 4)
        with parameter rows ``values`` (M, len(names)); also the true states (M, n+1, 4)."""
        self.for_ts(W.Ts)
        idx = np.arange(len(W)) if idx is None else np.asarray(idx)
        values = np.atleast_2d(np.asarray(values, float))
        M = s0.shape[0]
        if values.shape[0] != M:
            values = np.broadcast_to(values, (M, values.shape[1]))
        offset = None
        if self.offset_col is not None:
            offset = values[:, self.offset_col]
        elif self.model.has('pole_angle_offset'):
            offset = np.full(M, self.model.effect('pole_angle_offset')['offset'])
        if offset is not None:      # s0 is in the encoder's frame (as read); the plant turns in its own
            s0 = np.array(s0, float)
            s0[:, 2] -= offset
        X, _ = simulate_batch(self.model, s0, W.u[idx], names=self.dyn_names,
                              values=values[:, self.dyn_cols] if self.dyn_names else None,
                              dt=self.dt, k0=KPRE, fa0=self._lag_force(W, idx, values))
        self.n_sim += M
        if offset is not None:      # back to the encoder's frame: states and predictions as read
            X[:, :, 2] += offset[:, None]
        yhat = X[:, :, [0, 2]].copy()
        gap = None
        if self.gap_col is not None:
            gap = values[:, self.gap_col]
        elif self.model.has('belt_backlash'):
            gap = np.full(M, self.model.effect('belt_backlash')['gap'])
        if gap is not None:
            side = backlash_side(yhat[:, :, 0], gap, W.y[idx, :, 0], np.sign(s0[:, 1]))
            yhat[:, :, 0] = backlash(yhat[:, :, 0], gap, W.y[idx, 0, 0], side)
        return yhat, X
