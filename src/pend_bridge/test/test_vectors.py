"""The shared golden frames (firmware/test_vectors.txt) through the Python protocol and through the
emulator's own parser: the C++ firmware (test_firmware.py), the protocol module and the emulator
are held to the same file, so they cannot drift apart."""
from pathlib import Path

import pytest

from pend_bridge.emulator import FirmwareEmulator
from pend_bridge.protocol import Frame, FrameParser, crc16, encode

VECTORS = Path(__file__).resolve().parents[1] / 'firmware' / 'test_vectors.txt'


def cases():
    for line in VECTORS.read_text().splitlines():
        if line.strip() and not line.startswith('#'):
            yield line.split()


def values(command, texts):
    return tuple(int(t) if command in ('VER', 'FAN_SPD', 'CTRL') or (command == 'INFO' and i in (0, 1, 6))
                 else float(t) for i, t in enumerate(texts))


def test_the_protocol_module_meets_every_vector():
    n = 0
    for kind, text, *rest in cases():
        n += 1
        if kind == 'crc':
            assert f'{crc16(text.encode()):04X}' == rest[0], text
            continue
        p = FrameParser()
        got = p.feed(text.encode())
        if kind == 'bad':
            assert not got and p.errors[rest[0]] == 1 and p.malformed == 1, (text, p.errors)
            continue
        frame = Frame(rest[0], values(rest[0], rest[1:]))
        assert got == [frame], text
        if kind == 'good':
            assert encode(frame.command, *frame.values).decode() == text
    assert n > 50


def test_the_emulator_parses_the_vectors_as_the_firmware_does():
    emu = FirmwareEmulator('utfpr2022')
    try:
        for kind, text, *rest in cases():
            if kind == 'crc':
                continue
            emu._parser.discard_partial()
            got = emu._parser.feed(text.encode())
            assert bool(got) == (kind != 'bad'), text
            if got:
                assert got[0].command == rest[0]
    finally:
        emu.close()


@pytest.mark.parametrize('frame', ['<PWM#90.00*F070>'])
def test_the_issue_example_is_refused(frame):
    assert FrameParser().feed(frame.encode()) == []
