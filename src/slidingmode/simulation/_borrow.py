"""Refcount-free views of an array, for the compiled loop's own buffers.

numba increments and decrements an array's reference count (an atomic operation) every time
an array variable is aliased, which inside an inlined stage happens dozens of times per
evaluation; on the paper run it cost ~45 % of the run time (``perf``). ``borrow(a)`` returns a
view of ``a`` with no memory-info pointer, so those operations become null checks.
``borrow_fixed(a, n)`` with a compile-time constant ``n`` (a module-level int of the generated loop)
also fixes the view's shape to ``n`` (``(n, n)`` for a matrix), so that LLVM sees every
``range(x.shape[0])`` of an inlined kernel as a constant trip count and unrolls it.

The caller must keep the owner ``a`` alive for as long as the view is used, and ``a`` must be
C-contiguous with at least that many elements: the loop allocates all its buffers itself, owns
them for the whole call and touches each owner again at the end.
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _view(context, builder, aryty, value, shape=None):
    src = context.make_array(aryty)(context, builder, value=value)
    dst = context.make_array(aryty)(context, builder)
    dst.data = src.data
    dst.itemsize = src.itemsize
    intp = context.get_value_type(types.intp)
    if shape is None:
        dst.shape = src.shape
        dst.strides = src.strides
        dst.nitems = src.nitems  # left unset, .size and .copy() of a view would read garbage
    else:
        dst.nitems = intp(int(np.prod(shape)))
        item = context.get_abi_sizeof(context.get_data_type(aryty.dtype))
        strides = [item * (shape[-1] if d == 0 and len(shape) == 2 else 1) for d in range(len(shape))]
        dst.shape = cgutils.pack_array(builder, [intp(s) for s in shape])
        dst.strides = cgutils.pack_array(builder, [intp(s) for s in strides])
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
def borrow_fixed(typingctx, arr, n):
    """As :func:`borrow`, with the shape fixed to the compile-time constant ``n`` per axis."""
    if not isinstance(arr, types.Array) or not isinstance(n, types.IntegerLiteral):
        return None
    if arr.ndim > 2 or arr.layout != "C":
        return None
    size = n.literal_value

    def codegen(context, builder, signature, args):
        return _view(context, builder, signature.args[0], args[0], (size,) * signature.args[0].ndim)

    return arr(arr, n), codegen
