"""Refcount-free arrays for the compiled loop's own buffers.

numba increments and decrements an array's reference count (an atomic operation) every time
an array variable is aliased, which inside an inlined stage happens dozens of times per
evaluation; on the paper run it cost ~45 % of the run time (``perf``). Two ways around it:

- ``borrow(a)`` returns a view of ``a`` with no memory-info pointer, so those operations become
  null checks. The caller must keep the owner ``a`` alive while the view is used: the loop
  borrows its arguments (alive for the call) and owners it touches again at its end.
- ``stack_zeros(n, ndim)`` is a zero-filled buffer of compile-time shape ``(n,)`` or ``(n, n)``
  on the stack of the function that calls it (``n`` a module-level int of the generated loop):
  no allocation, nothing to keep alive, and LLVM sees every ``range(x.shape[0])`` of an inlined
  kernel as a constant trip count.
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _view(context, builder, aryty, value):
    src = context.make_array(aryty)(context, builder, value=value)
    dst = context.make_array(aryty)(context, builder)
    dst.data = src.data
    dst.itemsize = src.itemsize
    dst.shape = src.shape
    dst.strides = src.strides
    dst.nitems = src.nitems  # left unset, .size and .copy() of a view would read garbage
    dst.meminfo = cgutils.get_null_value(dst.meminfo.type)
    dst.parent = cgutils.get_null_value(dst.parent.type)
    return dst._getvalue()


@intrinsic
def borrow(typingctx, arr):
    """A view of ``arr`` without a memory-info pointer."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, signature, args):
        return _view(context, builder, signature.args[0], args[0])

    return arr(arr), codegen


@intrinsic(prefer_literal=True)
def stack_zeros(typingctx, n, ndim):
    """A zero-filled float64 buffer of compile-time shape ``(n,)`` (``ndim = 1``) or ``(n, n)``
    (``ndim = 2``) on the stack of the calling function: with every index a constant after
    unrolling, LLVM keeps its elements in registers instead of memory."""
    if not isinstance(n, types.IntegerLiteral) or not isinstance(ndim, types.IntegerLiteral):
        return None
    size, nd = n.literal_value, ndim.literal_value
    if nd not in (1, 2):
        return None
    aryty = types.Array(types.float64, nd, "C")

    def codegen(context, builder, signature, args):
        shape = (size,) * nd
        count = int(np.prod(shape))
        elty = context.get_data_type(types.float64)
        data = cgutils.alloca_once(builder, elty, size=count)
        cgutils.memset(builder, data, context.get_constant(types.intp, count * 8), 0)
        ary = context.make_array(aryty)(context, builder)
        intp = context.get_value_type(types.intp)
        strides = [8 * (size if d == 0 and nd == 2 else 1) for d in range(nd)]
        context.populate_array(ary, data=data, shape=cgutils.pack_array(builder, [intp(s) for s in shape]),
                               strides=cgutils.pack_array(builder, [intp(s) for s in strides]),
                               itemsize=context.get_constant(types.intp, 8), meminfo=None)
        return ary._getvalue()

    return aryty(n, ndim), codegen
