"""Small dense kernels for the compiled loop (no allocation, no LAPACK).

``np.linalg.solve`` inside a simulation stage allocates and copies on every call and costs
about 8x the whole stage (``shared/specs/engine.md``); the mass matrix is symmetric
positive definite, so a hand-written Cholesky solve is both exact enough and fast.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(forceinline=True, cache=True)
def solve_spd(M, b, out):
    """Solve ``M x = b`` for a symmetric positive-definite ``M``; write ``x`` into ``out``.

    1x1 and 2x2 systems use the closed form; larger ones a Cholesky factorisation into a
    scratch buffer (``M`` is not modified).
    """
    n = b.shape[0]
    if n == 1:
        out[0] = b[0] / M[0, 0]
    elif n == 2:
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        x0 = (M[1, 1] * b[0] - M[0, 1] * b[1]) / det
        x1 = (M[0, 0] * b[1] - M[1, 0] * b[0]) / det
        out[0] = x0
        out[1] = x1
    else:
        _cholesky_solve(M, b, out)


@njit(cache=True)
def _cholesky_solve(M, b, out):
    n = b.shape[0]
    # L is stored row-major in a local buffer; n is small (<= ~10 joints).
    L = np.empty(n * n)
    for i in range(n):
        for j in range(i + 1):
            acc = M[i, j]
            for k in range(j):
                acc -= L[i * n + k] * L[j * n + k]
            if i == j:
                L[i * n + i] = math.sqrt(acc)
            else:
                L[i * n + j] = acc / L[j * n + j]
    # forward: L y = b
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= L[i * n + k] * out[k]
        out[i] = acc / L[i * n + i]
    # backward: L^T x = y
    for i in range(n - 1, -1, -1):
        acc = out[i]
        for k in range(i + 1, n):
            acc -= L[k * n + i] * out[k]
        out[i] = acc / L[i * n + i]


@njit(forceinline=True, cache=True)
def matvec(M, v, out):
    """``out = M @ v`` for a small dense matrix."""
    n = v.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += M[i, j] * v[j]
        out[i] = acc
