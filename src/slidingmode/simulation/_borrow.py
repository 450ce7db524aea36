"""A refcount-free view of an array, for the compiled loop's own buffers.

numba increments and decrements an array's reference count (an atomic operation) every time
an array variable is aliased, which inside an inlined stage happens dozens of times per
evaluation; on the paper run it cost ~45 % of the run time (``perf``). ``borrow(a)`` returns a
view of ``a`` with no memory-info pointer, so those operations become null checks. The
caller must keep the owner ``a`` alive for as long as the view is used: the loop owns all its
buffers for the whole call and touches each owner again at the end.
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def borrow(typingctx, arr):
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        src = context.make_array(aryty)(context, builder, value=args[0])
        dst = context.make_array(aryty)(context, builder)
        dst.data = src.data
        dst.shape = src.shape
        dst.strides = src.strides
        dst.itemsize = src.itemsize
        dst.meminfo = cgutils.get_null_value(dst.meminfo.type)
        dst.parent = cgutils.get_null_value(dst.parent.type)
        return dst._getvalue()

    return arr(arr), codegen
