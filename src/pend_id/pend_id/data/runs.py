"""Load identification runs: the thesis CSV files and rosbag2 recordings, into one `Run` type.

Conventions of a `Run` (SI inside the project, REP 103), whatever the source:

* ``t``: time, s, starting at 0, uniform steps ``Ts``;
* ``u``: actuator command, **% of PWM duty** (-100...100 %, sign = direction). Percent is the plant's
  input unit and it stays percent;
* ``x``: cart position, m, from the rail's left end;
* ``theta``: pole angle, rad, 0 upright, positive = pole top displaced toward +x, **unwrapped**
  (a swing through the bottom keeps counting past +-pi);
* ``setpoint``: cart set-point, m, or ``None``;
* ``plant``: ``'cartpole'``, or ``'arm'`` for the helicopter arm (seed 002), whose runs have
  ``u`` in **V**, ``theta`` = arm angle in rad (0 hanging, positive lifted), ``x = None`` and a
  ``setpoint`` in rad.

Sources:

* thesis CSV (``data/tcc_identification/``): columns ``t_ms, pwm_pct, x_pct, theta_pct`` and an
  optional ``x_setpoint_pct``; percent converted with :mod:`pend_plant.units` (nowhere else). A
  recording made elsewhere (another simulator, another logger) may give each quantity in SI or
  another unit instead, the unit named by the column's suffix (:data:`CSV_QUANTITIES`): time
  ``t_ms`` or ``t_s``, cart ``x_pct`` or ``x_m``, angle ``theta_pct``, ``theta_rad`` or ``theta_deg``,
  set-point ``x_setpoint_pct`` or ``x_setpoint_m``; the command is ``pwm_pct`` in every case (the
  plant's input unit: the actuator gain is N per %);
* arm CSV: columns ``t_ms, voltage_v, theta_deg`` and an optional ``theta_setpoint_deg``, one run
  per file, any uniform sample time; degrees converted with :mod:`pend_plant.units`;
* rosbag2 (a bag directory with ``metadata.yaml``, MCAP or sqlite3 storage, or a single ``.mcap`` /
  ``.db3`` file), topics ``joint_states`` (``sensor_msgs/JointState``, joints ``cart`` [m] and ``pole``
  [rad]), ``pwm_cmd`` (``std_msgs/Float64``, %) and optionally ``setpoint`` (``std_msgs/Float64``, m),
  ``pwm_applied`` (``std_msgs/Float64``, %, what the plant applied) and ``pwm_applied_stamped``
  (``sensor_msgs/JointState``, effort %, stamped with the state the command acted from: paired by
  stamp, it takes precedence).
  The run is sampled at the joint_states header stamps (receive stamps if the header is zero),
  put onto a fitted uniform grid: stamps may jitter by up to ``JITTER_TOL`` (25 %) of Ts, the
  plant's clock may drift from the host's (the fitted Ts absorbs it), up to ``MAX_FILL`` (2) lost
  samples in a row are filled by linear interpolation and a longer gap splits the run into
  segments ``name#1``, ``name#2``, ... (see :func:`_grid`);
  pwm_cmd and setpoint are resampled by zero-order hold: ``u[k]`` is the latest command received
  before state ``k + 1`` arrived, i.e. the command in force over the interval [t_k, t_k+1). A command
  published in reply to state ``k`` is thus ``u[k]``, the convention of the thesis CSV files
  (the firmware logs the command it computed from that row's measurement). States received before
  any command get the first command. An arm bag (``voltage_cmd`` instead of ``pwm_cmd``, joint
  ``arm``) loads the same way, with ``voltage_applied`` in the role of ``pwm_applied``.

Every problem raises :class:`DataError` naming the file and what is wrong.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pend_plant.units import (angle_pct_to_rad, cart_pct_to_m, deg_to_rad, ms_to_s, unchanged, unwrap_angle_pct,
                              unwrap_angle_rad, volts)

from .glitches import repair_run, split_at_jumps

CSV_QUANTITIES = (
    # (Run field, what it is, required, {column: its values -> the Run's unit})
    ('t', 'the time', True, {'t_ms': ms_to_s, 't_s': unchanged}),
    ('u', 'the command', True, {'pwm_pct': unchanged}),
    ('x', 'the cart position', True, {'x_pct': cart_pct_to_m, 'x_m': unchanged}),
    ('theta', 'the pole angle', True, {'theta_pct': lambda v: angle_pct_to_rad(unwrap_angle_pct(v)),
                                       'theta_rad': unwrap_angle_rad,
                                       'theta_deg': lambda v: unwrap_angle_rad(deg_to_rad(v))}),
    ('setpoint', 'the cart set-point', False, {'x_setpoint_pct': cart_pct_to_m, 'x_setpoint_m': unchanged}),
)
"""The cart-pole CSV's quantities (the thesis format's columns first in each) and the columns that may hold each (one per quantity), with the
conversion of each (:mod:`pend_plant.units`). x is from the rail's left end, theta 0 upright and
positive with the pole's top toward +x, in every unit."""

ARM_CSV_COLUMNS = ('t_ms', 'voltage_v', 'theta_deg')
"""Required columns of a helicopter-arm CSV run (optional: ``theta_setpoint_deg``)."""

MIN_SAMPLES = 10
"""Fewest samples a run must have to be loaded."""

THESIS_ANGLE_LIMIT_PCT = 100.0 * math.acos(1.0 / 1.2) / math.pi
"""The thesis' cut: acos(1/1.2) in % of 180 degrees = 18.64 % (33.6 deg), `Modelo_CaixaPreta.m`."""

BAG_SUFFIXES = ('.mcap', '.db3')
TIME_TOL = 0.05
"""Allowed deviation of a time step from the nominal ``Ts``, as a fraction of ``Ts``."""


class DataError(ValueError):
    """A data file that cannot be used: the message names the file and what is wrong."""


@dataclass
class Run:
    """One identification run (see the module docstring for units and conventions)."""

    name: str
    t: np.ndarray
    u: np.ndarray
    x: np.ndarray
    theta: np.ndarray
    setpoint: np.ndarray | None
    Ts: float
    source: str
    plant: str = 'cartpole'
    loading: str = ''
    """What loading repaired or mapped, in words ('' when nothing): stamps put onto a fitted grid,
    lost samples filled, gaps split at, duplicated rows dropped, topics or joints found by name."""
    sensor_jumps: tuple = ()
    """The jumps of its sensor reading in one sample that loading found and did not split at
    (:mod:`pend_id.data.glitches`): one ``'t = 0.740 s (x +423.3 mm)'`` per jump."""
    u_lost: np.ndarray | None = None
    """Bool per sample, True where the command is not in the recording (a lost CSV line: held from
    the row before, so not what drove the plant); None when every command is recorded. Prediction
    windows that need such a command are left out (:func:`pend_id.diagnosis.prediction.make_windows`)."""

    def __len__(self):
        return len(self.t)

    def signal(self, name):
        """The signal ``'u'`` (%), ``'x'`` (m), ``'theta'`` (rad) or ``'setpoint'`` (m) as an array."""
        if name not in ('u', 'x', 'theta', 'setpoint'):
            raise KeyError(f'unknown signal {name!r}: use u, x, theta or setpoint')
        value = getattr(self, name)
        if value is None:
            raise KeyError(f'run {self.name} has no {name}')
        return value

    def head(self, n):
        """The first ``n`` samples of the run, as a new Run."""
        return self.segment(0, n, name=self.name, rebase=False)

    def segment(self, a, b, *, name=None, rebase=True):
        """Samples ``a`` to ``b`` as a new Run (named ``name[a:b]`` by default; its time from 0
        unless ``rebase`` is False)."""
        def cut(v):
            return None if v is None else v[a:b]
        t = self.t[a:b]
        return replace(self, name=f'{self.name}[{a}:{b}]' if name is None else name,
                       t=t - t[0] if rebase and len(t) else t, u=self.u[a:b], x=cut(self.x),
                       theta=self.theta[a:b], setpoint=cut(self.setpoint), u_lost=cut(self.u_lost))


def load_runs(path, *, kind=None, split_jumps=False, as_recorded=False) -> list[Run]:
    """Load the runs in ``path``: a CSV file, a folder of CSV files, a bag directory or a bag file.

    ``kind`` forces the format (``'csv'`` or ``'bag'``); by default it is guessed: a ``.csv`` file or a
    folder of them is CSV, a folder with ``metadata.yaml`` or a ``.mcap``/``.db3`` file is a bag, a folder
    of bags (sub-folders with ``metadata.yaml``) gives one run per bag. Runs come sorted by name.

    One- or two-sample glitches of the cart position or the angle are repaired; a jump of either (a
    step in one sample that no motion makes) is named in the run's ``loading`` note, and with
    ``split_jumps`` the run is split there into pieces ``name#1``, ``name#2``, ... (each with its own
    initial state). See :mod:`pend_id.data.glitches`. ``as_recorded``: none of that (the samples as
    the logger wrote them, put on the uniform grid): for reproducing what another tool did with the
    same files (``pend-id thesis``: the document's Matlab script saw every sample as written).
    """
    if as_recorded:
        return _load(path, kind)
    return [piece for run in _load(path, kind) for piece in _sensor_checked(run, split_jumps)]


def _sensor_checked(run, split_jumps):
    """The run with its sensor glitches repaired, its impossible commands clipped and, with
    ``split_jumps``, split at its sensor jumps (``Run.loading`` says what)."""
    run, clipped = _clip_commands(run)
    run, repaired = repair_run(run)
    pieces, split = split_at_jumps(run, MIN_SAMPLES, split=split_jumps)
    words = '; '.join(w for w in (clipped, repaired, split) if w)
    if not words:
        return pieces
    return [replace(p, loading='; '.join(w for w in (p.loading, words) if w)) for p in pieces]


PWM_LIMIT_PCT = 100.0
"""No drive applies a duty cycle beyond 100 %."""


def _clip_commands(run):
    """A cart-pole run whose command leaves +-``PWM_LIMIT_PCT`` (a corrupted line, or a controller's
    output logged before the drive limited it): clipped to the limit, and those samples marked
    ``u_lost`` (what drove the plant is not known there: the prediction windows that need them are
    left out). The run and the words for its note ('' when every command is within the limit)."""
    if run.plant != 'cartpole':
        return run, ''
    over = np.abs(run.u) > PWM_LIMIT_PCT
    if not over.any():
        return run, ''
    top = float(run.u[over][np.argmax(np.abs(run.u[over]))])
    lost = over if run.u_lost is None else (run.u_lost | over)
    return (replace(run, u=np.clip(run.u, -PWM_LIMIT_PCT, PWM_LIMIT_PCT), u_lost=lost),
            f'{run.name}: {int(over.sum())} command(s) outside +-{PWM_LIMIT_PCT:g} % of PWM duty (largest {top:+.6g} %, '
            f'first at t = {run.t[np.argmax(over)]:.3f} s): no drive applies that: clipped, and the windows that need them left out')


def _load(path, kind):
    path = Path(path)
    if not path.exists():
        raise DataError(f'{path}: no such file or directory')
    if kind not in (None, 'csv', 'bag'):
        raise ValueError(f"kind must be None, 'csv' or 'bag', not {kind!r}")
    if path.is_file():
        if kind == 'csv' or (kind is None and path.suffix.lower() == '.csv'):
            return _load_csv(path)
        if kind == 'bag' or path.suffix.lower() in BAG_SUFFIXES:
            return _load_bag(path)
        raise DataError(f'{path}: unknown file type (expected .csv, .mcap or .db3)')
    if (path / 'metadata.yaml').exists() and kind != 'csv':
        return _load_bag(path)
    runs = []
    if kind in (None, 'csv'):
        runs += [run for p in sorted(path.glob('*.csv')) for run in _load_csv(p)]
    if kind in (None, 'bag') and not runs:
        bags = sorted(p for p in path.iterdir() if (p.is_dir() and (p / 'metadata.yaml').exists())
                      or (p.is_file() and p.suffix.lower() in BAG_SUFFIXES))
        runs += [run for p in bags for run in _load_bag(p)]
    if not runs:
        raise DataError(f'{path}: no CSV files or rosbag2 bags in this folder')
    return runs


SAMPLE_TIME_TOL = 1e-3
"""Largest relative difference between the sample times of runs analysed together. Each live
recording's Ts is fitted to its own stamps (a few ppm apart from bag to bag, or from file to file
of one logger); 1000 ppm over a 0.45 s prediction window is 0.05 of a sample."""


def common_sample_time(runs):
    """The sample time ``runs`` share, s (the first run's); runs further apart than
    ``SAMPLE_TIME_TOL`` are a :class:`DataError` naming them."""
    if not runs:
        raise DataError('no runs')
    Ts = float(runs[0].Ts)
    for r in runs:
        if abs(r.Ts - Ts) > SAMPLE_TIME_TOL * Ts:
            raise DataError(f'runs have different sample times: {runs[0].name} {Ts:.6g} s, {r.name} '
                            f'{r.Ts:.6g} s ({abs(r.Ts / Ts - 1) * 1e6:.0f} ppm apart, at most '
                            f'{SAMPLE_TIME_TOL * 1e6:.0f} ppm): analyse them separately or resample one')
    return Ts


def loading_notes(runs):
    """One line per recording whose loading repaired or mapped something (``Run.loading``), for a
    tool to print."""
    seen = {}
    for run in runs:
        parts = seen.setdefault(run.source, [])
        parts += [w for w in run.loading.split('; ') if w and w not in parts]
    return [f'{source}: {"; ".join(parts)}' for source, parts in seen.items() if parts]


def select(runs, angle_limit_pct=THESIS_ANGLE_LIMIT_PCT, *, min_samples=MIN_SAMPLES):
    """The thesis' data selection: cut each run before its first sample with |theta| > the limit.

    ``angle_limit_pct`` is in % of 180 degrees (the thesis' unit; 18.64 % = 33.6 deg). Runs left with
    fewer than ``min_samples`` samples are dropped. Returns new Run objects.

    The cut is for balancing runs (the pole falls, the run is over). A run that *starts* with the
    pole below the horizontal (|theta| > 90 deg: a free swing of the hanging pole, the experiment
    that shows the pivot's friction and drag large, or a swing-up) is kept whole.
    """
    limit_rad = float(angle_pct_to_rad(angle_limit_pct))
    out = []
    for run in runs:
        swing = run.plant == 'cartpole' and len(run) and abs(run.theta[0]) > np.pi / 2
        if run.plant != 'cartpole' or swing:      # the cut is the cart-pole thesis' balancing runs' own
            if len(run) >= min_samples:
                out.append(run)
            continue
        over = np.flatnonzero(np.abs(run.theta) > limit_rad)
        n = int(over[0]) if over.size else len(run)
        if n >= min_samples:
            out.append(run.head(n))
    return out


def cut_notes(before, after, angle_limit_pct=THESIS_ANGLE_LIMIT_PCT):
    """What :func:`select` did to ``before`` (the runs given) to leave ``after``: one line per run it
    dropped, with its largest |theta| (a data set of which the cut drops most runs early may hold
    its angle in another unit than its column says), or [] when it dropped none."""
    kept = {r.name for r in after}
    limit_deg = float(angle_pct_to_rad(angle_limit_pct)) * 180 / np.pi
    notes = []
    for r in before:
        if r.name not in kept:
            top = float(np.max(np.abs(r.theta))) * 180 / np.pi if len(r) else 0.0
            notes.append(f'{r.name}: dropped by the angle cut (|theta| > {limit_deg:.1f} deg within the first '
                         f'{MIN_SAMPLES} samples; its largest |theta| {top:.3g} deg'
                         + (': more than a turn, is the angle in the unit its column says?)' if top > 360 else ')'))
    return notes


# ---------------------------------------------------------------------------------------------- CSV

def _load_csv(path):
    with open(path, newline='', encoding='utf-8-sig', errors='replace') as f:
        text = f.read()
    first = next((ln for ln in text.splitlines() if ln.strip()), '')
    # A spreadsheet in a locale whose decimal mark is the comma (pt-BR, de, fr) saves its CSV with
    # ';' between the fields and ',' in the numbers; a tab-separated export has tabs: the header's
    # own separator says which, and a field's decimal comma is then read as the point.
    sep = ';' if ';' in first and ',' not in first else '\t' if '\t' in first and ',' not in first else ','
    rows = [r for r in csv.reader(text.splitlines(), delimiter=sep) if any(c.strip() for c in r)]
    if sep != ',':
        rows = [[c.replace(',', '.') for c in r] for r in rows]
    if not rows:
        raise DataError(f'{path}: empty file')
    header = [h.strip() for h in rows[0]]
    if 'voltage_v' in header and 'pwm_pct' not in header:
        return _load_arm_csv(path, header, rows)
    chosen, missing = {}, []
    for field, what, required, columns in CSV_QUANTITIES:
        given = [c for c in columns if c in header]
        if len(given) > 1:
            raise DataError(f'{path}: {what} is given twice ({" and ".join(given)}): keep one column '
                            f'(header is {",".join(header)})')
        if given:
            chosen[field] = given[0]
        elif required:
            missing.append(f'{what} ({" or ".join(columns)})')
    if missing:
        raise DataError(f'{path}: missing column(s): {"; ".join(missing)} (header is {",".join(header)})')
    cols = _columns(path, header, rows, list(chosen.values()))
    si = {field: columns[chosen[field]](cols[chosen[field]])
          for field, _, _, columns in CSV_QUANTITIES if field in chosen}
    return _csv_runs(path, si['t'], u=si['u'], x=si['x'], theta=si['theta'], setpoint=si.get('setpoint'))


def write_csv(run, path):
    """Write a cart-pole ``run`` as a thesis-format CSV file (``t_ms, pwm_pct, x_pct, theta_pct`` and
    ``x_setpoint_pct`` when it has a set-point; percent through :mod:`pend_plant.units`), the
    format :func:`load_runs` reads back. Returns ``path``."""
    from pend_plant.units import angle_rad_to_pct, cart_m_to_pct
    path = Path(path)
    cols = [np.rint(1000 * np.asarray(run.t)).astype(int), run.u, cart_m_to_pct(run.x), angle_rad_to_pct(run.theta)]
    header = ['t_ms', 'pwm_pct', 'x_pct', 'theta_pct']
    if run.setpoint is not None:
        cols.append(cart_m_to_pct(run.setpoint))
        header.append('x_setpoint_pct')
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in zip(*cols):
            w.writerow([int(row[0])] + [float(v) for v in row[1:]])
    return path


def _load_arm_csv(path, header, rows):
    """A helicopter-arm run: ``t_ms, voltage_v, theta_deg[, theta_setpoint_deg]``."""
    missing = [c for c in ARM_CSV_COLUMNS if c not in header]
    if missing:
        raise DataError(f'{path}: missing column(s) {", ".join(missing)} of an arm run '
                        f'(header is {",".join(header)})')
    names = list(ARM_CSV_COLUMNS) + (['theta_setpoint_deg'] if 'theta_setpoint_deg' in header else [])
    cols = _columns(path, header, rows, names)
    sp = deg_to_rad(cols['theta_setpoint_deg']) if 'theta_setpoint_deg' in cols else None
    return _csv_runs(path, ms_to_s(cols['t_ms']), u=volts(cols['voltage_v']), x=None,
                     theta=deg_to_rad(cols['theta_deg']), setpoint=sp, plant='arm')


def _csv_runs(path, t, *, u, x, theta, setpoint, plant='cartpole'):
    """The runs of one CSV file, its columns already in SI.

    A log whose every step is within ``TIME_TOL`` of the median is one run at its own times. A
    logger's real timing (a firmware's ``millis()`` stepping 9-11 ms, lines lost on the serial
    link, a clock that drifts from the nominal period) is put onto a fitted uniform grid by the
    rule the bags follow (:func:`_grid`): positions are interpolated across up to ``MAX_FILL`` lost
    samples, the command and set-point held from the row before, a longer gap splits the file into
    runs ``name#1``, ``name#2``, ... A row repeated verbatim (time and every value) is a logger's
    duplicate and is dropped. What was repaired is the runs' ``loading`` note."""
    _check_samples(path, t)
    t, wrapped = _unwrap_counter(t)
    signals = {'u': u, 'x': x, 'theta': theta, 'setpoint': setpoint}
    given = {k: v for k, v in signals.items() if v is not None}
    dup = np.r_[False, (np.diff(t) == 0) & np.all([np.diff(v) == 0 for v in given.values()], axis=0)]
    notes = ([wrapped] if wrapped else []) + ([f'{int(dup.sum())} duplicated row(s) dropped'] if dup.any() else [])
    t = t[~dup]
    given = {k: v[~dup] for k, v in given.items()}
    dt = np.diff(t)
    Ts = float(np.median(dt)) if dt.size else 0.0
    if Ts > 0 and np.all(np.abs(dt - Ts) <= TIME_TOL * Ts):
        signals.update(given)
        return [Run(name=path.stem, t=t - t[0], Ts=Ts, source=str(path), plant=plant,
                    loading='; '.join(notes), **signals)]
    slots, grid_s, Ts = _grid(path, t)
    n = int(slots[-1]) + 1
    idx = np.arange(n)
    held = np.searchsorted(slots, idx, side='right') - 1        # the row in force at each slot
    full = {k: (np.interp(idx, slots, v) if k in ('x', 'theta') else v[held]) for k, v in given.items()}
    lost = np.ones(n, bool)
    lost[slots] = False
    bounds = _segments(slots)
    notes.insert(0, _timing_note(t, slots, grid_s, Ts, bounds))
    return _split(path, path.stem, bounds, Ts, {**signals, **full, 'u_lost': lost if lost.any() else None},
                  plant, '; '.join(notes))


COUNTER_WRAPS_S = ((2 ** 16 * 1e-3, '16-bit millisecond'), (2 ** 16 * 1e-6, '16-bit microsecond'),
                   (2 ** 32 * 1e-6, '32-bit microsecond'), (2 ** 32 * 1e-3, '32-bit millisecond'))
"""Where a logger's time counter wraps (s): an Arduino's ``millis()`` or ``micros()`` stored in 16
or 32 bits."""


def _unwrap_counter(t):
    """The time of a log whose counter wrapped (every backward step one period short of a wrap of
    :data:`COUNTER_WRAPS_S`), unwrapped, and the words for its note ('' when it did not wrap)."""
    dt = np.diff(t)
    back = dt < 0
    if not back.any() or not (dt > 0).any():
        return t, ''
    Ts = float(np.median(dt[dt > 0]))
    for wrap, what in COUNTER_WRAPS_S:
        if wrap > 2 * Ts and np.all(np.abs(dt[back] + wrap - Ts) <= 0.5 * Ts):
            return (t + wrap * np.r_[0, np.cumsum(back)],
                    f'the time counter wrapped {int(back.sum())} time(s) at {wrap * 1e3:g} ms (a {what} counter): unwrapped')
    return t, ''


def _columns(path, header, rows, names):
    """The named columns as float arrays; a cell that is not a number or is empty is an error."""
    cols = {n: np.empty(len(rows) - 1) for n in names}
    for i, row in enumerate(rows[1:]):
        for n in names:
            j = header.index(n)
            cell = row[j].strip() if j < len(row) else ''
            try:
                cols[n][i] = float(cell) if cell else math.nan
            except ValueError:
                raise DataError(f'{path}: column {n}, data row {i + 1} (line {i + 2}): '
                                f'not a number: {cell!r}') from None
    for n in names:
        bad = np.flatnonzero(~np.isfinite(cols[n]))
        if bad.size:
            raise DataError(f'{path}: NaN/empty value in column {n} at data row {bad[0] + 1} '
                            f'(line {bad[0] + 2}; {bad.size} such rows)')
    return cols


def _check_samples(path, t):
    if len(t) < MIN_SAMPLES:
        raise DataError(f'{path}: too few samples: {len(t)}, at least {MIN_SAMPLES} needed')


# ---------------------------------------------------------------------------------------------- bags

JITTER_TOL = 0.25
"""Largest deviation of a bag's sample stamp from its fitted uniform grid, as a fraction of Ts."""

WANDER_S = 1.0
"""Span, s, of the moving mean that separates a slow wander of the stamps from per-sample jitter."""

WANDER_TOL = 0.5
"""Largest slow wander of the stamps from the fitted grid, as a fraction of Ts (see :func:`_grid`)."""

MAX_FILL = 2
"""Most consecutive lost samples (seq gaps) a bag's run is filled across, by linear interpolation
of the positions; a longer gap splits the run."""


def _grid(path, t):
    """Sample times of a live recording onto a uniform grid: (slot of each sample, fitted time of
    every slot s, fitted Ts s).

    Each step is a whole number of periods (``round(dt / Ts)``, Ts the median step; a step that
    rounds to 0 periods is an error), so lost samples leave empty slots. A straight line fitted to
    time against slot gives Ts and absorbs a clock that drifts from the host's. The residual's
    moving mean over ``WANDER_S`` is the stamps' slow wander: a plant's firmware samples at its own
    uniform period, and the bridge maps its time onto the host clock with an offset that slews (up
    to 2 ms/s while it settles, :class:`pend_bridge.kinematics.FirmwareClock`), which bends the
    stamps of a real-time recording by a few ms in its first second (such bags were refused). The
    wander must stay within ``WANDER_TOL * Ts``, and every stamp within ``JITTER_TOL * Ts`` of it."""
    dt = np.diff(t)
    Ts = float(np.median(dt))
    if not Ts > 0:
        raise DataError(f'{path}: time does not increase (median step {Ts} s)')
    steps = np.rint(dt / Ts).astype(np.int64)
    if (steps < 1).any():
        k = int(np.flatnonzero(steps < 1)[0])
        again = (': the time starts again near its first value, two recordings in one file? Give each its own file'
                 if dt[k] < 0 and abs(t[k + 1] - t[0]) <= 10 * Ts else '')
        raise DataError(f'{path}: non-uniform time: step {dt[k]:.6g} s between samples {k} and '
                        f'{k + 1} (t = {t[k]:.6g} s -> {t[k + 1]:.6g} s), expected Ts = {Ts:.6g} s{again}')
    slots = np.r_[0, np.cumsum(steps)]
    b, a = np.polyfit(slots, t, 1)
    resid = t - (a + b * slots)
    half = max(1, int(round(0.5 * WANDER_S / b)))
    c = np.r_[0.0, np.cumsum(resid)]
    i = np.arange(len(resid))
    lo, hi = np.maximum(i - half, 0), np.minimum(i + half + 1, len(resid))
    wander = (c[hi] - c[lo]) / (hi - lo)            # centred moving mean, truncated at the ends
    bad = np.flatnonzero(np.abs(wander) > WANDER_TOL * b)
    if bad.size:
        k = int(bad[0])
        raise DataError(f'{path}: non-uniform time: around sample {k} (t = {t[k]:.6g} s) the stamps '
                        f'wander {wander[k] * 1e3:+.3g} ms off the uniform grid of Ts = {b:.6g} s, '
                        f'averaged over {WANDER_S:g} s (more than {WANDER_TOL:.0%} of Ts)')
    bad = np.flatnonzero(np.abs(resid - wander) > JITTER_TOL * b)
    if bad.size:
        k = int(bad[0])
        raise DataError(f'{path}: non-uniform time: sample {k} (t = {t[k]:.6g} s) lies '
                        f'{(resid[k] - wander[k]) * 1e3:+.3g} ms off the uniform grid of Ts = {b:.6g} s '
                        f'(more than {JITTER_TOL:.0%} of Ts from the stamps\' slow wander; {bad.size} such samples)')
    return slots, a + b * np.arange(slots[-1] + 1), float(b)


def _topic(conns, name, path=''):
    """The connections of topic ``name``: ``/name`` itself, or else the one topic whose last name
    is ``name`` (a plant recorded under a namespace, ``/cartpole/joint_states``); two such topics
    (two plants in one bag) are an error naming them."""
    exact = [c for c in conns if c.topic.lstrip('/') == name]
    if exact:
        return exact
    spaced = [c for c in conns if c.topic.rsplit('/', 1)[-1] == name]
    if len({c.topic for c in spaced}) > 1:
        raise DataError(f'{path}: several topics named {name}: {", ".join(sorted({c.topic for c in spaced}))} '
                        f'(one plant per bag; or record without the others)')
    return spaced


JOINT_NAMES = {'cart': ('cart', 'slider', 'rail'), 'pole': ('pole', 'pendulum'), 'arm': ('arm',)}
"""What a joint may be called besides its own name, as a part of the name (case-insensitive):
``cart_joint``, ``slider_to_cart``, ``pendulum_joint`` (other simulators' cart-pole models)."""


def _joint_index(names, joint):
    """Index of ``joint`` in a JointState's ``names``: the name itself, or else the one name that
    contains one of its :data:`JOINT_NAMES` (None when no name or several do)."""
    if joint in names:
        return names.index(joint)
    hits = [i for i, n in enumerate(names) if any(w in n.lower() for w in JOINT_NAMES[joint])]
    return hits[0] if len(hits) == 1 else None


def _load_bag(path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except Exception as err:  # rosbags raises several unrelated types for unreadable bags
        raise DataError(f'{path}: cannot open as a rosbag2 bag: {err}') from None
    try:
        conns = reader.connections
        if not conns or sum(c.msgcount for c in conns) == 0:
            raise DataError(f'{path}: empty bag (no messages)')
        arm = bool(_topic(conns, 'voltage_cmd', path)) and not _topic(conns, 'pwm_cmd', path)
        cmd, applied_topic = ('voltage_cmd', 'voltage_applied') if arm else ('pwm_cmd', 'pwm_applied')
        joints = ('arm',) if arm else ('cart', 'pole')
        for topic in ('joint_states', cmd):
            if not _topic(conns, topic, path):
                have = ', '.join(sorted({c.topic for c in conns}))
                raise DataError(f'{path}: missing topic {topic} (bag has: {have})')
        states, pwm, sp, applied, stamped, found = [], [], [], [], [], {}
        wanted = (_topic(conns, 'joint_states', path) + _topic(conns, cmd, path) + _topic(conns, 'setpoint', path)
                  + _topic(conns, applied_topic, path) + _topic(conns, applied_topic + '_stamped', path))
        spaced = sorted({c.topic for c in wanted if c.topic.lstrip('/') != c.topic.rsplit('/', 1)[-1]})
        for conn, stamp, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            topic = conn.topic.rsplit('/', 1)[-1]
            if topic == 'joint_states':
                states.append(_joint_sample(path, msg, stamp, joints, found))
            elif topic == cmd:
                pwm.append((stamp, float(msg.data)))
            elif topic == applied_topic:
                applied.append((stamp, float(msg.data)))
            elif topic == applied_topic + '_stamped':
                stamped.append(_stamped_sample(msg))
            else:
                sp.append((stamp, float(msg.data)))
    finally:
        reader.close()
    if not states:
        raise DataError(f'{path}: topic joint_states has no messages')
    if not pwm:
        raise DataError(f'{path}: topic {cmd} has no messages')
    states.sort(key=lambda s: s[0])
    t_ns = np.array([s[0] for s in states], dtype=np.int64)
    recv_ns = np.array([s[3] for s in states], dtype=np.int64)
    x = np.array([s[1] for s in states])
    theta = np.unwrap(np.array([s[2] for s in states]))
    t = (t_ns - t_ns[0]) * 1e-9
    _check_samples(path, t)
    for name, arr in ((('arm position', theta),) if arm else
                      (('cart position', x), ('pole position', theta))):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise DataError(f'{path}: NaN in joint_states {name} at sample {bad[0]}')
    # Real timing (a bridge on a real plant): stamps jitter around a uniform grid, frames get lost,
    # the plant's clock drifts from the host's. The stamps are put onto a fitted grid (_grid);
    # up to MAX_FILL lost samples in a row are filled, a longer gap splits the run into segments,
    # each with its own initial conditions (a multi-experiment data set).
    slots, grid_s, Ts0 = _grid(path, t)
    n = int(slots[-1]) + 1
    lat = int(np.median(recv_ns - t_ns))
    recv_full = t_ns[0] + np.rint(grid_s * 1e9).astype(np.int64) + lat
    recv_full[slots] = recv_ns
    idx = np.arange(n)
    x, theta = np.interp(idx, slots, x), np.interp(idx, slots, theta)
    bounds = _segments(slots)
    # interval ends: the receipt of the next state (one period on at a segment's end); the last
    # state holds the last command
    Ts_ns = int(round(Ts0 * 1e9))
    ends = np.append(recv_full[1:], np.iinfo(np.int64).max)
    for _, stop in bounds[:-1]:
        ends[stop - 1] = recv_full[stop - 1] + Ts_ns
    u = _hold(path, cmd, pwm, ends)
    if applied:
        u = _applied(u, recv_full, applied)
    if stamped:
        # the grid's stamps, exact where a state was received: a stamped command pairs by stamp
        t_full = t_ns[0] + np.rint(grid_s * 1e9).astype(np.int64)
        t_full[slots] = t_ns
        u, paired = _by_stamp(u, t_full, stamped)
        # the states after the last one with its stamped command: what drove them is not in the
        # recording (it ended before their command's message came): left out, not guessed
        if paired.size:
            a, b = bounds[-1]
            bounds[-1] = (a, max(a + 1, min(b, int(paired.max()) + 1)))
    setpoint = _hold(path, 'setpoint', sp, ends) if sp else None
    name = path.stem if path.is_file() else path.name
    notes = [_timing_note(t, slots, grid_s, Ts0, bounds, quiet=True)]
    if spaced:
        notes.append(f'topics {", ".join(spaced)}')
    if found:
        notes.append('joints ' + ', '.join(f'{n!r} as {j}' for j, n in found.items()))
    return _split(path, name, bounds, Ts0, {'u': u, 'x': None if arm else x, 'theta': theta,
                                            'setpoint': setpoint}, 'arm' if arm else 'cartpole',
                  '; '.join(n for n in notes if n))


def _segments(slots):
    """(start, stop) slot ranges of a recording on its grid: up to ``MAX_FILL`` empty slots in a
    row are filled, a longer gap ends a segment (each segment its own initial conditions: a
    multi-experiment data set)."""
    n = int(slots[-1]) + 1
    long_gap = np.flatnonzero(np.diff(slots) - 1 > MAX_FILL)
    bounds = [(0, int(slots[long_gap[0]]) + 1 if len(long_gap) else n)]
    for j, g in enumerate(long_gap):
        start = int(slots[g + 1])
        stop = int(slots[long_gap[j + 1]]) + 1 if j + 1 < len(long_gap) else n
        bounds.append((start, stop))
    return bounds


def _timing_note(t, slots, grid_s, Ts, bounds, quiet=False):
    """What putting a recording onto its grid repaired, in words ('' when nothing; ``quiet``: the
    jitter and the fitted period left unsaid, as they are what a live recording always has)."""
    gaps = np.diff(slots) - 1
    lost = int(gaps[gaps <= MAX_FILL].sum())
    off = float(np.max(np.abs(t - grid_s[slots]))) if len(t) else 0.0
    words = [] if quiet else [f'put on a uniform grid of Ts = {Ts:.6g} s'
                              + (f' (stamps up to {off * 1e3:.2g} ms off it)' if off > 1e-6 else '')]
    if lost:
        words.append(f'{lost} lost sample(s) filled')
    if len(bounds) > 1:
        words.append(f'split at {len(bounds) - 1} gap(s) longer than {MAX_FILL} samples into '
                     f'{len(bounds)} segments')
    return ', '.join(words)


def _split(path, name, bounds, Ts, signals, plant, loading):
    """One Run per segment of the grid's ``bounds`` (a scrap under ``MIN_SAMPLES`` between two gaps
    is left out); positions across the short gaps are already filled in ``signals``."""
    runs = []
    split = len(bounds) > 1
    for k, (a, b) in enumerate(bounds):
        if b - a < MIN_SAMPLES and split:
            continue                     # a scrap between two gaps
        runs.append(Run(name=f'{name}#{k + 1}' if split else name, t=np.arange(b - a) * Ts,
                        **{k_: (None if v is None else v[a:b]) for k_, v in signals.items()},
                        Ts=Ts, source=str(path), plant=plant, loading=loading))
    if not runs:
        raise DataError(f'{path}: too few samples between the gaps of the recording '
                        f'({len(bounds) - 1} gaps, no stretch of {MIN_SAMPLES} uniform samples)')
    return runs


def _joint_sample(path, msg, recv_stamp, joints=('cart', 'pole'), found=None):
    """(stamp ns, cart position, angle, receive stamp ns); an arm's has no cart (NaN). ``found``
    (a dict) collects the joint names used where they are not the joints' own."""
    names = list(msg.name)
    idx = []
    for joint in joints:
        i = _joint_index(names, joint)
        if i is None:
            raise DataError(f'{path}: joint_states without joint {joint!r} (names {names}: none, or more '
                            f'than one, contains {" or ".join(JOINT_NAMES[joint])})')
        if found is not None and names[i] != joint:
            found[joint] = names[i]
        idx.append(i)
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    if stamp == 0:
        stamp = recv_stamp
    if joints == ('arm',):
        return (stamp, math.nan, float(msg.position[idx[0]]), recv_stamp)
    return (stamp, float(msg.position[idx[0]]), float(msg.position[idx[1]]), recv_stamp)


def _applied(u, recv_ns, applied):
    """What the plant reports it applied (``pwm_applied``: the simulator before each step, the
    firmware with each INFO frame) replaces the commands where it was received: the value received
    after state k and before state k+1 is the command in force over [t_k, t_k+1). A command that
    reached the plant late is then where it acted, not where the host sent it."""
    applied.sort(key=lambda s: s[0])
    st = np.array([s[0] for s in applied], dtype=np.int64)
    val = np.array([s[1] for s in applied])
    k = np.searchsorted(recv_ns, st, side='right') - 1
    ok = (k >= 0) & np.isfinite(val)
    out = u.copy()
    out[k[ok]] = val[ok]
    return out


def _stamped_sample(msg):
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return stamp, float(msg.effort[0]) if len(msg.effort) else math.nan


def _by_stamp(u, t_ns, stamped):
    """The stamped applied commands (``pwm_applied_stamped``: header stamp = the state the step
    starts from) replace ``u[k]`` where the stamp is exactly that of state k: paired by stamp, not
    by the order the topics arrived in. States without one keep what the other topics gave.
    Returns (u, indices of the paired states)."""
    st = np.array([s[0] for s in stamped], dtype=np.int64)
    val = np.array([s[1] for s in stamped])
    k = np.searchsorted(t_ns, st)
    ok = (k < len(t_ns)) & np.isfinite(val)
    ok[ok] &= t_ns[k[ok]] == st[ok]
    out = u.copy()
    out[k[ok]] = val[ok]
    return out, k[ok]


def _hold(path, topic, samples, ends_ns):
    """Zero-order hold: for each interval end, the latest (stamp, value) sample received strictly before."""
    samples.sort(key=lambda s: s[0])
    st = np.array([s[0] for s in samples], dtype=np.int64)
    val = np.array([s[1] for s in samples])
    bad = np.flatnonzero(~np.isfinite(val))
    if bad.size:
        raise DataError(f'{path}: NaN in {topic} at message {bad[0]}')
    idx = np.searchsorted(st, ends_ns, side='left') - 1
    # states received before the first command: hold the first command backwards
    return val[np.clip(idx, 0, None)]
