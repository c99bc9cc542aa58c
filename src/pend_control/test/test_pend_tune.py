"""pend-tune end to end: the report writes its plots and prints the reproduced numbers."""
import os

from pend_control.cli import main


def test_report_writes_plots_and_numbers(tmp_path, capsys):
    assert main(['report', '--out', str(tmp_path)]) == 0
    text = capsys.readouterr().out
    for name in ('rlocus_whitebox_rootlocus_inner', 'rlocus_armax_rootlocus_outer', 'step_c0'):
        path = tmp_path / f'{name}.png'
        assert path.exists() and os.path.getsize(path) > 10000
    assert 'Table 20: 4.03 s, 14.4 s, 6 %' in text
    assert 'Kdd = 3.99' in text
    assert '+1.0000 x +11.5014 xdot +41.9004 theta' in text     # J = 0.0129 LQR


def test_conversions_and_errors(capsys):
    assert main(['zpk2pid', '--zeros', '0.95', '0.6', '--pole', '0', '--k', '-222.7']) == 0
    assert 'Kp = -95.761, Ki = -445.4, Kd = -1.26939' in capsys.readouterr().out
    assert main(['pid2zpk', '--kp', '0.088', '--ki', '0.008', '--kd', '0.078', '--tf', '0.25']) == 0
    assert 'k = 0.4, zeros = [0.999, 0.992]' in capsys.readouterr().out
    assert main(['lqr', '--model', 'no_such_model']) == 2
    assert 'unknown model' in capsys.readouterr().err
