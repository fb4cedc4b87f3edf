# SPDX-License-Identifier: Apache-2.0
"""
Two versions of ``model.py`` in one process, interleaved: what a change to the model costs.

``python -m benchmarks.ab_model BEFORE.py AFTER.py`` (for example
``git show 4d99e22:ujoint_ros/model.py > /tmp/model_before.py`` and ``ujoint_ros/model.py``)
imports both files and times, in alternating runs (A then B, then B then A, ...):
``CardanJoint.solve`` on one float sample with torque and ``check=False`` (the node's call),
``output_state`` likewise, and ``solve`` over 2e5 samples with torque into reused outputs
(``out=``, as the replay calls it). Prints, per case, the medians and the median of the
per-pair ratios after / before (for the arrays: throughput after / before), and the
bytecodes one float call executes (``sys.settrace``), a figure no busy machine moves.
"""

import argparse
import importlib.util
import sys
import timeit

from benchmarks.pairing import alternate, compare
import numpy as np


def load(name, path):
    """Import the model file at ``path`` as module ``name``."""
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def opcodes(function):
    """Return the bytecodes one call of ``function`` executes."""
    count = [0]

    def local(frame, event, arg):
        if event == 'opcode':
            count[0] += 1
        return local

    def start(frame, event, arg):
        frame.f_trace_opcodes = True
        return local

    function()
    sys.settrace(start)
    function()
    sys.settrace(None)
    return count[0]


def paired(a, b, pairs, measure, best=min):
    """
    Return (median a, median b, median of b / a, best b / best a) over alternating runs.

    ``best`` is ``min`` for times and ``max`` for rates: the run least disturbed by the rest of
    a busy machine, the other estimate of what the code itself costs.
    """
    runs = alternate(lambda side, run: measure((a, b)[side]), pairs, (0, 1))
    pair = compare(runs[0], runs[1], best)
    return pair['baseline'], pair['subject'], pair['ratio'], pair['best_ratio']


def main(argv=None):
    """Time both models alternately; print one line per case."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('before')
    parser.add_argument('after')
    parser.add_argument('--pairs', type=int, default=200)
    args = parser.parse_args(argv)
    modules = [load(f'model_{k}', path) for k, path in enumerate((args.before, args.after))]
    joints = [m.CardanJoint(0.5235987755982988, 0.0, (2e-4, 3.8e-4, 2e-4)) for m in modules]
    number = 500
    for name, make in (
            ('solve, one float sample, torque, check=False (us)',
             lambda j: lambda: j.solve(0.3, 10.0, 0.1, 1.5, check=False)),
            ('output_state, one float sample, torque (us)',
             lambda j: lambda: j.output_state(0.3, 10.0, 0.1, 1.5, check=False))):
        calls = [make(j) for j in joints]
        before, after, ratio, fastest = paired(
            *calls, args.pairs, lambda f: timeit.timeit(f, number=number) / number * 1e6)
        print(f'{name}: before {before:.3f}, after {after:.3f}, after / before {ratio:.3f} '
              f'(fastest runs: {fastest:.3f}); bytecodes {opcodes(calls[0])} -> '
              f'{opcodes(calls[1])}')
    rng = np.random.default_rng(1)
    count = 200_000
    arrays = (rng.uniform(-50, 50, count), rng.uniform(-20, 20, count),
              rng.uniform(-200, 200, count), rng.uniform(-10, 10, count))
    outs = [m.empty_solution(count) for m in modules]
    calls = [lambda j=j, o=o: j.solve(*arrays, check=False, out=o) for j, o in zip(joints, outs)]
    before, after, ratio, fastest = paired(
        *calls, max(args.pairs // 6, 3), lambda f: count / timeit.timeit(f, number=1) / 1e6, max)
    print(f'solve, 2e5 samples, torque, out= (M samples/s): before {before:.3f}, after '
          f'{after:.3f}, after / before {ratio:.3f} (fastest runs: {fastest:.3f})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
