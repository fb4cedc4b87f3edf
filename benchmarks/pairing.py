# SPDX-License-Identifier: Apache-2.0
"""
Paired comparisons: the one way every benchmark here sets a figure beside its baseline.

This machine's cores are shared, and a figure measured one minute moves by a factor of two
the next. So nothing is timed alone: the subject and its baseline are measured alternately in
the same process (or the same minute), the order swapped every round (a b, b a, a b, ...) so
that a drift of the machine falls on both, and what is reported is the median of the per-round
ratios, with their range. Where the order itself biases a pair (two processes started one
after the other), :func:`both_orders` runs it both ways and :func:`geometric_mean` of the two
ratios cancels the order's factor.
"""

import math
import statistics


def alternate(measure, rounds, keys=('a', 'b')):
    """
    Return ``{key: [measure(key, run), ...]}`` over ``rounds`` rounds of every key.

    Each round measures every key once, in the order of ``keys`` in even rounds and reversed in
    odd ones. ``run`` counts every call from 0 (for example for fresh input stamps).
    """
    results = {key: [] for key in keys}
    run = 0
    for index in range(rounds):
        for key in (keys if index % 2 == 0 else tuple(reversed(keys))):
            results[key].append(measure(key, run))
            run += 1
    return results


def compare(baseline, subject, best=min):
    """
    Summarize two lists measured by :func:`alternate`: ``subject`` over ``baseline``.

    Returns a dict: ``baseline`` and ``subject`` (medians), ``ratio`` (the median of the
    per-round ratios subject / baseline), ``ratio_range`` ([lowest, highest] of them) and
    ``best_ratio`` (``best`` of subject over ``best`` of baseline: ``min`` for times, ``max``
    for rates, the rounds least disturbed by the rest of the machine).
    """
    if len(baseline) != len(subject) or not baseline:
        raise ValueError(f'unpaired runs: {len(baseline)} and {len(subject)}')
    ratios = [s / b for b, s in zip(baseline, subject)]
    return {'baseline': statistics.median(baseline), 'subject': statistics.median(subject),
            'ratio': statistics.median(ratios), 'ratio_range': [min(ratios), max(ratios)],
            'best_ratio': best(subject) / best(baseline)}


def both_orders(run_pass, keys=('a', 'b')):
    """Return ``[run_pass(keys), run_pass(reversed keys)]``: a pair started in either order."""
    return [run_pass(tuple(keys)), run_pass(tuple(reversed(keys)))]


def geometric_mean(values):
    """Return the geometric mean of positive ``values``."""
    values = list(values)
    return math.exp(sum(math.log(v) for v in values) / len(values))
