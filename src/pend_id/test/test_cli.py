"""pend-id command line: smoke runs with --json and --plot, errors, the registry."""
import json
from pathlib import Path

import pytest

from pend_id import cli

REPO = Path(__file__).resolve().parents[3]
DATA = REPO / 'data' / 'tcc_identification'


def test_arx_json(tmp_path, capsys):
    out = tmp_path / 'arx.json'
    assert cli.main(['arx', str(DATA), '--orders', '2', '2', '1', '--json', str(out)]) == 0
    d = json.loads(out.read_text())
    assert d['command'] == 'arx' and len(d['runs']) == 28 and d['units'] == 'si'
    m = d['model']
    assert m['orders'] == {'na': 2, 'nb': [2], 'nc': 0, 'nk': [1]} and m['Ts'] == pytest.approx(0.01)
    assert len(m['A']) == 3 and len(m['B'][0]) == 3 and m['B'][0][0] == 0
    assert {c['horizon'] for c in d['compare']} == {1, None}
    assert all(len(c['runs']) == 28 for c in d['compare'])
    assert 'poles:' in capsys.readouterr().out


def test_armax_progress_then_resid_and_compare_from_saved_model(tmp_path, capsys):
    saved = tmp_path / 'armax.json'
    assert cli.main(['armax', str(DATA), '--orders', '3', '3', '2', '0', '--input', 'theta',
                     '--output', 'x', '--units', 'percent', '--json', str(saved)]) == 0
    err = capsys.readouterr().err
    assert 'iteration   1' in err and 'converged' in err
    info = json.loads(saved.read_text())['model']['info']
    assert info['converged'] and info['iterations'] >= 1
    figs = tmp_path / 'figs'
    rj = tmp_path / 'resid.json'
    assert cli.main(['resid', str(DATA), '--load', str(saved), '--input', 'theta', '--output', 'x',
                     '--units', 'percent', '--plot', str(figs), '--json', str(rj)]) == 0
    r = json.loads(rj.read_text())['resid']
    assert len(r['autocorr']['values']) == 26 and isinstance(r['white'], bool)
    assert (figs / 'resid.png').stat().st_size > 1000
    cj = tmp_path / 'cmp.json'
    assert cli.main(['compare', str(DATA), '--load', str(saved), '--input', 'theta', '--output', 'x',
                     '--units', 'percent', '--horizon', '1', '10', 'inf', '--plot', str(figs),
                     '--json', str(cj)]) == 0
    c = json.loads(cj.read_text())['compare']
    assert [x['horizon'] for x in c] == [1, 10, None]
    assert c[0]['pooled_fit_pct'] > c[1]['pooled_fit_pct']
    assert len(list(figs.glob('*_compare.png'))) == 28


def test_errors_exit_2(tmp_path, capsys):
    bad = tmp_path / 'bad.csv'
    bad.write_text('t_ms,pwm_pct,x_pct\n0,1,2\n')
    assert cli.main(['arx', str(bad), '--orders', '2', '2', '1']) == 2
    assert 'missing column' in capsys.readouterr().err
    assert cli.main(['arx', str(DATA / 'exp01_Planilha1.csv'), '--orders', '40', '40', '1']) == 2
    assert 'too few samples' in capsys.readouterr().err


def test_register_extends_the_parser(capsys):
    seen = {}
    cli.register('echo-test', lambda p: p.add_argument('word'), lambda a: seen.setdefault('w', a.word) and 0)
    try:
        assert cli.main(['echo-test', 'hello']) == 0 and seen['w'] == 'hello'
    finally:
        cli.SUBCOMMANDS.pop('echo-test')


def test_compare_model_provider(tmp_path):
    from pend_id.identification.polynomial import PolynomialModel
    cli.register_model_provider(lambda spec, args, data: PolynomialModel([1, -1], [[0, 0.001]], [1], [1])
                                if spec == 'integrator' else None)
    out = tmp_path / 'c.json'
    try:
        assert cli.main(['compare', str(DATA), '--model', 'integrator', '--json', str(out)]) == 0
    finally:
        cli.MODEL_PROVIDERS.pop()
    assert json.loads(out.read_text())['model']['A'] == [1.0, -1.0]


def test_thesis_subcommand(tmp_path, capsys):
    out = tmp_path / 't.json'
    assert cli.main(['thesis', str(DATA), '--json', str(out)]) == 0
    assert '91.76' in capsys.readouterr().out
    d = json.loads(out.read_text())
    assert d['models']['arx_x_theta']['fit_first_pct'] == pytest.approx(37.53, abs=0.005)
