"""PNG figures for ``pend-id --plot DIR``: measured vs model per run, residual correlations with bounds."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def write(directory, runs, model, comparisons=(), residuals=None):
    """Write ``<run>_compare.png`` for every run and ``resid.png``; returns the paths written."""
    plt = _plt()
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, run in enumerate(runs):
        if not comparisons:
            break
        fig, ax = plt.subplots(figsize=(8, 3.5))
        y = comparisons[0].y[i]
        t = np.arange(len(y)) * (run.Ts or 1.0)
        ax.plot(t, y, 'k', lw=1.2, label='measured')
        for c in comparisons:
            label = 'simulation' if c.horizon is None else f'{c.horizon}-step'
            ax.plot(t, c.yhat[i], lw=1, label=f'{label} ({c.fits[i]:.1f} %)')
        ax.set_xlabel('t [s]')
        ax.set_ylabel(model.output_name or 'y')
        ax.set_title(run.name)
        ax.legend(fontsize=8)
        fig.tight_layout()
        p = out / f'{re.sub(r"[^A-Za-z0-9_.-]", "_", run.name)}_compare.png'
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    if residuals is not None:
        r = residuals
        n_in = len(r.crosscorr)
        fig, axes = plt.subplots(1 + n_in, 1, figsize=(8, 2.6 * (1 + n_in)))
        axes = np.atleast_1d(axes)
        axes[0].stem(r.lags, r.autocorr)
        axes[0].set_title(f'residual autocorrelation ({"white" if r.white else "not white"})')
        for k, c in enumerate(r.crosscorr):
            axes[k + 1].stem(r.cross_lags, c)
            name = model.input_names[k] if k < len(model.input_names) else f'u{k}'
            axes[k + 1].set_title(f'cross-correlation residual / {name}')
        for ax in axes:
            ax.axhspan(-r.bound, r.bound, color='tab:blue', alpha=0.15, label='99 % bound')
            ax.set_xlabel('lag [samples]')
        axes[0].legend(fontsize=8)
        fig.tight_layout()
        p = out / 'resid.png'
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths
