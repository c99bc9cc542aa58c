"""Property-based fuzzing of the protocol (hypothesis): the strategies and the properties.

Shared by the fast slice in ``test/test_protocol_fuzz.py`` and the long run in
``bench/fuzz_protocol.py`` (>= 1e5 examples), so both check exactly the same properties:

* :func:`check_round_trip` - every valid frame, encoded, with arbitrary garbage between frames,
  fed in arbitrary chunks, comes out of the parser unchanged and in order; nothing else comes out
  but (harmless, CRC-free) ``VER`` frames that the garbage may spell.
* :func:`check_corruption` - any single byte changed inside a frame never yields a frame other
  than the original or a ``VER``: the CRC catches it; the frames after it are not lost.
* :func:`check_garbage` - arbitrary bytes never raise; the error counters stay keyed by
  :data:`~pend_bridge.protocol.REASONS` and add up to ``malformed``.
* :func:`check_same_as_bytewise` - any mix of frames, corrupted frames, stray ``<`` / ``>``,
  over-long bodies and garbage, cut anywhere: :meth:`FrameParser.feed` (runs of bytes at a time)
  gives the frames and counters :meth:`FrameParser.feed_bytewise` (one byte at a time) gives.
* :func:`check_encode` - arbitrary values (huge, NaN, negative) either encode to a frame the
  parser accepts back, or raise FrameError: the encoder never makes a frame the receiver drops.
"""
import math

from hypothesis import strategies as st

from .protocol import (COMMANDS, MAX_FRAME_LEN, REASONS, Frame, FrameError, FrameParser, decode,
                       encode)


def _value(field):
    if field.kind == 'int':
        lo = int(max(field.lo, -2 ** 40))
        hi = int(min(field.hi, 2 ** 40))
        return st.integers(lo, hi)
    lo = max(field.lo, -1e6)
    hi = min(field.hi, 1e6)
    scale = 10 ** field.decimals
    # values on the wire's grid: what a decoded frame holds
    return st.integers(math.ceil(lo * scale), math.floor(hi * scale)).map(lambda k: k / scale)


@st.composite
def frames(draw):
    """A valid Frame of any command."""
    spec = COMMANDS[draw(st.sampled_from(sorted(COMMANDS)))]
    if spec.name == 'VER' and draw(st.booleans()):
        return Frame('VER', ())
    return Frame(spec.name, tuple(draw(_value(f)) for f in spec.fields))


def _chunks(draw, data):
    out, pos = [], 0
    while pos < len(data):
        n = draw(st.integers(1, 64))
        out.append(data[pos:pos + n])
        pos += n
    return out


@st.composite
def streams(draw):
    """(frames, byte chunks): frames encoded with garbage between them, cut anywhere."""
    fs = draw(st.lists(frames(), min_size=1, max_size=8))
    data = bytearray()
    for f in fs:
        data += draw(st.binary(max_size=40))
        data += f.encode()
    data += draw(st.binary(max_size=10))
    return fs, _chunks(draw, bytes(data))


def check_round_trip(case):
    fs, chunks = case
    p = FrameParser()
    got = [g for c in chunks for g in p.feed(c)]
    want, rest = list(fs), []
    for g in got:
        if want and g == want[0]:
            want.pop(0)
        else:
            rest.append(g)
    assert not want, f'lost frames {want}'
    assert all(g.command == 'VER' for g in rest), rest


@st.composite
def corruptions(draw):
    """(original frame, corrupted bytes, a good frame after it)."""
    f = draw(frames())
    data = bytearray(f.encode())
    i = draw(st.integers(1, len(data) - 2))
    new = draw(st.integers(0, 255).filter(lambda b: b != data[i]))
    data[i] = new
    return f, bytes(data), draw(frames())


def check_corruption(case):
    f, data, after = case
    p = FrameParser()
    got = p.feed(data) + p.feed(after.encode())
    assert got and got[-1] == after, got
    assert all(g == f or g.command == 'VER' for g in got[:-1]), got


def check_garbage(data):
    p = FrameParser()
    p.feed(data)
    assert set(p.errors) == set(REASONS)
    assert sum(p.errors.values()) == p.malformed


@st.composite
def mixed_streams(draw):
    """Byte chunks of frames, frames with a byte changed, delimiters, long runs and garbage."""
    parts = []
    for _ in range(draw(st.integers(1, 10))):
        kind = draw(st.sampled_from(['frame', 'corrupt', 'garbage', 'delims', 'long']))
        if kind == 'frame':
            parts.append(draw(frames()).encode() + draw(st.sampled_from([b'', b'\r\n', b' '])))
        elif kind == 'corrupt':
            parts.append(draw(corruptions())[1])
        elif kind == 'garbage':
            parts.append(draw(st.binary(max_size=40)))
        elif kind == 'delims':
            parts.append(bytes(draw(st.lists(st.sampled_from(b'<>\r\n \tA*#,'), max_size=12))))
        else:                  # around the body limit: MAX_FRAME_LEN - 2 ... + 2 bytes, maybe closed
            n = MAX_FRAME_LEN + draw(st.integers(-2, 2))
            parts.append(b'<' + b'A' * n + draw(st.sampled_from([b'', b'>', b'<'])))
    return _chunks(draw, b''.join(parts))


def check_same_as_bytewise(chunks):
    fast, ref = FrameParser(), FrameParser()
    for c in chunks:
        assert fast.feed(c) == ref.feed_bytewise(c), c
        assert (fast.frames, fast.malformed, fast.skipped_bytes, fast.errors, fast.last_error,
                fast._in_frame, bytes(fast._buf)) == (ref.frames, ref.malformed, ref.skipped_bytes,
                                                      ref.errors, ref.last_error, ref._in_frame,
                                                      bytes(ref._buf)), c


@st.composite
def raw_values(draw):
    spec = COMMANDS[draw(st.sampled_from(sorted(COMMANDS)))]
    n = len(spec.fields) + draw(st.sampled_from([0, 0, 0, -1, 1]))
    vals = draw(st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                                   st.integers(-2 ** 40, 2 ** 40)),
                         min_size=max(n, 0), max_size=max(n, 0)))
    return spec.name, vals


def check_encode(case):
    name, vals = case
    try:
        data = encode(name, *vals)
    except FrameError:
        return
    assert data[0:1] == b'<' and data[-1:] == b'>' and len(data) - 2 <= MAX_FRAME_LEN
    assert decode(data[1:-1]).command == name


PROPERTIES = (
    ('round_trip', streams(), check_round_trip),
    ('corruption', corruptions(), check_corruption),
    ('garbage', st.binary(max_size=300), check_garbage),
    ('vs_bytewise', mixed_streams(), check_same_as_bytewise),
    ('encode', raw_values(), check_encode),
)
"""(name, strategy, check) of every property."""
