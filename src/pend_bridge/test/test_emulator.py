"""The firmware emulator on a real pty, driven through pyserial; the serial link and safety core."""
import math
import time

import numpy as np
import pytest
import serial

from pend_bridge.emulator import FirmwareEmulator
from pend_bridge.link import CLOSED, NO_PORT, OPEN, SerialLink
from pend_bridge.protocol import (HEARTBEAT_TIMEOUT, PROTOCOL_VERSION, Flags, Frame, FrameParser,
                                  Info, encode)
from pend_bridge.safety import COMMAND_STALE, SENSOR_BACK, SENSOR_LOST, BridgeSafety
from pend_plant import units


class Host:
    """The test's end of the pty: pyserial, a parser, and the emulator stepped by hand."""

    def __init__(self, emu, heartbeat=True):
        self.emu = emu
        self.heartbeat = heartbeat      # an HB per cycle, as serial_bridge keeps the link alive
        self.ser = serial.Serial(emu.port, 115200, timeout=0)
        self.parser = FrameParser()
        self.frames = []

    def send(self, *frame):
        self.ser.write(encode(*frame))

    def run(self, steps=1):
        for _ in range(steps):
            if self.heartbeat:
                self.send('HB')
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


def test_leaving_the_limits_stops_the_motor_and_latches_until_reset(host):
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
    host.send('START')                       # START does not clear a limit trip (v1 did)
    host.send('PWM', 30.0)
    info = host.run(2)
    assert info.pwm_pct == 0.0 and info.flags & Flags.LIMIT_TRIP
    host.send('RESET')                       # only an explicit reset does
    host.send('PWM', 30.0)
    info = host.run(2)
    assert info.pwm_pct == 30.0 and not info.flags & Flags.LIMIT_TRIP


@pytest.mark.parametrize('host', [[0.433, 0.0, math.radians(2.0), 0.0]], indirect=True)
@pytest.mark.parametrize('motion', ['pwm', 'ctrl', 'posx'])
def test_without_the_host_heartbeat_every_motion_stops(host, motion):
    arm(host)
    host.send(*{'pwm': ('PWM', 5.0), 'ctrl': ('CTRL', 1), 'posx': ('POSX', 80.0)}[motion])
    for _ in range(20):                      # moving, with heartbeats (and PWM kept fresh)
        if motion == 'pwm':
            host.send('PWM', 5.0)
        info = host.run()
    assert info.pwm_pct != 0.0 and info.flags & Flags.CONNECTED
    host.heartbeat = False                   # the host dies: not a byte more
    n = len(host.infos())
    host.run(60)
    infos = host.infos()[n:]
    stopped = [k for k, i in enumerate(infos) if i.pwm_pct == 0.0]
    limit = round(HEARTBEAT_TIMEOUT / host.emu.Ts) + 1            # (+1 cycle)
    assert stopped and (stopped[0] <= limit if motion != 'pwm' else stopped[0] <= 11)
    assert all(i.pwm_pct == 0.0 for i in infos[stopped[0]:])
    last = infos[-1]
    assert last.flags & Flags.HOST_LOST and not last.flags & (Flags.CONNECTED | Flags.CONTROL_ON
                                                              | Flags.MANUAL)
    host.heartbeat = True                    # the host is back: nothing moves until RESET + START
    host.emu.sim.reset([0.433, 0.0, 0.0, 0.0])   # (and the pole back up by hand)
    host.send('START')
    host.send('PWM', 20.0)
    assert host.run(2).pwm_pct == 0.0 and host.infos()[-1].flags & Flags.HOST_LOST
    host.send('RESET')
    host.send('START')
    host.send('PWM', 20.0)
    assert host.run(2).pwm_pct == 20.0


def test_a_v1_firmware_answers_without_crc():
    h = Host(FirmwareEmulator('utfpr2022', protocol=1))
    try:
        h.ser.write(b'<VER>')
        h.run(2)
        assert Frame('VER', (1,)) in h.frames          # read by a v2 parser (negotiation)
        assert not h.infos() and h.parser.errors['no_crc'] >= 1   # its INFO is refused
    finally:
        h.close()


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
    assert s.arm(0.0)[0]
    assert s.check(0.05) == []
    assert s.command(0.0, 0.05) == (0.0, '')
    assert s.check(0.2) == [SENSOR_LOST] and not s.armed and s.tripped
    s.on_info(0.3)
    assert s.check(0.31) == [SENSOR_BACK] and not s.armed       # stays off...
    ok, why = s.arm(0.35)
    assert not ok and 'call reset' in why                        # ...even on enable
    s.reset()
    assert s.arm(0.4)[0]
    assert s.command(0.0, 0.4)[0] == 0.0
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


def test_bridge_safety_second_line_of_defence():
    from pend_plant.limits import OperatingLimits
    s = BridgeSafety(u_max=70.0, limits=OperatingLimits.for_rail(0.866))
    s.watch(0.0)
    s.on_info(0.0)
    assert s.command(10.0, 0.0)[0] is None                       # not armed: nothing sent
    assert s.arm(0.0)[0]
    u, why = s.command(30.0, 0.01)                               # armed: zero first
    assert u == 0.0 and 'held at 0' in why
    assert s.command(0.5, 0.02) == (0.5, '')
    assert s.command(30.0, 0.03) == (30.0, '')
    assert s.command(100.0, 0.04)[0] == 70.0                     # clamped to u_max
    assert s.command(-100.0, 0.05)[0] == -70.0
    assert s.on_state(0.433, math.radians(30), referenced=True) is None
    assert s.on_state(0.433, math.radians(40), referenced=False) is None
    assert 'pole' in s.on_state(0.433, math.radians(40), referenced=True)
    assert s.tripped and not s.armed and s.command(10.0, 0.06)[0] is None
    s.reset()
    assert s.arm(0.1)[0] and s.command(0.0, 0.1)[0] == 0.0
    u, why = s.command(math.nan, 0.11)                           # NaN: 0 % and a trip
    assert u == 0.0 and s.tripped and 'non-finite' in why
    s.reset()
    assert s.arm(0.2)[0] and not s.on_publishers(1)
    assert s.on_publishers(2) and s.tripped and 'publish pwm_cmd' in s.reason
    assert 'cart' in BridgeSafety(limits=OperatingLimits.for_rail(0.866)).limits.violation(0.01, 0)


@pytest.mark.parametrize('lockstep', [0.0, 2.0])
def test_lockstep_pauses_the_plant_while_the_host_owes_an_answer(lockstep):
    """Real time (0): a host that stops answering for 0.4 s leaves the plant running on (about 40
    cycles, at least 10 on a loaded machine; the firmware's PWM watchdog stops the motor after
    0.1 s). Lockstep: the plant waits for the answer (a cycle or two at most), however loaded the
    machine is."""
    emu = FirmwareEmulator('utfpr2022', [0.433, 0.0, 0.0, 0.0], lockstep=lockstep)
    ser = serial.Serial(emu.port, 115200, timeout=0)
    try:
        for frame in (('START',), ('SETX',), ('SET0',)):
            ser.write(encode(*frame))
        emu.start()

        def answer(seconds):          # a host that answers every INFO with a small PWM
            end = time.monotonic() + seconds
            parser = FrameParser()
            while time.monotonic() < end:
                for f in parser.feed(ser.read(65536)):
                    if f.command == 'INFO':
                        ser.write(encode('PWM', 1.0))
                time.sleep(0.001)

        answer(0.5)
        t_before = emu.sim.t
        time.sleep(0.4)               # the host stalls
        t_stall = emu.sim.t - t_before
    finally:
        ser.close()
        emu.close()
    if lockstep:
        assert t_stall <= 0.03
    else:
        assert t_stall >= 0.1
