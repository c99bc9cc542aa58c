"""Sensor glitches and jumps (pend_id.data.glitches) on plain signals: what is a glitch, what is a
motion. Criteria, written before the first run: a one- or two-sample glitch and a jump are found
at their sample with their size; a reversal in one sample (an end stop), a fall, a fast ramp and
a quantised reading that flickers by a count are not; the thesis' 28 real runs hold no glitch and
exactly the four jumps found while the module was written (exp14, 16, 17, 18).

The first two samples of a run and its last two were not tested then (the test's line needs two
neighbours on each side). Since they are (against the four samples on their inner side:
``glitches.neighbours``; criterion, written before: a glitch in either end found at its samples
and repaired like one inside, the motions above still none), the thesis' runs show one: exp10's
last angle reading, -7.2 deg after 5.1 deg (the pole would have turned at 21 rad/s), which the
conditioned PRMLS answered with -60 % PWM. The real-runs test below pins it (found, not a
criterion set before); inside the runs there is still no glitch."""
from pathlib import Path

import numpy as np
import pytest

from pend_id.data import glitches as G
from pend_id.data import load_runs, loading_notes

DATA = Path(__file__).resolve().parents[3] / 'data' / 'tcc_identification'
TS = 0.01


def quantised(v, q=1e-4):
    return np.round(np.asarray(v) / q) * q


def balancing(n=2000, seed=3):
    """A cart that wanders over the rail (m) at up to about 0.5 m/s, read by a 0.1 mm encoder."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * TS
    x = 0.4 + 0.1 * np.sin(1.3 * t) + 0.05 * np.sin(4.1 * t + 1) + 0.02 * np.sin(9.7 * t)
    return quantised(x + 2e-5 * rng.standard_normal(n))


@pytest.mark.parametrize('width', [1, 2])
@pytest.mark.parametrize('size', [0.5, -0.05, 0.02])
def test_a_glitch_is_found_at_its_samples_and_repaired(width, size):
    x = balancing()
    bad = x.copy()
    bad[700:700 + width] += size
    found = G.find_glitches(bad)
    assert [(a, b) for a, b, _ in found] == [(700, 700 + width - 1)]
    assert found[0][2] == pytest.approx(size, rel=0.1)
    assert np.max(np.abs(G.repair(bad, found) - x)) < 1e-3
    assert G.find_jumps(G.repair(bad, found)) == []


@pytest.mark.parametrize('where', ['first', 'second', 'last', 'next to last'])
@pytest.mark.parametrize('width', [1, 2])
@pytest.mark.parametrize('size', [0.5, -0.05])
def test_a_glitch_at_either_end_is_found_and_repaired(where, width, size):
    x = balancing()
    n = len(x)
    a = {'first': 0, 'second': 1, 'last': n - width, 'next to last': n - width - 1}[where]
    bad = x.copy()
    bad[a:a + width] += size
    found = G.find_glitches(bad)
    assert [(a_, b) for a_, b, _ in found] == [(a, a + width - 1)]
    assert found[0][2] == pytest.approx(size, rel=0.1)
    assert np.max(np.abs(G.repair(bad, found) - x)) < 1e-3


def test_a_jump_is_found_and_the_run_split_there():
    x = balancing()
    x[1200:] += 0.3
    assert [(k, round(s, 2)) for k, s in G.find_jumps(x)] == [(1200, 0.3)]


def test_motions_are_neither_glitches_nor_jumps():
    t = np.arange(600) * TS
    # the cart hits an end stop at 1.2 m/s and bounces back at 0.6 m/s within one sample
    hit = np.where(t < 3, 0.1 + 1.2 * (3 - t), 0.1 + 0.6 * (t - 3))
    # the pole falls from upright: theta'' = (g / l_eff) sin(theta), l_eff 0.1 m, until 1.5 rad
    th, w, fall = 0.01, 0.0, []
    for _ in range(600):
        fall.append(th)
        if abs(th) < 1.5:
            w += 98.1 * np.sin(th) * TS
            th += w * TS
    ramp = 0.2 + 2.0 * t                                    # 2 m/s: 20 mm a sample
    flicker = quantised(0.3 + 0.4e-4 * np.sign(np.sin(37 * t)))   # a count on and off
    for v in (quantised(hit), quantised(np.array(fall), np.radians(0.15)), quantised(ramp), flicker):
        assert G.find_glitches(v) == [] and G.find_jumps(v) == []


def test_the_thesis_runs_hold_four_jumps_and_one_glitch_at_an_end():
    runs = load_runs(DATA)
    assert len(runs) == 28
    glitched = [r for r in runs if 'glitch' in r.loading]
    assert [r.name for r in glitched] == ['exp10_Planilha10']
    assert 'theta repaired (off the line through their neighbours at t = 1.670 s (-11.3 deg)' in glitched[0].loading
    raw = next(r for r in load_runs(DATA, as_recorded=True) if r.name == 'exp10_Planilha10')
    assert np.degrees(raw.theta[-2:]) == pytest.approx([5.094, -7.2], abs=1e-3)
    assert np.degrees(glitched[0].theta[-1]) == pytest.approx(4.1, abs=0.2)    # along the last four
    assert np.array_equal(glitched[0].theta[:-1], raw.theta[:-1])
    jumped = sorted(r.name.split('_')[0] for r in runs if 'jump(s) of its sensor reading' in r.loading)
    assert jumped == ['exp14', 'exp16', 'exp17', 'exp18']
    note = next(n for n in loading_notes(runs) if 'exp18' in n)
    assert 't = 1.270 s (x +362.1 mm and theta -32.71 deg)' in note and '--split-jumps' in note
    split = load_runs(DATA, split_jumps=True)
    assert len(split) == 32
    assert [r.name for r in split if r.name.startswith('exp14')] == ['exp14_Planilha14#1', 'exp14_Planilha14#2']
    assert sum(len(r) for r in split) == sum(len(r) for r in runs)      # nothing lost


def test_the_thesis_runs_with_a_jump_are_the_inconsistent_ones_and_consistent_split():
    # pins what the real runs showed when the jump detector was written (not a criterion set before)
    from pend_id.data import select
    from pend_id.diagnosis import consistency
    rep = consistency.check_runs(select(load_runs(DATA)), 'utfpr2022')
    by = {r['name'].split('_')[0]: r for r in rep['runs']}
    for name in ('exp14', 'exp16', 'exp17', 'exp18'):
        assert by[name]['verdict'] != 'consistent'
        assert any('holds a jump of its sensor reading' in w and '--split-jumps' in w for w in by[name]['reasons'])
    others = [r for r in rep['runs'] if r['name'].split('_')[0] not in ('exp14', 'exp16', 'exp17', 'exp18')]
    assert not any('jump' in w for r in others for w in r['reasons'])
    split = consistency.check_runs(select(load_runs(DATA, split_jumps=True)), 'utfpr2022')
    first = {r['name']: r['verdict'] for r in split['runs'] if r['name'].endswith('#1')}
    assert first == {f'{n}#1': 'consistent' for n in ('exp14_Planilha14', 'exp16_Planilha16', 'exp17_Planilha17',
                                                        'exp18_Planilha18')}
