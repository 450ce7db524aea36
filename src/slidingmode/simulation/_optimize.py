"""Kernels are optimized for the loop that inlines them, not on their own.

numba compiles every kernel a loop calls into a code library of its own and runs LLVM's full
pipeline on it before linking it into its caller, where LLVM inlines it (``@kernel`` asks for
that) and optimizes the result again. On its own, a kernel's loops over the joints have an
unknown trip count, so the first pipeline unrolls them with run-time remainders and vectorizes
them with masked tails; once inlined, the trip count is a constant of the generated loop, but
those shapes stay, and the signals they touch are kept in memory instead of registers.

:func:`loop_transforms_once` scopes one change to numba's compile for as long as a generated
loop compiles: every library but the top-level one (``run``) gets LLVM's pipeline at the same
level without loop unrolling, interleaving and vectorization, so those transformations happen
once, in the top-level function, where the trip counts are known. The machine code differs,
the results do not (none of these passes reorders floating-point arithmetic). The change is
made under numba's global compiler lock, which every numba compilation in the process holds,
and undone before the lock is released: the user's own numba code, compiled before, after or
meanwhile in another thread, is compiled as numba always does. If this numba or llvmlite does
not have the hooks used, the loop compiles as numba always does.
"""

from __future__ import annotations

import contextlib
import functools
import threading

_current = threading.local()  # the library whose passes are being built, per thread
#: the code library's methods that build passes, run with the library recorded in ``_current``
_WRAPPED = ("finalize", "add_llvm_module")
#: the pipeline tuning options of every library but the top-level one (LLVM's names)
KERNEL_TUNING = {"loop_unrolling": False, "loop_interleaving": False, "loop_vectorization": False,
                 "slp_vectorization": False}


@functools.cache
def _hooks():
    """``(codegen module, CPUCodeLibrary, llvmlite.binding)``, or None without the hooks."""
    try:
        import llvmlite.binding as llvm
        from numba.core import codegen
    except ImportError:  # pragma: no cover - numba and llvmlite are dependencies
        return None
    lib = getattr(codegen, "CPUCodeLibrary", None)
    if (lib is None or not callable(getattr(codegen, "create_pass_builder", None))
            or not all(callable(getattr(lib, m, None)) for m in _WRAPPED)
            or not callable(getattr(llvm, "create_pipeline_tuning_options", None))):
        return None
    pto = llvm.create_pipeline_tuning_options()
    if not all(hasattr(pto, a) for a in ("speed_level", *KERNEL_TUNING)):
        return None
    return codegen, lib, llvm


def pipeline() -> str:
    """What a generated loop is compiled with, for its cache key: the kernels' tuning, or
    numba's own pipeline where the hooks are missing."""
    return repr(sorted(KERNEL_TUNING.items())) if _hooks() is not None else "numba"


def _in_library(method):
    """``method`` of a code library, run with that library as the one whose passes are built."""

    def wrapped(self, *args, **kwargs):
        outer = getattr(_current, "library", None)
        _current.library = self
        try:
            return method(self, *args, **kwargs)
        finally:
            _current.library = outer

    return wrapped


@contextlib.contextmanager
def loop_transforms_once(top: str = "run"):
    """While compiling a generated loop whose top-level function is named ``top``: kernels'
    libraries without loop unrolling, interleaving and vectorization (see the module docstring)."""
    hooks = _hooks()
    if hooks is None:
        yield
        return
    codegen, lib, llvm = hooks
    from numba.core.compiler_lock import global_compiler_lock

    create = codegen.create_pass_builder

    def create_pass_builder(tm, opt=2, loop_vectorize=False, slp_vectorize=False, **kwargs):
        library = getattr(_current, "library", None)
        if library is None or library.name == top or kwargs:
            return create(tm, opt=opt, loop_vectorize=loop_vectorize, slp_vectorize=slp_vectorize, **kwargs)
        pto = llvm.create_pipeline_tuning_options()
        pto.speed_level = opt
        for name, value in KERNEL_TUNING.items():
            setattr(pto, name, value)
        return llvm.create_pass_builder(tm, pto)

    with global_compiler_lock:
        saved = {m: lib.__dict__[m] for m in _WRAPPED if m in lib.__dict__}
        try:
            for m in _WRAPPED:
                setattr(lib, m, _in_library(getattr(lib, m)))
            codegen.create_pass_builder = create_pass_builder
            yield
        finally:
            codegen.create_pass_builder = create
            for m in _WRAPPED:
                if m in saved:
                    setattr(lib, m, saved[m])
                else:
                    delattr(lib, m)
