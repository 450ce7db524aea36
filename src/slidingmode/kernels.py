"""Compiled kernels: the functions a component hands to the closed loop.

A kernel is a plain Python function decorated with :func:`kernel`. Inside the compiled loop numba
compiles it (once per argument types) and LLVM inlines it into the loop; called from Python it
runs as the Python function it is, with the same arithmetic (useful for tests and for evaluating
a model at one state). :func:`compiled` gives a Python-callable compiled version for checking that
the two agree.

Rules for kernel bodies (numba's nopython mode): scalars, NumPy arrays and the named tuples the
loop passes in; loops over ``range(x.shape[0])``; no allocation in the hot path (no ``np.empty``,
no array expressions such as ``a + b``, no slicing assignment ``a[:] = b``: write loops; work
space comes from :func:`scratch`); no Python objects. Write each equation once, with its number
and source in the docstring.

The helpers below (:func:`sgn`, :func:`powabs`, :func:`sig`) are kernels too.
"""

from __future__ import annotations

import inspect
from functools import cache, reduce

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.core.datamodel import models, register_default
from numba.extending import intrinsic, lower_builtin, lower_cast, overload, register_jitable, type_callable

#: every function decorated with :func:`kernel`, so the loop's cache key can find the modules
#: whose code a loop compiles (see :mod:`slidingmode.simulation.compose`)
KERNELS: set = set()


def kernel(fn=None, /, *, allocates: bool = False):
    """Declare ``fn`` a kernel: compiled into (and inlined by LLVM in) any compiled caller, plain
    Python when called from Python. Usable as ``@kernel`` or ``@kernel(...)``.

    The package's kernels never allocate (work space comes from :func:`scratch`), so a loop made
    of them is compiled without numba's runtime (no reference counting to generate, a tenth of
    its compile time); a loop that compiles any code from outside the package (a user's module,
    whose kernels may allocate) keeps it. ``allocates`` (a kernel that creates arrays) is
    accepted for kernels written when it decided that; it changes nothing now."""
    del allocates

    def wrap(f):
        # compiled without the CPython and C-function wrappers a top-level jit function needs (a
        # large part of a small function's compile time); callers are always compiled code
        register_jitable(forceinline=True, no_cfunc_wrapper=True)(f)
        KERNELS.add(f)
        return f

    return wrap if fn is None else wrap(fn)


class StackMatrix(types.Array):
    """The numba type of the loop's ``stack_matrix`` buffers (the mass matrices): a C-contiguous
    float64 matrix of ``rows`` x ``cols`` known at compile time (an ``Array`` in every other
    respect; a view of it, such as a row, is a plain array). See :func:`by_rows`."""

    def __init__(self, rows: int, cols: int):
        self.rows, self.cols = rows, cols
        # named as numba names an array (in error messages, a user's x.M0 is an array)
        super().__init__(types.float64, 2, "C", name=f"array(float64, 2d, C, {rows} x {cols})")

    @property
    def key(self):
        return (*super().key, self.rows, self.cols)

    @property
    def mangling_args(self):
        return type(self).__name__, [self.rows, self.cols]

    def __repr__(self):
        return f"StackMatrix({self.rows}, {self.cols})"


register_default(StackMatrix)(models.ArrayModel)


@lower_cast(StackMatrix, types.Array)
def _stack_matrix_as_array(context, builder, fromty, toty, val):
    # the same struct: where numba merges it with a plain array (an if/else, a list) or passes it
    # to a function typed for plain arrays
    if toty.layout not in ("C", "A") or toty.ndim != 2 or toty.dtype != types.float64:
        raise TypeError(f"cannot cast {fromty} to {toty}")
    return val


def static_rows(ty) -> int | None:
    """The number of rows a matrix's numba type fixes (a :class:`StackMatrix`'s), else None."""
    return ty.rows if isinstance(ty, StackMatrix) else None


def by_rows(pick):
    """Declare a kernel whose compiled body depends on the size of its first argument, a matrix:
    where the matrix's type fixes its rows (the loop's mass matrices, :class:`StackMatrix`),
    numba compiles ``pick(rows)`` (a function of the same arguments), and the decorated function
    itself where ``pick`` returns None or the size is known only at run time. The generic body
    branches on the size at run time; this keeps numba from compiling the branches a loop never
    takes (the Cholesky solve of a two-joint arm). Called from Python, the decorated function."""

    def wrap(fn):
        KERNELS.add(fn)
        signature = inspect.signature(fn)
        first = next(iter(signature.parameters))

        @overload(fn, jit_options={"forceinline": True, "no_cfunc_wrapper": True}, strict=False)
        def _compiled(*args, **kws):  # called as fn is (by keyword too): the matrix found by name
            return pick(static_rows(signature.bind(*args, **kws).arguments[first])) or fn

        return fn

    return wrap


@cache
def compiled(fn):
    """``fn`` (a kernel) compiled as a Python-callable function, for tests that check that the
    compiled code computes what the Python function does."""
    return njit(fn)


def scratch(shape):
    """Zero-filled float64 work space of ``shape`` (an int or a tuple of ints, sizes known only
    at run time allowed, such as a chain's number of joints) for a kernel. Compiled, it is memory
    on the stack of the calling function (an ``alloca``), released when that function returns
    (LLVM saves and restores the stack around each inlined copy): no allocation, so the loop
    needs no runtime and pays no ``malloc``. Called from Python, ``np.zeros(shape)``. Call it at
    a kernel's top level, not inside a loop: each call takes new stack space until the function
    returns."""
    return np.zeros(shape)


@type_callable(scratch)
def _type_scratch(context):
    def typer(shape):
        dims = shape.types if isinstance(shape, types.BaseTuple) else (shape,)
        if dims and all(isinstance(d, types.Integer) for d in dims):
            return types.Array(types.float64, len(dims), "C")
        return None

    return typer


@lower_builtin(scratch, types.Integer)
@lower_builtin(scratch, types.BaseTuple)
def _lower_scratch(context, builder, signature, args):
    # lowered in place, in the calling function (an overload would be a function of its own,
    # and its stack gone when it returns)
    (shape,) = signature.args
    dims = shape.types if isinstance(shape, types.BaseTuple) else (shape,)
    values = cgutils.unpack_tuple(builder, args[0]) if isinstance(shape, types.BaseTuple) else [args[0]]
    sizes = [context.cast(builder, v, d, types.intp) for v, d in zip(values, dims, strict=True)]
    count = reduce(builder.mul, sizes)
    data = builder.alloca(context.get_data_type(types.float64), size=count)  # here, not in the entry block
    itemsize = context.get_constant(types.intp, 8)
    cgutils.memset(builder, data, builder.mul(count, itemsize), 0)
    strides = [itemsize]
    for size in reversed(sizes[1:]):
        strides.insert(0, builder.mul(strides[0], size))
    ary = context.make_array(signature.return_type)(context, builder)
    context.populate_array(ary, data=data, shape=cgutils.pack_array(builder, sizes),
                           strides=cgutils.pack_array(builder, strides), itemsize=itemsize, meminfo=None)
    return ary._getvalue()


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


__all__ = ["KERNELS", "StackMatrix", "by_rows", "compiled", "kernel", "power", "powabs", "scratch", "sgn", "sig",
           "static_rows"]
