# SPDX-License-Identifier: Apache-2.0
"""
The benchmarks (``make bench``; the story of their figures is in NOTES.md).

Each is a module run from the repository root, ``python -m benchmarks.NAME``, so that it
imports ``ujoint_ros`` from this tree and its sibling modules (``benchmarks.pairing`` above
all) as modules, with no path set by hand. Not installed with the package (setup.py).
"""
