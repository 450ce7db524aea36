"""Refcount-free arrays for the compiled loop's own buffers.

numba increments and decrements an array's reference count (an atomic operation) every time
an array variable is aliased, which inside an inlined stage happens dozens of times per
evaluation: a large share of the run time under ``perf``. Two ways around it:

- ``borrow(a)`` returns a view of ``a`` with no memory-info pointer, so those operations become
  null checks. The caller must keep the owner ``a`` alive while the view is used: the loop
  borrows its arguments (alive for the call) and owners it touches again at its end.
- ``stack_zeros(n, ndim)`` is a zero-filled buffer of compile-time shape ``(n,)`` or ``(n, n)``
  on the stack of the function that calls it (``n`` a module-level int of the generated loop):
  no allocation, nothing to keep alive, and LLVM sees every ``range(x.shape[0])`` of an inlined
  kernel as a constant trip count. ``stack_matrix`` and ``stack_rows`` are the same for a matrix
  and for a tuple of separate vectors. Memory on the stack that no call receives is memory LLVM
  knows nothing else reaches: it keeps such buffers in registers, where an array from Python
  could alias any other array and every write to it forces reloads.
- A ``stack_matrix`` is typed :class:`StackMatrix`: an array whose shape is part of its numba
  type, so a kernel can choose its code for that size while numba compiles it (``linalg``'s
  solvers compile only the closed form for the two-joint arm, not the Cholesky it never runs).
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from slidingmode.kernels import StackMatrix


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


def _stack_array(context, builder, shape: tuple[int, ...], aryty=None):
    """A zero-filled C-contiguous float64 array of the constant ``shape`` (of numba type
    ``aryty``, default a plain array), its data an ``alloca`` in the entry block of the function
    being compiled, without a memory-info pointer."""
    count = int(np.prod(shape))
    elty = context.get_data_type(types.float64)
    data = cgutils.alloca_once(builder, elty, size=count)
    cgutils.memset(builder, data, context.get_constant(types.intp, count * 8), 0)
    ary = context.make_array(aryty or types.Array(types.float64, len(shape), "C"))(context, builder)
    intp = context.get_value_type(types.intp)
    strides = [8 * int(np.prod(shape[d + 1:])) for d in range(len(shape))]
    context.populate_array(ary, data=data, shape=cgutils.pack_array(builder, [intp(x) for x in shape]),
                           strides=cgutils.pack_array(builder, [intp(x) for x in strides]),
                           itemsize=context.get_constant(types.intp, 8), meminfo=None)
    return ary._getvalue()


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
        return _stack_array(context, builder, (size,) * nd)

    return aryty(n, ndim), codegen


@intrinsic(prefer_literal=True)
def segment(typingctx, arr, offset, length):
    """A borrowed view ``arr[offset:offset + length]`` of a 1-D float64 array, of compile-time
    length (both integers are constants of the generated loop): what a kernel receives as a
    per-joint gain or a state segment, without an offset in its code."""
    if not isinstance(arr, types.Array) or arr.ndim != 1:
        return None
    if not isinstance(offset, types.IntegerLiteral) or not isinstance(length, types.IntegerLiteral):
        return None
    off, size = offset.literal_value, length.literal_value
    aryty = types.Array(types.float64, 1, "C")

    def codegen(context, builder, signature, args):
        src = context.make_array(signature.args[0])(context, builder, value=args[0])
        ary = context.make_array(aryty)(context, builder)
        intp = context.get_value_type(types.intp)
        data = cgutils.gep(builder, src.data, off) if off else src.data
        context.populate_array(ary, data=data, shape=cgutils.pack_array(builder, [intp(size)]),
                               strides=cgutils.pack_array(builder, [intp(8)]),
                               itemsize=context.get_constant(types.intp, 8), meminfo=None)
        return ary._getvalue()

    return aryty(arr, offset, length), codegen


@intrinsic
def atomic_read(typingctx, arr, index):
    """``arr[index]`` read with a relaxed atomic load: a flag another thread sets while the loop
    runs (the loop's stop request) is seen, and LLVM cannot hoist the read out of the loop."""
    if not isinstance(arr, types.Array) or arr.dtype != types.float64:
        return None

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, value=args[0])
        ptr = cgutils.gep(builder, ary.data, args[1])
        return builder.load_atomic(ptr, "monotonic", 8)

    return types.float64(arr, index), codegen


def _borrow_value(context, builder, ty, value):
    if isinstance(ty, types.Array):
        return _view(context, builder, ty, value)
    if isinstance(ty, types.BaseTuple):
        out = cgutils.get_null_value(context.get_value_type(ty))
        for i, member in enumerate(ty.types):
            out = builder.insert_value(out, _borrow_value(context, builder, member, builder.extract_value(value, i)), i)
        return out
    return value


@intrinsic
def borrow_all(typingctx, value):
    """``value`` (a tuple or named tuple, nested) with every array in it replaced by its
    :func:`borrow` ed view: the gains and buffers a run receives from Python, made free of
    reference counting in the hot path in one call."""
    if not isinstance(value, types.BaseTuple | types.Array):
        return None

    def codegen(context, builder, signature, args):
        return _borrow_value(context, builder, signature.args[0], args[0])

    return value(value), codegen


@intrinsic(prefer_literal=True)
def stack_matrix(typingctx, rows, cols):
    """A zero-filled float64 buffer of compile-time shape ``(rows, cols)`` on the stack of the
    calling function (its rows, ``a[k]``, are views LLVM can keep in registers)."""
    if not isinstance(rows, types.IntegerLiteral) or not isinstance(cols, types.IntegerLiteral):
        return None
    r, c = rows.literal_value, cols.literal_value
    aryty = StackMatrix(r, c)

    def codegen(context, builder, signature, args):
        return _stack_array(context, builder, (r, c), aryty)

    return aryty(rows, cols), codegen


@intrinsic(prefer_literal=True)
def stack_rows(typingctx, count, n):
    """``count`` zero-filled float64 buffers of compile-time shape ``(n,)``, each on the stack of
    the calling function by itself (a tuple of them): an element read or written at an index LLVM
    cannot resolve keeps that one buffer in memory, not all of them."""
    if not isinstance(count, types.IntegerLiteral) or not isinstance(n, types.IntegerLiteral):
        return None
    k, size = count.literal_value, n.literal_value
    tupty = types.UniTuple(types.Array(types.float64, 1, "C"), k)

    def codegen(context, builder, signature, args):
        out = cgutils.get_null_value(context.get_value_type(tupty))
        for r in range(k):
            out = builder.insert_value(out, _stack_array(context, builder, (size,)), r)
        return out

    return tupty(count, n), codegen
