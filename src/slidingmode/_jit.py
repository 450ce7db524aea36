"""One LLVM setting for this package's compiled code: no runtime loop unrolling.

numba compiles every component kernel on its own first, where the joint count is unknown, and
LLVM's runtime unroller then splits each small loop into an unrolled body and a remainder loop
marked "do not unroll". Inlined into the closed loop, where the count is a constant (2 for the
paper's arm), the remainder stays a loop, and the signals it touches stay in memory instead of
registers. Without runtime unrolling the loops are unrolled fully in place: in four interleaved
pairs of paper runs against the hand-written monolith (``benchmarks/_mono_sun2022.py``) ours
took 1.26-1.39x the monolith's time with this setting and 1.48-1.58x without, with bit-identical
results.

The setting is process-wide (LLVM has no per-function switch for it), so it applies to every
numba function compiled in this process after ``import slidingmode``. Set
``SLIDINGMODE_LLVM_RUNTIME_UNROLL=1`` to leave LLVM's default alone; it is part of each loop's
cache key, so a loop compiled either way is never served for the other.
"""

from __future__ import annotations

import os

import llvmlite.binding as llvm

RUNTIME_UNROLL = os.environ.get("SLIDINGMODE_LLVM_RUNTIME_UNROLL", "0") == "1"

if not RUNTIME_UNROLL:
    llvm.set_option("slidingmode", "--unroll-runtime=false")
