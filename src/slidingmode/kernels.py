"""Compiled kernels: the functions a component hands to the closed loop.

A kernel is a plain Python function decorated with :func:`kernel`. Inside the compiled loop numba
compiles it (once per argument types) and LLVM inlines it into the loop; called from Python it
runs as the Python function it is, with the same arithmetic (useful for tests and for evaluating
a model at one state). :func:`compiled` gives a Python-callable compiled version for checking that
the two agree.

Rules for kernel bodies (numba's nopython mode): scalars, NumPy arrays and the named tuples the
loop passes in; loops over ``range(x.shape[0])``; no allocation in the hot path (no ``np.empty``,
no array expressions such as ``a + b``, no slicing assignment ``a[:] = b``: write loops); no
Python objects. Write each equation once, with its number and source in the docstring.

The helpers below (:func:`sgn`, :func:`powabs`, :func:`sig`) are kernels too.
"""

from __future__ import annotations

from functools import cache

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic, overload, register_jitable

#: every function decorated with :func:`kernel`, so the loop's cache key can find the modules
#: whose code a loop compiles (see :mod:`slidingmode.simulation.compose`)
KERNELS: set = set()
#: the kernels declared with ``allocates=True``: a loop that compiles one keeps numba's runtime
ALLOCATING: set = set()


def kernel(fn=None, /, *, allocates: bool = False):
    """Declare ``fn`` a kernel: compiled into (and inlined by LLVM in) any compiled caller, plain
    Python when called from Python. Usable as ``@kernel`` or ``@kernel(allocates=True)``.

    ``allocates``: the kernel creates arrays (``np.empty``, an array expression). A loop made of
    the package's own kernels is compiled without numba's runtime (no reference counting to
    generate, a tenth of its compile time), which cannot allocate; a loop that compiles a kernel
    declared this way, or any code from outside the package (a user's module), keeps it."""

    def wrap(f):
        # compiled without the CPython and C-function wrappers a top-level jit function needs (a
        # large part of a small function's compile time); callers are always compiled code
        register_jitable(forceinline=True, no_cfunc_wrapper=True)(f)
        KERNELS.add(f)
        if allocates:
            ALLOCATING.add(f)
        return f

    return wrap if fn is None else wrap(fn)


@cache
def compiled(fn):
    """``fn`` (a kernel) compiled as a Python-callable function, for tests that check that the
    compiled code computes what the Python function does."""
    return njit(fn)


@kernel
def sgn(x):
    """``sign(x)`` with ``sign(0) = 0``."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def power(x, a):
    """``x**a`` for ``x >= 0``. Compiled, a call of the C library's ``pow``: numba's ``**`` is
    LLVM's ``llvm.pow`` intrinsic, which LLVM may compute ahead of the branch that guards it
    (a ``pow`` on every path of :func:`powabs`); a call of the library function, which can set
    ``errno``, is never speculated. Same function, same result."""
    return x**a


@intrinsic
def _c_pow(typingctx, x, a):
    if x != types.float64 or a != types.float64:
        return None

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.DoubleType(), [ir.DoubleType(), ir.DoubleType()])
        return builder.call(cgutils.get_or_insert_function(builder.module, fnty, "pow"), args)

    return types.float64(types.float64, types.float64), codegen


@overload(power)
def _power_compiled(x, a):
    if isinstance(x, types.Number) and isinstance(a, types.Number):
        return lambda x, a: _c_pow(float(x), float(a))
    return None


@kernel
def powabs(x, a):
    """``|x|^a``, with the common exponents 1 and 2 done without ``pow``."""
    ax = abs(x)
    if a == 1.0:
        return ax
    if a == 2.0:
        return ax * ax
    return power(ax, a)


@kernel
def sig(x, a):
    """``sig^a(x) = |x|^a sign(x)`` (``sig^a(0) = 0`` for ``a > 0``)."""
    return powabs(x, a) * sgn(x)


__all__ = ["ALLOCATING", "KERNELS", "compiled", "kernel", "power", "powabs", "sgn", "sig"]
