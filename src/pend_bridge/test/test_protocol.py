"""Protocol v2: CRC, encode/decode, the streaming parser under chunking, malformed input and garbage."""
import math

import numpy as np
import pytest

from pend_bridge.kinematics import InfoToJoint, wrap_pct
from pend_bridge.protocol import (COMMANDS, MAX_FRAME_LEN, PROTOCOL_VERSION, REASONS, Flags,
                                  Frame, FrameError, FrameParser, Info, crc16, crc16_table, decode, encode,
                                  flag_names)
from pend_plant import units

SAMPLES = [
    Frame('START'), Frame('STOP'), Frame('VER'), Frame('VER', (PROTOCOL_VERSION,)),
    Frame('SETX'), Frame('SET0'), Frame('SPX', (35.5,)), Frame('POSX', (80.25,)),
    Frame('FAN_SPD', (40,)), Frame('PWM', (-12.5,)), Frame('CTRL', (1,)),
    Frame('GAIN', (-95.7, -445.0, -1.27, 0.01, 0.088, 0.008, 0.078, 0.25)),
    Frame('INFO', (7, 70, 49.875, -3.125, 12.5, 50.0, 53)), Frame('HB'), Frame('RESET'),
]


def crc(body):
    """A v2 frame body: ``body*CRC``."""
    return f'{body}*{crc16(body.encode()):04X}'


def stream():
    return b''.join(f.encode() + b'\r\n' for f in SAMPLES)


def test_every_command_round_trips():
    assert {f.command for f in SAMPLES} == set(COMMANDS)
    for frame in SAMPLES:
        data = frame.encode()
        assert data.startswith(b'<') and data.endswith(b'>')
        assert decode(data[1:-1]) == frame
    assert crc16(b'123456789') == 0x29B1                 # CRC-16/CCITT-FALSE check value
    assert crc16_table(b'123456789') == 0x29B1
    rng = np.random.default_rng(3)                       # binascii's CRC is the table's
    for n in list(range(0, 140)) + [1000]:
        data = bytes(rng.integers(0, 256, n, dtype=np.uint8))
        assert crc16(data) == crc16_table(data), n
    assert encode('PWM', 10) == b'<PWM#10.00*F070>'
    assert encode('START') == f'<{crc("START")}>'.encode()
    assert encode('INFO', 1, 2, 3.14159, 0, 0, 50, 5) == f'<{crc("INFO#1,2,3.142,0.000,0.00,50.00,5")}>'.encode()
    assert encode('PWM', 10, version=1) == b'<PWM#10.00>'


def test_a_flipped_digit_is_caught_by_the_crc():
    good = encode('PWM', 10.0)
    assert decode(good[1:-1]) == Frame('PWM', (10.0,))
    for i in range(1, len(good) - 1):       # every single-character corruption of the body
        for repl in b'0123456789.#*,-ABCDEF':
            bad = bytearray(good)
            if bad[i] == repl:
                continue
            bad[i] = repl
            with pytest.raises(FrameError):
                decode(bytes(bad[1:-1]))
    with pytest.raises(FrameError) as err:
        decode('PWM#90.00*F070')               # v1 decoded this as a valid 90 %
    assert err.value.reason == 'crc'
    with pytest.raises(FrameError) as err:
        decode('PWM#10.00')
    assert err.value.reason == 'no_crc'
    # negotiation: VER is read without a CRC, so a v1 firmware is recognised and refused by name
    assert decode('VER#1') == Frame('VER', (1,))
    assert decode('PWM#10.00', version=1) == Frame('PWM', (10.0,))


def test_encode_refuses_what_the_receiver_would_drop():
    with pytest.raises(FrameError, match='outside'):
        encode('GAIN', 1e12, 0, 0, 0.01, 0, 0, 0, 0.25)
    with pytest.raises(FrameError, match='outside'):
        encode('GAIN', 1, 0, 0, 0.00004, 0, 0, 0, 0.25)       # 0.0000 on the wire
    with pytest.raises(FrameError, match='outside'):
        encode('INFO', 1, 2, 1e9, 0, 0, 50, 5)
    with pytest.raises(FrameError, match='outside'):
        encode('INFO', 1, 2, 50, 0, 0, 500, 5)
    longest = encode('GAIN', *[-9999.9999] * 3 + [99.9999] + [9999.9999] * 3 + [99.9999])
    assert len(longest) - 2 <= MAX_FRAME_LEN


@pytest.mark.parametrize('command, values, why', [
    ('PWM', (), 'takes 1'), ('PWM', (150.0,), 'outside'), ('PWM', (math.nan,), 'not finite'),
    ('CTRL', (0.5,), 'integer'), ('NOPE', (), 'unknown'), ('START', (1,), 'takes 0'),
])
def test_encode_refuses_bad_values(command, values, why):
    with pytest.raises(FrameError, match=why):
        encode(command, *values)


@pytest.mark.parametrize('body, why, reason', [
    ('PWM#abc', 'not a number', 'field_value'), ('PWM#nan', 'not a number', 'field_value'),
    ('PWM#1,2', 'needs 1', 'field_count'), ('INFO#1,2,3', 'needs 7', 'field_count'),
    ('HELLO', 'unknown', 'unknown_command'), ('pwm#1', 'bad command', 'syntax'),
    ('', 'bad command', 'syntax'), ('INFO#1.5,2,3,4,5,6,7', 'not an integer', 'field_value'),
    ('INFO#1,2,3,4,5,6,99999', 'outside', 'field_value'),
    ('PWM#1e999', 'not finite', 'field_value'), ('GAIN#1,2,3,0,1,2,3,4', 'outside', 'field_value'),
])
def test_decode_says_why_a_frame_is_malformed(body, why, reason):
    with pytest.raises(FrameError, match=why) as err:
        decode(crc(body))
    assert err.value.reason == reason
    with pytest.raises(FrameError, match='non-ASCII'):
        decode(b'PWM#\xff')


def test_parser_gives_the_same_frames_for_every_split_point():
    data = stream()
    for cut in range(len(data) + 1):
        p = FrameParser()
        frames = p.feed(data[:cut]) + p.feed(data[cut:])
        assert frames == SAMPLES, cut
        assert p.malformed == 0 and p.skipped_bytes == 0
    p = FrameParser()   # byte by byte
    assert [f for b in data for f in p.feed(bytes([b]))] == SAMPLES
    p = FrameParser()   # the reference parser
    assert p.feed_bytewise(data) == SAMPLES


def test_malformed_frames_are_counted_and_skipped_keeping_the_good_ones():
    good = [Frame('PWM', (1.0,)), Frame('STOP'), Frame('SPX', (20.0,))]
    data = (b'noise' + good[0].encode() + f'<{crc("PWM#x")}>'.encode() + b'<INFO#1,2'
            + good[1].encode() + f'<{crc("BOGUS#1")}>'.encode() + b'<' + b'A' * (MAX_FRAME_LEN + 10)
            + b'>' + b'>>' + good[2].encode() + f'<{crc("PWM#1,2")}>'.encode())
    for step, feed in ((7, FrameParser.feed), (1, FrameParser.feed), (len(data), FrameParser.feed),
                       (7, FrameParser.feed_bytewise)):
        p = FrameParser()
        frames = []
        for i in range(0, len(data), step):
            frames += feed(p, data[i:i + step])
        assert frames == good, step
        # PWM#x, truncated INFO, BOGUS, over-long, PWM with two fields
        assert p.malformed == 5
        assert p.frames == 3
        # skipped outside frames: 'noise', the 10 extra A's, their '>' and '>>'
        assert p.skipped_bytes == len(b'noise') + 10 + 1 + 2
        assert 'needs 1' in p.last_error
        assert p.errors['truncated'] == 1 and p.errors['too_long'] == 1
        assert p.errors['field_value'] == 1 and p.errors['field_count'] == 1
        assert p.errors['unknown_command'] == 1


def test_error_counters_stay_bounded_on_a_noisy_line():
    rng = np.random.default_rng(11)
    p = FrameParser()
    for _ in range(300):     # random frames with random content: one key per reason, no more
        body = bytes(rng.integers(32, 127, int(rng.integers(0, 40)), dtype=np.uint8))
        p.feed(b'<' + body + b'>')
    assert set(p.errors) == set(REASONS)
    assert sum(p.errors.values()) == p.malformed > 250


def test_random_garbage_between_frames_never_loses_a_good_frame():
    rng = np.random.default_rng(7)
    expected, data = [], bytearray()
    for k in range(400):
        if rng.random() < 0.5:
            data += rng.integers(0, 256, int(rng.integers(1, 60)), dtype=np.uint8).tobytes()
        f = Frame('INFO', (k, 10 * k, round(rng.uniform(0, 100), 3),
                           round(rng.uniform(-100, 100), 3), round(rng.uniform(-100, 100), 2),
                           50.0, int(rng.integers(0, 512))))
        expected.append(f)
        data += f.encode()
    p = FrameParser()
    frames = []
    pos = 0
    while pos < len(data):
        n = int(rng.integers(1, 50))
        frames += p.feed(bytes(data[pos:pos + n]))
        pos += n
    assert frames == expected
    assert p.malformed + p.skipped_bytes > 0


def test_pure_garbage_never_raises():
    rng = np.random.default_rng(3)
    p = FrameParser()
    for _ in range(200):
        p.feed(rng.integers(0, 256, 256, dtype=np.uint8).tobytes())
    p.feed(b'<' + bytes(range(256)) + b'>')
    assert p.feed(encode('STOP')) == [Frame('STOP')]


def test_info_fields_and_flags():
    info = Info.from_frame(decode(crc('INFO#5,50,25.000,10.000,-3.50,60.00,53')))
    assert info.flags == Flags.CONNECTED | Flags.ABLE | Flags.REF_X | Flags.REF_THETA
    assert flag_names(info.flags) == ['CONNECTED', 'ABLE', 'REF_X', 'REF_THETA']
    assert Info.from_frame(decode(info.encode()[1:-1])) == info
    with pytest.raises(FrameError):
        Info.from_frame(Frame('STOP'))


def test_info_to_joint_state_in_si_with_backward_differences():
    conv = InfoToJoint(rail_length=0.866)
    a = conv.update(Info(0, 1000, 50.0, 10.0, 5.0, 40.0, Flags(0)))
    assert a.x == pytest.approx(0.433)
    assert a.theta == pytest.approx(math.radians(18.0))
    assert a.xdot == 0.0 and a.thetadot == 0.0           # first sample: no difference yet
    assert a.setpoint == pytest.approx(float(units.cart_pct_to_m(40.0)))
    b = conv.update(Info(1, 1010, 51.0, 9.0, 5.0, 40.0, Flags(0)))
    assert b.xdot == pytest.approx(0.00866 / 0.01)
    assert b.thetadot == pytest.approx(-math.radians(1.8) / 0.01)
    # a frame lost: the difference spans the real 20 ms, the drop is counted
    c = conv.update(Info(3, 1030, 53.0, 9.0, 0.0, 40.0, Flags(0)))
    assert c.xdot == pytest.approx(2 * 0.00866 / 0.02) and c.dropped == 1
    # the pole swings through the bottom: +99.5 % -> -99.5 % is 1 % of 180 deg, not -199 %
    conv.update(Info(4, 1040, 53.0, 99.5, 0.0, 40.0, Flags(0)))
    d = conv.update(Info(5, 1050, 53.0, -99.5, 0.0, 40.0, Flags(0)))
    assert d.thetadot == pytest.approx(math.radians(1.8) / 0.01)
    assert d.theta == pytest.approx(-math.pi * 0.995)
    # after a long silence velocities restart at 0
    e = conv.update(Info(6, 3050, 60.0, -99.5, 0.0, 40.0, Flags(0)))
    assert e.xdot == 0.0 and conv.dropped == 1
    assert wrap_pct(100.0) == -100.0 and wrap_pct(-150.0) == 50.0


def test_firmware_clock_slews_to_a_faster_frame_instead_of_stepping_the_stamps():
    """A loaded host queues every frame of the first second for 7-9 ms, then frames come through in
    0.3-2 ms (the emulator through the bridge): the stamps keep the grid spacing within 0.5 % of Ts
    all along, and lie within 1 ms of the fastest delivery after 10 s."""
    from pend_bridge.kinematics import FirmwareClock
    rng = np.random.default_rng(5)
    clock = FirmwareClock()
    stamps, truth = [], []
    for k in range(1500):
        t_ms = 10 * k
        true = 50.0 + t_ms * 1e-3
        delay = (0.007 + rng.uniform(0, 0.002)) if k < 100 else (0.0003 + rng.uniform(0, 0.0017))
        s, lat = clock.update(t_ms, true + delay)
        assert lat >= 0.0
        stamps.append(s)
        truth.append(true)
    d = np.diff(stamps)
    assert np.all(np.abs(d - 0.01) < 0.005 * 0.01), d[np.argmax(np.abs(d - 0.01))]
    err = np.array(stamps) - np.array(truth)
    assert np.all(np.abs(err[1000:] - 0.0003) < 0.001)


def test_firmware_clock_that_does_not_follow_the_host_keeps_the_firmware_time():
    """follow=False: an emulator in lockstep running at 70 % of real time, with host stalls: the
    stamps are the firmware times plus the first frame's delay, never re-anchored."""
    from pend_bridge.kinematics import FirmwareClock
    clock = FirmwareClock(follow=False)
    out = []
    for k in range(2000):
        host = 7.0 + 10 * k * 1e-3 / 0.7 + (0.2 if k % 300 == 5 else 0.0)
        s, lat = clock.update(10 * k, host + 0.001)
        out.append(s - 10 * k * 1e-3)
        assert lat >= 0.0
    assert np.allclose(out, out[0]) and clock.reanchors == 0


def test_firmware_clock_stamps_on_the_firmware_grid_through_jitter_drift_and_slips():
    from pend_bridge.kinematics import FirmwareClock
    rng = np.random.default_rng(2)
    clock = FirmwareClock()
    host0, drift = 1000.0, 200e-6                 # the firmware clock runs 200 ppm slow
    stamps, lat = [], []
    for k in range(3000):                          # 30 s at 100 Hz
        t_ms = 10 * k
        true = host0 + t_ms * 1e-3 * (1 + drift)
        delay = 0.001 + rng.exponential(0.002) + (0.3 if k % 500 == 7 else 0.0)  # host stalls
        s, l = clock.update(t_ms, true + delay)
        stamps.append(s - true)
        lat.append(l)
    err = np.array(stamps[600:])
    assert np.all(err > 0.0) and np.all(err < 0.003)          # within the smallest delays
    assert np.all(np.array(lat) >= 0.0) and clock.reanchors == 0
    # the firmware's clock stops for 2 s (a stalled board or emulator) and goes on: re-anchored
    for k in range(3000, 3200):
        true = host0 + 10 * k * 1e-3 * (1 + drift) + 2.0
        s, _ = clock.update(10 * k, true + 0.001)
    assert clock.reanchors == 1 and abs(s - true) < 0.003
    # t_ms wraps at 2^32 ms: no jump
    c = FirmwareClock()
    a, _ = c.update(2 ** 32 - 10, 5.0)
    b, _ = c.update(0, 5.01)
    assert b - a == pytest.approx(0.01)
