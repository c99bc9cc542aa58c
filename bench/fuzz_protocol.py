"""Fuzz the serial protocol v2 with hypothesis: >= 1e5 examples over the properties of
pend_bridge.fuzz (round trip through garbage and chunking, single-byte corruption caught by the
CRC, bounded error counters, the parser equal to its byte-wise reference, an encoder that never
makes a frame the receiver drops).

    python bench/fuzz_protocol.py [--examples N]    (N per property; default 25000 x 5 = 1.25e5)

Prints examples per second per property and the ratio to the parser's throughput on clean frames
measured in the same process (the baseline). Fails (exit 1) on the first falsified property,
printing the shrunk counterexample.
"""
import argparse
import sys
import time

from hypothesis import HealthCheck, given, settings

from pend_bridge.fuzz import PROPERTIES
from pend_bridge.protocol import Frame, FrameParser


def baseline(n=20000):
    """Frames per second the parser decodes from a clean stream (same process, same machine)."""
    data = Frame('INFO', (1, 10, 50.0, 0.5, 10.0, 50.0, 53)).encode() * n
    p = FrameParser()
    t = time.perf_counter()
    assert len(p.feed(data)) == n
    return n / (time.perf_counter() - t)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--examples', type=int, default=25000, help='examples per property')
    args = ap.parse_args(argv)
    base = baseline()
    print(f'baseline: parser decodes {base:,.0f} clean INFO frames/s')
    total = 0
    for name, strategy, check in PROPERTIES:
        count = [0]

        def make(check):
            def counted(case):
                count[0] += 1
                check(case)
            return counted
        counted = make(check)
        run = settings(max_examples=args.examples, derandomize=False, deadline=None,
                       database=None, suppress_health_check=list(HealthCheck))(
            given(strategy)(counted))
        t = time.perf_counter()
        try:
            run()
        except AssertionError as exc:
            print(f'{name}: FALSIFIED after {count[0]} examples: {exc}')
            return 1
        dt = time.perf_counter() - t
        total += count[0]
        rate = count[0] / dt
        print(f'{name:12s} {count[0]:7d} examples in {dt:6.1f} s  {rate:8.0f}/s  '
              f'({rate / base:.4f} x baseline frames/s)')
    print(f'total: {total} examples, no property falsified')
    return 0


if __name__ == '__main__':
    sys.exit(main())
