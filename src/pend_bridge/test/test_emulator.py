"""The firmware emulator on a real pty, driven through pyserial; the serial link and safety core."""
import math
import time

import numpy as np
import pytest
import serial

from pend_bridge.emulator import FirmwareEmulator
from pend_bridge.link import CLOSED, NO_PORT, OPEN, SerialLink
from pend_bridge.protocol import PROTOCOL_VERSION, Flags, Frame, FrameParser, Info, encode
from pend_bridge.safety import COMMAND_STALE, SENSOR_BACK, SENSOR_LOST, BridgeSafety
from pend_plant import units


class Host:
    """The test's end of the pty: pyserial, a parser, and the emulator stepped by hand."""

    def __init__(self, emu):
        self.emu = emu
        self.ser = serial.Serial(emu.port, 115200, timeout=0)
        self.parser = FrameParser()
        self.frames = []

    def send(self, *frame):
        self.ser.write(encode(*frame))

    def run(self, steps=1):
        for _ in range(steps):
            self.emu.step()
            self.frames += self.parser.feed(self.ser.read(65536))
        time.sleep(0.002)
        self.frames += self.parser.feed(self.ser.read(65536))
        return self.infos()[-1] if self.infos() else None

    def infos(self):
        return [Info.from_frame(f) for f in self.frames if f.command == 'INFO']

    def close(self):
        self.ser.close()
        self.emu.close()


@pytest.fixture
def host(request):
    x0 = getattr(request, 'param', [0.3, 0.0, 0.0, 0.0])
    h = Host(FirmwareEmulator('utfpr2022', x0))
    yield h
    h.close()


def arm(host):
    host.send('START')
    host.send('SETX')
    host.send('SET0')
    return host.run(2)


def test_start_answers_version_and_gains_and_info_streams_every_ts(host):
    host.send('START')
    host.run(5)
    assert host.frames[0] == Frame('VER', (PROTOCOL_VERSION,))
    assert host.frames[1].command == 'GAIN' and len(host.frames[1].values) == 8
    infos = host.infos()
    assert [i.seq for i in infos] == list(range(5))
    assert [i.t_ms for i in infos] == [0, 10, 20, 30, 40]
    assert infos[-1].flags & Flags.CONNECTED
    host.send('GAIN', 1, 2, 3, 0.5, 4, 5, 6, 0.7)
    host.run()
    assert Frame('GAIN', (1.0, 2.0, 3.0, 0.5, 4.0, 5.0, 6.0, 0.7)) in host.frames


def test_encoders_report_from_power_up_until_referenced(host):
    info = host.run()
    assert info.x_pct == 0.0 and info.theta_pct == 0.0          # boot offsets
    assert not info.flags & (Flags.REF_X | Flags.REF_THETA | Flags.ABLE)
    info = arm(host)
    assert info.x_pct == pytest.approx(float(units.cart_m_to_pct(0.3)), abs=1e-3)
    assert info.flags & Flags.REF_X and info.flags & Flags.REF_THETA and info.flags & Flags.ABLE


def test_host_pwm_moves_the_cart_and_the_firmware_watchdog_zeroes_it(host):
    arm(host)
    x0 = host.run().x_pct
    for _ in range(5):
        host.send('PWM', 20.0)
        info = host.run()
    assert info.pwm_pct == 20.0 and info.flags & Flags.PWM_FRESH
    info = host.run(10)                     # 0.1 s without PWM frames: still fresh at the edge
    info = host.run(2)
    assert info.pwm_pct == 0.0 and not info.flags & Flags.PWM_FRESH
    assert info.x_pct > x0 + 0.1
    # STOP: PWM frames are ignored
    host.send('STOP')
    host.send('PWM', 20.0)
    info = host.run(2)
    assert info.pwm_pct == 0.0 and not info.flags & Flags.CONNECTED


def test_leaving_the_limits_stops_the_motor_and_latches_until_start(host):
    arm(host)
    for _ in range(200):                    # push until the pole falls past 36 deg
        host.send('PWM', 30.0)
        info = host.run()
        if not info.flags & Flags.ABLE:
            break
    assert not info.flags & Flags.ABLE and info.flags & Flags.LIMIT_TRIP
    assert abs(info.theta_pct) > 20.0 or info.x_pct > 95.0
    info = host.run()
    assert info.pwm_pct == 0.0
    host.emu.sim.reset([0.433, 0.0, 0.0, 0.0])   # the user puts the pole back up by hand
    host.send('PWM', 30.0)
    info = host.run(2)
    assert info.flags & Flags.ABLE and info.flags & Flags.LIMIT_TRIP and info.pwm_pct == 0.0
    host.send('START')                       # re-armed
    host.send('PWM', 30.0)
    info = host.run(2)
    assert info.pwm_pct == 30.0 and not info.flags & Flags.LIMIT_TRIP


@pytest.mark.parametrize('host', [[0.433, 0.0, math.radians(2.0), 0.0]], indirect=True)
def test_onboard_cascade_balances_and_tracks_the_setpoint(host):
    arm(host)
    host.send('SPX', 60.0)
    host.send('CTRL', 1)
    host.run(600)
    infos = host.infos()[-100:]
    assert all(i.flags & Flags.CONTROL_ON for i in infos)
    assert max(abs(i.theta_pct) for i in infos) < 1.0
    assert np.mean([i.x_pct for i in infos]) == pytest.approx(60.0, abs=1.5)
    host.send('CTRL', 0)
    assert not host.run(2).flags & Flags.CONTROL_ON


@pytest.mark.parametrize('host', [[0.3, 0.0, math.pi, 0.0]], indirect=True)
def test_goto_moves_the_cart_to_a_position(host):
    arm(host)
    host.send('POSX', 60.0)
    info = host.run(2)
    assert info.flags & Flags.MANUAL
    for _ in range(600):
        info = host.run()
        if not info.flags & Flags.MANUAL:
            break
    assert info.x_pct == pytest.approx(60.0, abs=0.6)


def test_fault_injection_garbage_truncation_drops_and_mute(host):
    host.run(3)
    host.emu.inject(b'\x00\xff<<garbage')
    host.emu.truncate_info(1)
    host.run(2)
    host.emu.drop_info(3)
    host.run(4)
    seqs = [i.seq for i in host.infos()]
    assert seqs == [0, 1, 2, 4, 8]          # 3 truncated, 5-7 dropped
    assert host.parser.malformed >= 2 and host.parser.skipped_bytes >= 2
    host.emu.mute(0.045)        # 5 cycles
    n = len(host.infos())
    host.run(5)
    assert len(host.infos()) == n
    host.run(2)
    assert len(host.infos()) == n + 2


def test_serial_link_reconnects_and_delivers_frames():
    emu = FirmwareEmulator('utfpr2022')
    got, connects = [], []
    link = SerialLink(got.append, lambda: connects.append(1), port='', reconnect_period=0.1)
    try:
        assert link.state == NO_PORT
        link.start()
        assert not link.send('STOP')
        link.configure(port='/nonexistent/tty')
        time.sleep(0.3)
        assert link.state == CLOSED and 'cannot open' in link.error
        link.configure(port=emu.port)
        deadline = time.monotonic() + 5
        while link.state != OPEN and time.monotonic() < deadline:
            time.sleep(0.01)
        assert link.state == OPEN and connects == [1]
        assert link.send('START')
        emu.start()
        deadline = time.monotonic() + 5
        while sum(f.command == 'INFO' for f in got) < 10 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert got[0] == Frame('VER', (PROTOCOL_VERSION,))
        assert sum(f.command == 'INFO' for f in got) >= 10
        assert ('START' in [f.command for _, f in emu.received])
    finally:
        link.stop()
        emu.close()


def test_safety_trips_on_sensor_loss_and_zeroes_stale_commands():
    s = BridgeSafety(sensor_timeout=0.1, command_timeout=0.2)
    s.watch(0.0)
    s.on_info(0.0)
    s.arm(0.0)
    assert s.check(0.05) == []
    s.on_command(0.05)
    assert s.check(0.2) == [SENSOR_LOST] and not s.armed and s.tripped
    s.on_info(0.3)
    assert s.check(0.31) == [SENSOR_BACK] and not s.armed       # stays off until enable
    s.arm(0.4)
    s.on_command(0.4)
    s.on_info(0.55)
    assert s.check(0.55) == []
    s.on_info(0.65)
    assert s.check(0.65) == [COMMAND_STALE]
    s.on_info(0.7)
    assert s.check(0.7) == [] and s.armed                        # once per outage


def test_random_fault_rates_garble_and_drop_but_never_corrupt_a_frame():
    h = Host(FirmwareEmulator('utfpr2022', garbage_rate=1.0, drop_rate=0.3, seed=4))
    try:
        h.run(200)
        seqs = [i.seq for i in h.infos()]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
        assert 100 < len(seqs) < 180                     # about 30 % dropped
        assert h.parser.malformed + h.parser.skipped_bytes > 200
        assert all(i.t_ms == 10 * i.seq for i in h.infos())
    finally:
        h.close()
