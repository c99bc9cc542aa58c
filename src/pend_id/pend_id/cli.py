"""``pend-id``: identify polynomial models of the cart-pole from recorded runs.

Usage (DATA: a thesis CSV file or folder, a rosbag2 bag directory or .mcap/.db3 file, a folder of bags)::

    pend-id arx   DATA --orders 2 2 1 --input u --output theta      # ARX(na, nb, nk), theta/U
    pend-id arx   DATA --orders 2 3 0 --input theta --output x      # x/theta
    pend-id armax DATA --orders 3 3 2 1 --json out.json --plot figs # ARMAX(na, nb, nc, nk)
    pend-id arx   DATA --na 2 --nb 2 2 --nk 1 0 --input u theta --output x   # two inputs
    pend-id compare DATA --load out.json --horizon 1 5              # fit of a saved model
    pend-id compare DATA --structure armax --orders 3 3 2 1         # estimate, then compare
    pend-id resid DATA --load out.json --maxlag 25 --plot figs
    pend-id thesis DATA                                             # the thesis' protocol (SPEC section 3)

Signals: ``u`` (PWM %), ``x`` (cart, m), ``theta`` (pole, rad) with ``--units si`` (default), or all in the
thesis' percent units with ``--units percent`` (x % of the rail, theta % of 180 deg; converted with
``pend_plant.units``). Runs are cut before their first |theta| > ``--angle-limit`` (% of 180 deg, default
the thesis' 18.64 %; 0 disables). Progress of iterative fits goes to stderr.

JSON written by ``--json FILE`` (one object)::

    {"command": "arx" | "armax" | "compare" | "resid" | "thesis",
     "data": str, "units": "si" | "percent", "runs": [str, ...],
     "model": {                                 # PolynomialModel.to_dict()
        "type": "polynomial", "method": "arx" | "armax", "Ts": float,
        "orders": {"na": int, "nb": [int], "nc": int, "nk": [int]},
        "A": [float], "B": [[float]], "C": [float],  # coefficients of q^-1, B with nk leading zeros
        "noise_variance": float, "input": [str], "output": str,
        "info": {...},                           # iterations, converged, cost, n_samples, ...
        "tf": [{"num": [float], "den": [float],  # B_i/A in z, descending powers
                "zeros": [[re, im]], "poles": [[re, im]], "gain": float}]},
     "compare": [{"horizon": int | null,         # null = free-run simulation
                  "pooled_fit_pct": float, "mean_fit_pct": float,
                  "runs": [{"name": str, "fit_pct": float, "n_samples": int}]}],
     "resid": {"n_samples": int, "bound": float, "confidence": 0.99, "white": bool,
               "independent": bool, "feedback": bool,
               "autocorr": {"lags", "values", "q", "p_value", "outside"},
               "crosscorr": [{"lags", "values", "q", "p_value", "p_value_negative_lags", "outside"}]}}
     # white: autocorrelation lags 1..maxlag; independent: cross lags nk..maxlag; feedback: lags < nk

``thesis`` writes ``{"command": "thesis", "data", "matlab_quirks", "models": {key: ModelResult.to_dict()}}``.
A saved ``model`` object (or the whole file) is accepted by ``--load``.

Extending: other modules add subcommands with :func:`register` (``SUBCOMMANDS`` holds them) and
``compare --model SPEC`` providers with :func:`register_model_provider`; modules listed in
:data:`PLUGINS` are imported (if present) before the parser is built.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

import numpy as np

SUBCOMMANDS = {}
"""name -> (add_arguments(parser), run(args) -> int, help)."""

MODEL_PROVIDERS = []
"""Callables ``provider(spec, args, runs) -> model or None`` for ``compare --model SPEC``."""

PLUGINS = ('pend_id.diagnosis.cli',)
"""Modules imported by :func:`main` so that they can register their subcommands."""


def register(name, add_arguments, run, help=''):
    """Add (or replace) subcommand ``name``: ``add_arguments(parser)`` then ``run(args) -> exit code``."""
    SUBCOMMANDS[name] = (add_arguments, run, help)


def register_model_provider(provider):
    """Add a provider for ``compare --model SPEC``: returns a model with ``predict``-compatible API."""
    MODEL_PROVIDERS.append(provider)


# ------------------------------------------------------------------------------- shared arguments

def add_data_arguments(p, orders=True, nc=False):
    """DATA, signal choice, units, cut, outputs; with ``orders``, the model orders."""
    p.add_argument('data', help='CSV file/folder, rosbag2 bag (dir, .mcap, .db3) or folder of bags')
    p.add_argument('--kind', choices=('csv', 'bag'), help='force the data format')
    p.add_argument('--split-jumps', action='store_true',
                   help='split a run at a jump of its sensor reading in one sample (a count reset, two '
                        'recordings joined; named in the loading note either way)')
    p.add_argument('--input', nargs='+', default=['u'], choices=('u', 'x', 'theta'),
                   help='input signal(s) (default u)')
    p.add_argument('--output', default='theta', choices=('u', 'x', 'theta'), help='output (default theta)')
    p.add_argument('--units', choices=('si', 'percent'), default='si',
                   help='fit on SI signals (m, rad; PWM %%) or the thesis percent units')
    p.add_argument('--angle-limit', type=float, default=None, metavar='PCT',
                   help='cut runs before |theta| > PCT %% of 180 deg (default 18.64, 0 = no cut)')
    p.add_argument('--json', metavar='FILE', help='write the results as JSON (schema: module docstring)')
    p.add_argument('--plot', metavar='DIR', help='write PNG figures into DIR')
    p.add_argument('--horizon', nargs='+', default=['1', 'inf'], metavar='K',
                   help='prediction horizons to compare (integers, inf = simulation; default 1 inf)')
    if orders:
        p.add_argument('--orders', nargs='+', type=int, metavar='N',
                       help='NA NB NK (ARX) or NA NB NC NK (ARMAX), one input')
        p.add_argument('--na', type=int)
        p.add_argument('--nb', type=int, nargs='+', help='one value per input')
        p.add_argument('--nk', type=int, nargs='+', help='one value per input')
        if nc:
            p.add_argument('--nc', type=int)


def parse_orders(args, with_nc):
    """(na, nb, nc, nk) from ``--orders`` or ``--na/--nb/--nc/--nk``."""
    if args.orders:
        need = 4 if with_nc else 3
        if len(args.orders) != need:
            raise SystemExit(f'pend-id: --orders needs {need} integers '
                             f'({"NA NB NC NK" if with_nc else "NA NB NK"}), got {args.orders}')
        if with_nc:
            return args.orders[0], [args.orders[1]], args.orders[2], [args.orders[3]]
        return args.orders[0], [args.orders[1]], 0, [args.orders[2]]
    if args.na is None or args.nb is None or args.nk is None or (with_nc and args.nc is None):
        raise SystemExit('pend-id: give --orders or all of --na --nb --nk' + (' --nc' if with_nc else ''))
    return args.na, args.nb, (args.nc if with_nc else 0), args.nk


def load_data(args):
    """Runs of ``args.data``, cut, as (runs, experiments data for the estimators)."""
    from .data import THESIS_ANGLE_LIMIT_PCT, load_runs, loading_notes, select
    runs = load_runs(args.data, kind=args.kind, split_jumps=getattr(args, 'split_jumps', False))
    for note in loading_notes(runs):
        print(f'pend-id: loading {note}', file=sys.stderr)
    limit = THESIS_ANGLE_LIMIT_PCT if args.angle_limit is None else args.angle_limit
    if limit > 0:
        runs = select(runs, limit)
    return runs, to_arrays(runs, args.input, args.output, args.units)


def to_arrays(runs, inputs, output, units):
    """``[(y, u)]`` pairs in the chosen units (percent conversion through pend_plant.units)."""
    from pend_plant.units import angle_rad_to_pct, cart_m_to_pct
    conv = {'u': lambda v: v, 'x': cart_m_to_pct, 'theta': angle_rad_to_pct}

    def sig(run, name):
        v = run.signal(name)
        return conv[name](v) if units == 'percent' else v
    return [(sig(r, output), np.column_stack([sig(r, n) for n in inputs])) for r in runs]


def horizons(args):
    return [None if h.lower() in ('inf', 'none', 'sim') else int(h) for h in args.horizon]


def _progress(it, cost, step, lam):
    print(f'pend-id: iteration {it:3d}  cost {cost:.6g}  expected improvement {step:.3g}  damping {lam:.1e}',
          file=sys.stderr, flush=True)


def estimate(args, data, structure):
    from .identification.armax import armax
    from .identification.arx import arx
    na, nb, nc, nk = parse_orders(args, structure == 'armax')
    if structure == 'arx':
        model = arx(data, na, nb, nk)
    else:
        model = armax(data, na, nb, nc, nk, progress=_progress)
        print(f'pend-id: ARMAX {"converged" if model.info["converged"] else "NOT converged"} after '
              f'{model.info["iterations"]} iterations, cost {model.info["cost"]:.6g} '
              f'({model.info["stop_reason"]})', file=sys.stderr)
    model.input_names, model.output_name = list(args.input), args.output
    if model.Ts is None:
        model.Ts = args._Ts
    return model


def _finish(args, runs, model, comparisons=(), residuals=None, command=''):
    for c in comparisons:
        label = 'simulation' if c.horizon is None else f'{c.horizon}-step'
        print(f'{label:>12s} fit: pooled {c.pooled_fit:7.2f} %   mean {c.mean_fit:7.2f} %   '
              f'({len(c.fits)} runs)')
    if residuals is not None:
        r = residuals
        print(f'residuals: {"white" if r.white else "NOT white"} (Q = {r.q_auto:.1f}, p = {r.p_auto:.3g}); '
              f'{"independent of" if r.independent else "correlated with"} the input(s) '
              f'(p = {", ".join(f"{p:.3g}" for p in r.p_cross)}, lags >= nk)'
              f'{"; feedback: residuals correlate with later inputs" if r.feedback else ""}; '
              f'99 % bound {r.bound:.3f}')
    z, p, k = model.zpk()
    print('poles:', ' '.join(_fmt(v) for v in p))
    print('zeros:', ' '.join(_fmt(v) for v in z), f'  gain {k:.6g}')
    if args.json:
        out = {'command': command, 'data': str(args.data), 'units': args.units,
               'runs': [r.name for r in runs], 'model': model.to_dict(),
               'compare': [c.to_dict() for c in comparisons]}
        if residuals is not None:
            out['resid'] = residuals.to_dict()
        Path(args.json).write_text(json.dumps(out, indent=1))
    if args.plot:
        from . import plots
        plots.write(args.plot, runs, model, comparisons, residuals)
    return 0


def _fmt(v):
    v = complex(v)
    return f'{v.real:.5g}' if abs(v.imag) < 1e-12 else f'{v.real:.5g}{v.imag:+.5g}j'


def _prepare(args):
    runs, data = load_data(args)
    args._Ts = runs[0].Ts if runs else None
    return runs, data


# ------------------------------------------------------------------------------- subcommands

def _run_estimate(structure):
    def run(args):
        from .identification.metrics import compare
        runs, data = _prepare(args)
        model = estimate(args, data, structure)
        return _finish(args, runs, model, [compare(model, data, h) for h in horizons(args)],
                       command=structure)
    return run


def _add_arx(p):
    add_data_arguments(p)


def _add_armax(p):
    add_data_arguments(p, nc=True)


def _add_compare(p):
    add_data_arguments(p, nc=True)
    p.add_argument('--load', metavar='JSON', help='a model saved by --json')
    p.add_argument('--structure', choices=('arx', 'armax'), default='arx',
                   help='with --orders: estimate this structure on DATA first')
    p.add_argument('--model', metavar='SPEC', help='a model from a registered provider (diagnosis)')


def load_model(path):
    from .identification.polynomial import PolynomialModel
    d = json.loads(Path(path).read_text())
    return PolynomialModel.from_dict(d.get('model', d))


def _model_for(args, data):
    if getattr(args, 'model', None):
        for provider in MODEL_PROVIDERS:
            m = provider(args.model, args, data)
            if m is not None:
                return m
        raise SystemExit(f'pend-id: no model provider understands --model {args.model!r}')
    if getattr(args, 'load', None):
        return load_model(args.load)
    return estimate(args, data, args.structure)


def _run_compare(args):
    from .identification.metrics import compare
    runs, data = _prepare(args)
    model = _model_for(args, data)
    for r, c in zip(runs, compare(model, data, 1).fits):
        print(f'  {r.name}: 1-step fit {c:.2f} %')
    return _finish(args, runs, model, [compare(model, data, h) for h in horizons(args)], command='compare')


def _add_resid(p):
    _add_compare(p)
    p.add_argument('--maxlag', type=int, default=25)


def _run_resid(args):
    from .identification.metrics import resid
    runs, data = _prepare(args)
    model = _model_for(args, data)
    return _finish(args, runs, model, [], resid(model, data, args.maxlag), command='resid')


def _add_thesis(p):
    p.add_argument('data', help='folder of the thesis CSV runs (data/tcc_identification)')
    p.add_argument('--clean', action='store_true',
                   help="clean data selection instead of the Matlab script's exact one")
    p.add_argument('--json', metavar='FILE')


def _run_thesis(args):
    from .identification import thesis
    res = thesis.reproduce(args.data, matlab_quirks=not args.clean)
    print(thesis.report(res))
    if args.json:
        Path(args.json).write_text(json.dumps(
            {'command': 'thesis', 'data': str(args.data), 'matlab_quirks': not args.clean,
             'models': {k: v.to_dict() for k, v in res.items()}}, indent=1))
    return 0


register('arx', _add_arx, _run_estimate('arx'), 'estimate an ARX model by least squares')
register('armax', _add_armax, _run_estimate('armax'), 'estimate an ARMAX model (prediction error)')
register('compare', _add_compare, _run_compare, 'fit of a model: 1-step, k-step, simulation')
register('resid', _add_resid, _run_resid, 'residual whiteness and input correlation tests')
register('thesis', _add_thesis, _run_thesis, "reproduce the thesis' identification (SPEC section 3)")


def build_parser():
    for mod in PLUGINS:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as err:
            if err.name is None or not mod.startswith(err.name):
                raise
    parser = argparse.ArgumentParser(prog='pend-id', description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)
    for name, (add, run, help_) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_)
        add(p)
        p.set_defaults(_run=run)
    return parser


def main(argv=None):
    """Entry point of ``pend-id``; returns the exit code."""
    from .data import DataError
    from .identification.polynomial import IdentificationError
    args = build_parser().parse_args(argv)
    try:
        return args._run(args)
    except (DataError, IdentificationError) as err:
        print(f'pend-id: error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    # `python -m pend_id.cli`: run the imported module, the one the plugins register into
    from pend_id.cli import main as _main
    sys.exit(_main())
