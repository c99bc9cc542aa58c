"""How much loop delay each balancing controller takes on the path through the serial bridge.

The firmware emulator, the bridge's INFO -> SI conversion (percent fields, velocities by backward
difference over t_ms) and a controller in one process, stepped in lockstep: every INFO is answered,
and the answer is held back ``extra`` firmware cycles before it is written to the pty (0: the
firmware applies it at the next cycle, as when the host answers within Ts). Sensor noise and 1 %
lost INFO frames as in test/test_bridge_e2e.py; set-point steps 0.45/0.40/0.47/0.43 m, 2 s each,
then 15 s at 0.43 m. A controller "holds" when the pole stays within 10 deg and the cart inside
the firmware's operating range for all 24 s.

    python bench/delay_margin.py            # a table: controller x extra delay

Deterministic (seeded, no wall clock). Why it exists: through a USB serial link an answer sometimes
misses the next firmware cycle; the thesis cascade's margin is under one cycle.
"""
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ('pend_plant', 'pend_control', 'pend_bridge'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from pend_bridge.emulator import FirmwareEmulator  # noqa: E402
from pend_bridge.kinematics import InfoToJoint  # noqa: E402
from pend_bridge.protocol import FrameParser, Info, encode  # noqa: E402
from pend_control import make_controller  # noqa: E402
from pend_plant.effect_spec import parse_effect  # noqa: E402
from pend_plant.limits import OperatingLimits  # noqa: E402
from pend_plant.model import load_model  # noqa: E402

CONTROLLERS = {
    'cascade_pidf armax_rootlocus': dict(kind='cascade_pidf', preset='armax_rootlocus'),
    'lqr Q = I (the node default)': dict(kind='lqr'),
    'lqr Q = diag(100, 1, 100, 1)': dict(kind='lqr', Q=(100.0, 1.0, 100.0, 1.0)),
}
SETPOINTS = [0.433] * 100 + [0.45] * 200 + [0.40] * 200 + [0.47] * 200 + [0.43] * 200 + [0.43] * 1500
U_MAX = 70.0


def run(spec, extra, seed=3):
    """(held, max |theta| deg, x min m, x max m) of one closed loop with ``extra`` cycles of delay."""
    spec = dict(spec)
    model = load_model('utfpr2022').with_effects(parse_effect('cart_viscous:b_v=2.0'))
    emu = FirmwareEmulator(model, [0.433, 0.0, 0.0, 0.0], noise=(1e-4, 1e-3), seed=seed, drop_rate=0.01)
    limits = OperatingLimits.for_rail(emu.rail_length)
    fd = os.open(emu.port, os.O_RDWR | os.O_NOCTTY)
    os.set_blocking(fd, False)
    try:
        parser, kin = FrameParser(2), InfoToJoint(emu.rail_length)
        for frame in (('START',), ('SETX',), ('SET0',)):
            os.write(fd, encode(*frame))
        ctrl = make_controller(spec.pop('kind'), 'utfpr2022', **spec)
        queue, th, xs = [], [], []
        for sp in SETPOINTS:
            emu.step()
            try:
                data = os.read(fd, 65536)
            except BlockingIOError:
                data = b''
            for frame in parser.feed(data):
                if frame.command == 'INFO':
                    r = kin.update(Info.from_frame(frame))
                    u = ctrl.step((r.x, r.xdot, r.theta, r.thetadot), sp)
                    queue.append(float(np.clip(u, -U_MAX, U_MAX)))
            while len(queue) > extra:
                os.write(fd, encode('PWM', queue.pop(0)))
            y = emu.reading()
            th.append(abs(y[2]))
            xs.append(y[0])
            if emu.trip or th[-1] > math.radians(36):
                break
    finally:
        os.close(fd)
        emu.close()
    th_max = math.degrees(max(th))
    held = (len(th) == len(SETPOINTS) and th_max < 10.0
            and limits.cart_min <= min(xs) and max(xs) <= limits.cart_max)
    return held, th_max, min(xs), max(xs)


def main():
    print('controller                      extra  holds  max|theta| deg  cart range m')
    for name, spec in CONTROLLERS.items():
        for extra in (0, 1, 2, 3):
            held, th, lo, hi = run(spec, extra)
            th_txt = f'{th:14.1f}' if th < 90 else '   (pole lost)'
            print(f'{name:31s} {extra:5d}  {"yes" if held else "no ":5s}{th_txt}  {lo:.3f}..{hi:.3f}')


if __name__ == '__main__':
    main()
