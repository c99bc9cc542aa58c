"""Glitches and jumps of a position sensor: found, repaired or split at, and said so.

A real logger now and then writes one or two samples that no motion can explain: a serial line's
corrupted digit that still parses as a number, an encoder count read while its register updated, a
row from another buffer. Such a sample pulls every prediction window around it: one cart reading
of 0 % in a 20 s balancing run with nothing hidden took the cart's prediction fit from 93.6 % to
88.6 % (0.05 s ahead; 0.2 s: 82.8 % to 77.3 %) and had ``diagnose`` advise a different pole inertia.

The test (:func:`find_glitches`), per signal (cart position, pole or arm angle; never the command or
the set-point, whose steps are real): a stretch of at most ``MAX_GLITCH`` samples is a glitch when
it lies off the straight line through the two samples on each side of it (within two samples of
either end of the run, through the four on its inner side: a logger's first or last row is often
the one written wrong) by more than
``MOTION_FACTOR`` times what those four samples move and scatter by themselves, and by more than the
signal's own noise floor (``NOISE_FACTOR`` robust standard deviations of its residual from a
five-sample median, where that residual is not zero, and ``QUANTUM_FACTOR`` encoder counts). So a
fast motion, a reversal, a hit on an end stop or a fall (which the four neighbours show) are never
glitches; a reading that jumps off and straight back while its neighbours agree is. Repaired by interpolating along that line, as a
lost sample is (:data:`pend_id.data.runs.MAX_FILL`); the loading note names each repair with its
time and size. The thesis' runs hold one, at an end: exp10's last angle reading (-7.2 deg after
5.1 deg), which ``pend-id thesis`` keeps as recorded (the document's script saw it).

A *jump* (:func:`find_jumps`) is a step between two samples that the steps around it do not show:
the reading moves by more than ``JUMP_FACTOR`` times the largest of the two steps on each side,
and by more than the noise floor, and stays there. No motion does that (the cart at 1.4 m/s moves
14 mm per 10 ms sample, not 423 mm); a sensor whose count was reset, or two recordings joined into
one file, do. Four of the thesis' 28 real runs hold one (exp14, 16, 17, 18: the cart 321-423 mm,
in two of them the angle 27-33 deg as well, all in one sample), all four among the runs the
consistency check finds the command does not explain. A jump is named in the loading note; on
request (``load_runs(..., split_jumps=True)``, the commands' ``--split-jumps``) the run is split
there into pieces with their own initial states, as at a gap in the recording. It is not split by
default: the thesis' own identification (which the ``arx`` and ``armax`` commands reproduce) used the runs
as they are.

Checked for false repairs and splits on every recording of the campaigns' three engines and on the
thesis' 28 real runs (``bench/glitch_scan.py``).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

MAX_GLITCH = 2
"""Longest stretch of consecutive samples taken for a glitch (a five-sample median removes two)."""

MOTION_FACTOR = 4.0
"""A glitch lies off the line through its four neighbours by more than this many times their own
largest step plus their scatter about that line."""

NOISE_FACTOR = 10.0
"""... and by more than this many robust standard deviations of the signal's residual from its
five-sample running median."""

QUANTUM_FACTOR = 10.0
"""... and by more than this many of the signal's smallest step (an encoder's count)."""

JUMP_FACTOR = 6.0
"""A jump moves the reading by more than this many times the largest step on either side of it (and
by more than the noise floor)."""


def _median5(v):
    n = len(v)
    stack = np.stack([v[i:n - 4 + i] for i in range(5)])
    return np.r_[v[:2], np.median(stack, axis=0), v[-2:]]


def _quantum(v):
    """The smallest step the signal takes often (an encoder's count; ~0 for a float signal)."""
    d = np.abs(np.diff(v))
    d = d[d > 1e-12 * max(1.0, float(np.max(np.abs(v))))]
    if d.size < 20:
        return 0.0
    return float(np.quantile(d, 0.02))


def noise_floor(v):
    """The size below which nothing is taken for a glitch (the signal's unit)."""
    dev = np.abs(v - _median5(v))
    moved = dev[dev > 1e-12 * max(1.0, float(np.max(np.abs(v))))]
    # a quantised reading stands still most of the time (its residual mostly zero): the residual's
    # typical size where it is not zero is its noise then
    scale = float(np.median(moved)) if moved.size >= 20 else 0.0
    return max(NOISE_FACTOR * 1.4826 * max(float(np.median(dev)), scale), QUANTUM_FACTOR * _quantum(v))


def _off_line(v, width):
    """For each stretch of ``width`` samples starting at k (k = 2 .. n - 2 - width): its smallest
    distance off the line through the two samples on each side (signed at the largest), and the
    threshold of the test (see the module docstring)."""
    n = len(v)
    k = np.arange(2, n - 1 - width)
    X = np.array([-2.0, -1.0, width, width + 1.0])[:, None]
    nb = v[k + X.astype(int)]
    xm = X.mean()
    slope = ((X - xm) * (nb - nb.mean(0))).sum(0) / ((X - xm) ** 2).sum()
    icpt = nb.mean(0) - slope * xm
    scatter = np.max(np.abs(nb - (icpt + slope * X)), 0)
    step = np.maximum(np.abs(nb[1] - nb[0]), np.abs(nb[3] - nb[2]))
    off = np.stack([v[k + j] - (icpt + slope * j) for j in range(width)])
    least = np.min(np.abs(off), 0)
    signed = off[np.argmax(np.abs(off), 0), np.arange(len(k))]
    return k, least, signed, MOTION_FACTOR * (step + scatter)


def neighbours(a, b, n):
    """The four samples a stretch ``a..b`` of ``n`` samples is judged against and repaired from: two
    on each side, or, within two samples of either end of the recording, the four beyond it on
    its inner side (a logger's first or last row is the one most often wrong: written before the
    encoders were read, or as the run was stopped)."""
    if a < 2:
        return np.arange(b + 1, b + 5)
    if b > n - 3:
        return np.arange(a - 4, a)
    return np.array([a - 2, a - 1, b + 1, b + 2])


def _edge_off_line(v, width):
    """:func:`_off_line` for the stretches of ``width`` samples within two samples of either end,
    judged against the line through the four samples beyond them (:func:`neighbours`)."""
    n = len(v)
    starts = sorted({0, 1, n - 1 - width, n - width})
    out = []
    for a in starts:
        b = a + width - 1
        idx = neighbours(a, b, n)
        nb = v[idx]
        slope, icpt = np.polyfit(idx, nb, 1)
        scatter = float(np.max(np.abs(nb - (icpt + slope * idx))))
        step = float(np.max(np.abs(np.diff(nb))))
        off = v[a:b + 1] - (icpt + slope * np.arange(a, b + 1))
        out.append((a, float(np.min(np.abs(off))), float(off[np.argmax(np.abs(off))]),
                    MOTION_FACTOR * (step + scatter)))
    return out


def find_glitches(v):
    """Glitches of the samples ``v`` (1-D): a list of (first index, last index, size), size being
    the largest distance off the line through its neighbours (:func:`neighbours`; signed, the
    signal's unit). See the module docstring for the test."""
    v = np.asarray(v, float)
    if len(v) < 2 * MAX_GLITCH + 5:
        return []
    floor = noise_floor(v)
    out, taken = [], np.zeros(len(v), bool)
    # inside, the narrowest stretch first (a two-sample glitch pulls a one-sample stretch's line
    # off, so that one is not taken for it); at the ends the widest first (the one-sided line of
    # the second sample does not see the first)
    hits = []           # (width, first index, size), in the order they are taken
    for width in range(1, MAX_GLITCH + 1):
        k, least, signed, motion = _off_line(v, width)
        hits += [(width, int(k[j]), float(signed[j])) for j in np.flatnonzero(least > np.maximum(motion, floor))]
    for width in range(MAX_GLITCH, 0, -1):
        hits += [(width, a, size) for a, least, size, motion in _edge_off_line(v, width) if least > max(motion, floor)]
    for width, a, size in hits:
        b = a + width - 1
        if not taken[max(0, a - 2):b + 3].any():       # not beside a glitch found already
            taken[a:b + 1] = True
            out.append((a, b, size))
    return sorted(out)


def repair(v, glitches):
    """``v`` with each glitch replaced by the line through its neighbours (:func:`neighbours`)."""
    v = np.array(v, float)
    for a, b, _ in glitches:
        idx = neighbours(a, b, len(v))
        v[a:b + 1] = np.polyval(np.polyfit(idx, v[idx], 1), np.arange(a, b + 1))
    return v


def jump_test(v):
    """The steps of ``v`` (1-D, at least 7 samples) the jump test judges: (k, the steps
    ``diff(v)``, the threshold of step k -> k + 1 for each k = 2 .. n - 4). A step beyond its
    threshold is a jump (:func:`find_jumps`)."""
    d = np.diff(v)
    k = np.arange(2, len(d) - 2)
    around = np.max(np.abs(np.stack([d[k - 2], d[k - 1], d[k + 1], d[k + 2]])), axis=0)
    return k, d, np.maximum(JUMP_FACTOR * around, noise_floor(v))


def find_jumps(v):
    """Jumps of ``v``: a list of (index of the first sample after the jump, its size: the step less
    the mean of the steps on either side, signed). See the module docstring for the test."""
    v = np.asarray(v, float)
    if len(v) < 7:
        return []
    k, d, threshold = jump_test(v)
    hit = np.abs(d[k]) > threshold
    # its size: the step less the motion the steps on either side show
    return [(int(j) + 1, float(d[j] - 0.5 * (d[j - 1] + d[j + 1]))) for j in k[hit]]


SIGNALS = (('x', 'x', 1e3, 'mm'), ('theta', 'theta', 180.0 / np.pi, 'deg'))
"""(Run field, name in the note, factor from SI, unit in the note) of the signals checked."""


def repair_run(run):
    """``run`` (a :class:`pend_id.data.runs.Run`) with the glitches of its cart position and angle
    repaired, and the words for its loading note ('' when there were none)."""
    changed, words = {}, []
    for field, name, factor, unit in SIGNALS:
        v = getattr(run, field)
        if v is None:
            continue
        found = find_glitches(v)
        if found:
            changed[field] = repair(v, found)
            where = ', '.join(f't = {run.t[a]:.3f} s ({factor * size:+.3g} {unit}'
                              + (f', {b - a + 1} samples)' if b > a else ')') for a, b, size in found[:5])
            more = f' and {len(found) - 5} more' if len(found) > 5 else ''
            words.append(f'{run.name}: {len(found)} one-sample glitch(es) of {name} repaired (off the line through '
                         f'their neighbours at {where}{more}, interpolated)')
    if not changed:
        return run, ''
    return replace(run, **changed), '; '.join(words)


def split_at_jumps(run, min_samples, split=True):
    """``run`` cut at the jumps of its cart position or angle: (the pieces of at least
    ``min_samples`` samples, named ``name#1``, ``name#2``, ..., and the words for the loading note,
    '' when there was no jump). ``[run], ''`` when there was none. With ``split`` False the run
    stays whole, its ``sensor_jumps`` set, and the note names the jumps and how to split."""
    found = {}
    for field, name, factor, unit in SIGNALS:
        v = getattr(run, field)
        if v is not None:
            for k, size in find_jumps(v):
                found.setdefault(k, []).append(f'{name} {factor * size:+.4g} {unit}')
    if not found:
        return [run], ''
    each = [f't = {run.t[k]:.3f} s ({" and ".join(found[k])})' for k in sorted(found)]
    jumps = ', '.join(each)
    why = 'no motion moves that far in one sample (a count reset, or two recordings joined)'
    if not split:
        words = (f'{run.name}: {len(found)} jump(s) of its sensor reading in one sample at {jumps}: {why}: '
                 'predictions across it fail, and --split-jumps splits the run there')
        return [replace(run, sensor_jumps=tuple(each))], words
    cuts = [0] + sorted(found) + [len(run)]
    pieces = [(a, b) for a, b in zip(cuts[:-1], cuts[1:])]
    kept = [run.segment(a, b, name=f'{run.name}#{i + 1}') for i, (a, b) in enumerate(pieces) if b - a >= min_samples]
    dropped = len(pieces) - len(kept)
    words = (f'{run.name}: split at {len(found)} jump(s) of its sensor reading in one sample at {jumps}: {why}, '
             f'{len(kept)} piece(s) kept' + (f', {dropped} under {min_samples} samples left out' if dropped else ''))
    return kept, words
