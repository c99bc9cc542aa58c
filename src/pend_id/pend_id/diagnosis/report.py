"""PNG plots of the diagnosis and one self-contained HTML report (images embedded as base64)."""
import base64
import html
import io
import os

import numpy as np

from .api import step_label


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def plot_prediction(runs, result, path, max_runs=3):
    """Measured x, theta against the model's H-step predictions; the worst windows shaded."""
    plt = _plt()
    pred = result['_prediction']
    W = pred['windows']
    idx_runs = sorted(set(int(i) for i in W.run))[:max_runs]
    worst = result.get('worst_windows', [])
    fig, axes = plt.subplots(2, len(idx_runs), figsize=(6 * len(idx_runs), 5.5), squeeze=False)
    for col, ri in enumerate(idx_runs):
        r = runs[ri]
        for row, (key, c, unit, k) in enumerate((('x', 0, 'm', 1.0), ('theta', 1, 'deg', 180 / np.pi))):
            ax = axes[row, col]
            ax.plot(r.t, getattr(r, key) * k, color='k', lw=1, label='measured')
            first = True
            for w in np.flatnonzero(W.run == ri):
                m = W.eval_mask[w]
                t = (W.start[w] + np.arange(W.n + 1)) * W.Ts
                ax.plot(t[m], pred['yhat'][w, m, c] * k, color='tab:red', lw=1,
                        label=f'model, {result["horizon_s"]:g} s ahead' if first else None)
                first = False
            for ww in worst:
                if ww['run_index'] == ri:
                    ax.axvspan(ww['t0_s'], ww['t1_s'], color='orange', alpha=0.25)
            ax.set_ylabel(f'{key} ({unit})')
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(r.name)
                ax.legend(fontsize=8)
            else:
                ax.set_xlabel('t (s)')
    fig.suptitle(f'{result["model"]}: measured vs {result["horizon_s"]:g} s prediction '
                 f'(fit x {result["fit_pct"]["x"]:.1f} %, theta {result["fit_pct"]["theta"]:.1f} %); '
                 'worst windows shaded', fontsize=10)
    return _save(fig, path)


def plot_regimes(result, path):
    plt = _plt()
    rows = [r for r in result['regimes'] if r['regime'] != 'all' and r['n'] > 0]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.bar([r['regime'] for r in rows], [r['ratio'] for r in rows], color='tab:blue')
    ax.axhline(1.0, color='k', lw=1)
    ax.set_ylabel('mean sq. residual / overall')
    ax.set_title('where the model fails: residual by regime (> 1 = worse than average)', fontsize=10)
    plt.setp(ax.get_xticklabels(), rotation=30, ha='right')
    return _save(fig, path)


def plot_candidates(result, path, n=10):
    plt = _plt()
    c = result['candidates'][:n]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    y = np.arange(len(c))[::-1]
    ax.barh(y, [max(x['score'], 0) * 100 for x in c], color='tab:green', label='residual explained (est.)')
    ho = [(x['heldout_gain'] or 0) * 100 for x in c]
    ax.plot(ho, y, 'ko', label='held-out error removed')
    ax.set_yticks(y)
    ax.set_yticklabels([x['effect'] for x in c])
    ax.set_xlabel('%')
    ax.legend(fontsize=8)
    ax.set_title('candidate effects, best first', fontsize=10)
    return _save(fig, path)


def plot_ladder(result, path):
    plt = _plt()
    steps = result['steps']
    labels = [step_label(s) for s in steps]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for key, mk in (('x', 'o-'), ('theta', 's-')):
        ax.plot(labels, [s['fit_pct'][key] for s in steps], mk, label=f'{key} (held-out)')
    ax.set_ylabel(f'{result["horizon_s"]:g} s prediction fit (%)')
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title('the ladder: effects added one by one', fontsize=10)
    plt.setp(ax.get_xticklabels(), rotation=20, ha='right')
    return _save(fig, path)


def _img(path):
    with open(path, 'rb') as f:
        return f'<img src="data:image/png;base64,{base64.b64encode(f.read()).decode()}" style="max-width:100%">'


def _table(rows, cols):
    h = '<table border="1" cellspacing="0" cellpadding="3"><tr>' + ''.join(f'<th>{html.escape(c)}</th>' for c in cols) + '</tr>'
    for r in rows:
        h += '<tr>' + ''.join(f'<td>{html.escape(str(v))}</td>' for v in r) + '</tr>'
    return h + '</table>'


def _f(v, fmt='.2f'):
    return '' if v is None else format(v, fmt)


def data_checks(result, runs=None):
    """HTML of what was checked of the data before any fit: what loading repaired or mapped
    (``Run.loading``), the data set's sign conventions and units and the runs the command does not explain
    (``result['consistency']``, :mod:`.consistency`). Empty when there is nothing to show."""
    from ..data import loading_notes
    from .consistency import CONVENTIONS_OFF
    parts = []
    notes = loading_notes(runs) if runs is not None else []
    if notes:
        parts.append('<h3>Loading</h3><ul>' + ''.join(f'<li>{html.escape(n)}</li>' for n in notes) + '</ul>')
    c = (result or {}).get('consistency') or {}
    conv = c.get('conventions') or {}
    if conv:
        style = ' style="color:#b00;font-weight:bold"' if conv['verdict'] in CONVENTIONS_OFF else ''
        label = 'Units' if conv['verdict'] == 'units' else 'Sign conventions'
        parts.append(f'<p{style}>{label}: {html.escape(conv["verdict"])} - '
                     f'{html.escape(conv["reason"])}</p>')
    if c.get('checked'):
        bad = c.get('inconsistent') or []
        if bad:
            left = 'left out' if c.get('excluded') else 'kept (--exclude-inconsistent leaves them out)'
            parts.append(f'<p>{len(bad)} of {len(c["runs"])} runs the command does not explain, {left}:</p>')
            parts.append(_table([[r['name'], r['verdict'], r['reasons'][0]] for r in c['runs'] if r['name'] in bad],
                                ['run', 'verdict', 'why']))
        else:
            parts.append('<p>The command explains the motion in every run.</p>')
    elif c.get('reason'):
        parts.append(f'<p>Runs not checked against their command: {html.escape(c["reason"])}</p>')
    return ('<h2>Data checks</h2>' + '\n'.join(parts)) if parts else ''


def html_report(path, *, ladder=None, compare=None, runs=None, title='Model against measurement'):
    """Write one self-contained HTML file: the data checks, the comparison, the ladder table and
    plots."""
    out_dir = os.path.dirname(os.path.abspath(path))
    parts = [f'<html><head><meta charset="utf-8"><title>{html.escape(title)}</title></head>'
             f'<body style="font-family:sans-serif;max-width:1100px"><h1>{html.escape(title)}</h1>']
    checks = data_checks(ladder if ladder is not None else compare, runs)
    if checks:
        parts.append(checks)
    tmp = []
    if compare is not None:
        parts.append(f'<h2>Comparison: {html.escape(compare["model"])}</h2>')
        parts.append(_table([[h, _f(v['x']), _f(v['theta'])] for h, v in compare['fit_pct_by_horizon'].items()],
                            ['horizon (s)', 'fit x (%)', 'fit theta (%)']))
        parts.append('<h3>Residual by regime</h3>')
        parts.append(_table([[r['regime'], _f(100 * r['share'], '.1f'),
                              _f(None if r['n'] == 0 else 1e3 * r['rms_x_m'], '.2f'),
                              _f(None if r['n'] == 0 else np.degrees(r['rms_theta_rad']), '.2f'),
                              _f(r['ratio'])] for r in compare['regimes']],
                            ['regime', 'share (%)', 'rms x (mm)', 'rms theta (deg)', 'ratio']))
        if runs is not None:
            p = os.path.join(out_dir, '.diag_prediction.png')
            tmp.append(plot_prediction(runs, compare, p))
            parts.append(_img(p))
        p = os.path.join(out_dir, '.diag_regimes.png')
        tmp.append(plot_regimes(compare, p))
        parts.append(_img(p))
    if ladder is not None:
        parts.append(f'<h2>Ladder from {html.escape(ladder["model"])}</h2>')
        parts.append(f'<p>Held-out H-step prediction fit, H = {ladder["horizon_s"]:g} s. Estimation runs: '
                     f'{html.escape(", ".join(ladder["split"]["estimation"]))}; held out: '
                     f'{html.escape(", ".join(ladder["split"]["heldout"]))}.</p>')
        rows = []
        for s in ladder['steps']:
            rows.append([step_label(s, ladder['model']), _f(s['fit_pct']['x']), _f(s['fit_pct']['theta']),
                         ', '.join(f'{k} = {v:.4g}' for k, v in s['params'].items()),
                         s.get('explanation', '')])
        parts.append(_table(rows, ['step', 'fit x (%)', 'fit theta (%)', 'parameters', 'why']))
        for r in ladder.get('readings') or ():      # two laws one cause makes (readings.py)
            parts.append(f'<p><b>Reads as {html.escape(r["cause"])}:</b> {html.escape(r["text"])}</p>')
        p = os.path.join(out_dir, '.diag_ladder.png')
        tmp.append(plot_ladder(ladder, p))
        parts.append(_img(p))
        for i, d in enumerate(ladder.get('diagnoses', [])):
            parts.append(f'<h3>Candidates at step {i + 1}</h3>')
            parts.append(_table([[c['effect'], _f(100 * c['score'], '.1f'), _f(c['delta_bic'], '.0f'),
                                  _f(None if c['heldout_gain'] is None else 100 * c['heldout_gain'], '.1f'),
                                  ', '.join(f'{k} = {v:.3g} ± {(c["std"].get(k) or 0):.2g}' for k, v in c['params'].items()),
                                  '; '.join(f'{a["effect"]}: {a["tell_apart"]}' for a in c['alike']),
                                  c['explanation']] for c in d],
                                ['effect', 'explained (%)', 'ΔBIC', 'held-out removed (%)', 'estimates',
                                 'alike (tell apart by)', 'explanation']))
    parts.append('</body></html>')
    with open(path, 'w') as f:
        f.write('\n'.join(parts))
    for p in tmp:
        try:
            os.remove(p)
        except OSError:
            pass
    return path


def write_pngs(out_dir, runs, *, compare=None, diagnose=None, ladder=None):
    """Write the plots of whichever results are given into ``out_dir``; returns the paths."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    if compare is not None:
        paths.append(plot_prediction(runs, compare, os.path.join(out_dir, 'compare_prediction.png')))
        paths.append(plot_regimes(compare, os.path.join(out_dir, 'compare_regimes.png')))
    if diagnose is not None and diagnose['candidates']:
        paths.append(plot_candidates(diagnose, os.path.join(out_dir, 'diagnose_candidates.png')))
    if ladder is not None:
        paths.append(plot_ladder(ladder, os.path.join(out_dir, 'ladder.png')))
    return paths


def png_bytes(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format='png')
    return buf.getvalue()
