"""The firmware's portable C++ built with cmake/g++ on the host and tested from pytest (so
`make test` covers it): the shared golden frames, and the on-board cascade PI-DF against
pend_control's on the same input sequence."""
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pend_control.cascade import CascadePIDF
from pend_plant import units

FIRMWARE = Path(__file__).resolve().parents[1] / 'firmware'
VECTORS = FIRMWARE / 'test_vectors.txt'
GAINS = (-95.7, -445.0, -1.27, 0.010, 0.088, 0.008, 0.078, 0.250)   # the boot gains (Table 14)

pytestmark = pytest.mark.skipif(not (shutil.which('cmake') and shutil.which('g++')),
                                reason='needs cmake and g++')


@pytest.fixture(scope='module')
def binary(tmp_path_factory):
    build = tmp_path_factory.mktemp('firmware-build')
    for cmd in (['cmake', '-S', str(FIRMWARE), '-B', str(build), '-DCMAKE_BUILD_TYPE=Release'],
                ['cmake', '--build', str(build)]):
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
        assert res.returncode == 0, res.stdout + res.stderr
    return build / 'firmware_test'


def test_cpp_protocol_passes_the_shared_vectors(binary):
    res = subprocess.run([str(binary), 'vectors', str(VECTORS)], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stdout
    assert res.stdout.startswith('ok ') and ' 0 failures' in res.stdout


def sequence(n=2000, seed=1):
    """x %, theta %, set-point % per step, as the firmware would read them: a closed-loop run of
    the plant model under pend_control's cascade with set-point steps and sensor noise, plus a
    spell of a +2 % angle offset that saturates the output (the anti-windup path)."""
    from pend_plant.model import load_model
    from pend_plant.simulate import PlantSimulator
    model = load_model('utfpr2022')
    sim = PlantSimulator(model, [0.433, 0.0, 0.01, 0.0], noise=(1e-4, 1e-3), seed=seed)
    ctrl = make_cascade()
    rail = units.RAIL_LENGTH_M
    x, th, sp = [], [], []
    y = sim.last_measurement
    for k in range(n):
        target = 0.433 + (0.05 if (k // 500) % 2 else 0.0)
        x.append(round(float(units.cart_m_to_pct(y[0], rail)), 3))
        th.append(round(float(units.angle_rad_to_pct(y[2])), 3) + (2.0 if 900 <= k < 960 else 0.0))
        sp.append(round(float(units.cart_m_to_pct(target, rail)), 2))
        y = sim.step(ctrl.step(y, target))
    return np.array(x), np.array(th), np.array(sp)


def make_cascade():
    return CascadePIDF(dict(zip(('Kp', 'Ki', 'Kd', 'Tf'), GAINS[:4])),
                       dict(zip(('Kp', 'Ki', 'Kd', 'Tf'), GAINS[4:])), Ts=0.01, u_max=70.0,
                       rail_length=units.RAIL_LENGTH_M)


def python_outputs(x, th, sp):
    rail = units.RAIL_LENGTH_M
    c = make_cascade()
    return np.array([c.step((float(units.cart_pct_to_m(a, rail)), 0.0,
                             float(units.angle_pct_to_rad(b)), 0.0),
                            float(units.cart_pct_to_m(s, rail))) for a, b, s in zip(x, th, sp)])


def cpp_outputs(binary, mode, x, th, sp):
    ref_max = 100.0 * math.radians(10.0) / math.pi          # CascadePIDF's default, in %
    args = [str(binary), mode, *map(repr, GAINS), '0.01', '70', repr(ref_max)]
    data = ''.join(f'{float(a)!r} {float(b)!r} {float(s)!r}\n' for a, b, s in zip(x, th, sp))
    res = subprocess.run(args, input=data, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
    return np.array([float(v) for v in res.stdout.split()])


def test_onboard_pidf_equals_pend_control_pidf(binary):
    x, th, sp = sequence()
    py = python_outputs(x, th, sp)
    assert np.sum(np.abs(py) == 70.0) > 10 and np.sum(np.abs(py) < 70.0) > 1500   # both regimes
    # the firmware runs the law in double (the Due has no FPU: float and double are both done in
    # software, and 100 Hz leaves room for either); equal up to the rounding of the m <-> %
    # conversions on the Python side
    dbl = cpp_outputs(binary, 'pidf-double', x, th, sp)
    assert np.max(np.abs(dbl - py)) < 1e-9


@pytest.mark.skipif(not (shutil.which('arm-none-eabi-g++') and os.environ.get('ARDUINO_SAM_CORE')),
                    reason='the Due build needs arm-none-eabi-g++ and ARDUINO_SAM_CORE (a checkout of '
                           'arduino/ArduinoCore-sam); see docs/bridge.md, "Building for the Due"')
def test_the_sketch_builds_and_links_for_the_due(tmp_path):
    """The sketch, pend_protocol.cpp and the Due core through build_due.sh (the IDE's recipe):
    our files with -Wall -Wextra -Werror, linked with every symbol resolved, and the image fits
    the SAM3X8E's 512 KiB of flash."""
    res = subprocess.run([str(FIRMWARE / 'build_due.sh'), os.environ['ARDUINO_SAM_CORE'], str(tmp_path)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    size = (tmp_path / 'pend_firmware.bin').stat().st_size
    assert 10_000 < size < 512 * 1024, size
