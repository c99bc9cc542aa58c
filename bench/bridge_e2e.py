"""The end-to-end real-plant path in real time, as a benchmark (not a test: it depends on how the
machine schedules four processes).

test/test_bridge_e2e.py runs the emulator in lockstep (host stalls pause the plant), which makes it
deterministic. This runs the same scenario with the emulator in real time, as the board runs, and
the original host-side timeouts (0.5 s), ``--trials`` times, and prints how many held and why the
others failed (a host stall of tenths of a second loses the pole or trips the firmware heartbeat,
as designed).

    python bench/bridge_e2e.py --trials 3
"""
import argparse
import os
import re
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, '..')


def trial():
    env = dict(os.environ, PEND_E2E_REALTIME='1')
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                          'test/test_bridge_e2e.py'], cwd=ROOT, env=env, capture_output=True, text=True)
    why = ''
    if res.returncode != 0:
        errors = [ln for ln in res.stdout.splitlines() if ln.startswith('E ')]
        stops = re.findall(r'motor stopped: [^;\n]*', res.stdout)
        why = (stops[0] if stops else errors[0][2:].strip() if errors else res.stdout[-300:])[:160]
    return res.returncode == 0, time.perf_counter() - t0, why


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--trials', type=int, default=3)
    args = p.parse_args(argv)
    held = 0
    for k in range(args.trials):
        ok, s, why = trial()
        held += ok
        print(f'trial {k + 1}: {"held" if ok else "failed"} ({s:.0f} s){": " + why if why else ""}', flush=True)
    print(f'real time, emulator not in lockstep: {held} of {args.trials} trials held')
    return 0


if __name__ == '__main__':
    sys.exit(main())
