"""Small dense kernels for the compiled loop (no allocation, no LAPACK).

``np.linalg.solve`` inside a simulation stage allocates and copies on every call, several times
the cost of the whole stage; the mass matrix is symmetric positive definite, so a hand-written
Cholesky solve is both exact enough and fast. Kernels that need scratch space take it as an
argument (``work``) or from :func:`~slidingmode.kernels.scratch` (the stack), so nothing
allocates in the hot path.
"""

from __future__ import annotations

import math

from slidingmode.kernels import by_rows, kernel, scratch


@kernel
def solve2(M, b, out):
    """``M x = b`` for a 2x2 ``M`` in closed form (``out`` may alias ``b``)."""
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    x0 = (M[1, 1] * b[0] - M[0, 1] * b[1]) / det
    x1 = (M[0, 0] * b[1] - M[1, 0] * b[0]) / det
    out[0] = x0
    out[1] = x1


@kernel
def cholesky_solve(M, b, out, work):
    """``M x = b`` for a symmetric positive-definite ``M`` by Cholesky, the factor in ``work``
    (``n * n`` entries; ``M`` is not modified)."""
    n = b.shape[0]
    L = work
    for i in range(n):
        for j in range(i + 1):
            acc = M[i, j]
            for k in range(j):
                acc -= L[i * n + k] * L[j * n + k]
            if i == j:
                L[i * n + i] = math.sqrt(acc)
            else:
                L[i * n + j] = acc / L[j * n + j]
    for i in range(n):  # forward: L y = b
        acc = b[i]
        for k in range(i):
            acc -= L[i * n + k] * out[k]
        out[i] = acc / L[i * n + i]
    for i in range(n - 1, -1, -1):  # backward: L^T x = y
        acc = out[i]
        for k in range(i + 1, n):
            acc -= L[k * n + i] * out[k]
        out[i] = acc / L[i * n + i]


@kernel
def _solve1(M, b, out):
    out[0] = b[0] / M[0, 0]


def _solve_spd_for(rows):
    """:func:`solve_spd`'s compiled body for a matrix of ``rows`` fixed by its type."""
    if rows == 1:
        return lambda M, b, out, work: _solve1(M, b, out)
    if rows == 2:
        return lambda M, b, out, work: solve2(M, b, out)
    if rows is not None:
        return lambda M, b, out, work: cholesky_solve(M, b, out, work)
    return None


@by_rows(_solve_spd_for)
def solve_spd(M, b, out, work):
    """``M x = b`` for a symmetric positive-definite ``M`` (closed form for n <= 2, else
    :func:`cholesky_solve` with ``work`` of ``n * n`` entries)."""
    n = b.shape[0]
    if n == 1:
        _solve1(M, b, out)
    elif n == 2:
        solve2(M, b, out)
    else:
        cholesky_solve(M, b, out, work)


@kernel
def matvec(M, v, out):
    """``out = M @ v`` for a small dense matrix (``v`` may be longer: a scratch buffer's head)."""
    n = out.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += M[i, j] * v[j]
        out[i] = acc


@kernel
def _eigmin2(M):
    m = 0.5 * (M[0, 0] + M[1, 1])
    d = 0.5 * (M[0, 0] - M[1, 1])
    return m - math.sqrt(d * d + M[0, 1] * M[1, 0])


def _sym_eigmin_for(rows):
    """:func:`sym_eigmin`'s compiled body for a matrix of ``rows`` fixed by its type."""
    if rows == 1:
        return lambda M, work: M[0, 0]
    if rows == 2:
        return lambda M, work: _eigmin2(M)
    if rows is not None:
        return lambda M, work: jacobi_eigmin(M, work)
    return None


@by_rows(_sym_eigmin_for)
def sym_eigmin(M, work):
    """Smallest eigenvalue of a small symmetric matrix ``M`` (so ``||M^-1||_2 = 1 / sym_eigmin(M)``
    for the SPD mass matrix). Closed form for n <= 2; cyclic Jacobi rotations on a copy in
    ``work`` (n * n entries) otherwise, to ~1e-15 relative."""
    n = M.shape[0]
    if n == 1:
        return M[0, 0]
    if n == 2:
        return _eigmin2(M)
    return jacobi_eigmin(M, work)


@kernel
def jacobi_eigmin(M, A):
    """The smallest eigenvalue of a symmetric ``M`` by cyclic Jacobi rotations on a copy in ``A``."""
    n = M.shape[0]
    for i in range(n):
        for j in range(n):
            A[i * n + j] = M[i, j]
    for _sweep in range(50):
        off = 0.0
        diag = 0.0
        for i in range(n):
            diag += A[i * n + i] * A[i * n + i]
            for j in range(i + 1, n):
                off += A[i * n + j] * A[i * n + j]
        if off <= 1e-32 * diag:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = A[p * n + q]
                if apq == 0.0:
                    continue
                theta = (A[q * n + q] - A[p * n + p]) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # columns p, q
                    akp = A[k * n + p]
                    akq = A[k * n + q]
                    A[k * n + p] = c * akp - s * akq
                    A[k * n + q] = s * akp + c * akq
                for k in range(n):  # rows p, q
                    apk = A[p * n + k]
                    aqk = A[q * n + k]
                    A[p * n + k] = c * apk - s * aqk
                    A[q * n + k] = s * apk + c * aqk
    lo = A[0]
    for i in range(1, n):
        lo = min(lo, A[i * n + i])
    return lo


@kernel
def forward_solve(M, h, taud, fr, qdd):
    """Eq (1) for the acceleration: ``M qdd = taud - h - fr`` (``h = C qd + G``, ``taud`` the control
    torque plus the disturbance, ``fr`` friction); ``h`` is overwritten with the right-hand side.
    Closed form for n <= 2, else Cholesky (its factor in :func:`~slidingmode.kernels.scratch`)."""
    n = h.shape[0]
    for i in range(n):
        h[i] = taud[i] - h[i] - fr[i]
    solve_spd(M, h, qdd, scratch(n * n))


@kernel
def forward_solve2(M, h, taud, fr, qdd):
    """:func:`forward_solve` for two joints (no branch to compile for other sizes)."""
    for i in range(2):
        h[i] = taud[i] - h[i] - fr[i]
    solve2(M, h, qdd)
