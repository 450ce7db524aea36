"""Compose component kernels into one compiled closed loop that numba caches on disk.

The loop's source is generated as a module file whose name is a hash of everything its
machine code depends on: the kernels it imports, the sizes, the components' integer layouts and
the control mode (module constants, so LLVM specialises the code to them), the source of every
file of this package, the numba version, its optimization level (``NUMBA_OPT``; ``NUMBA_OPT=max`` costs
about 10 % more compile time and measured no faster within this host's noise) and the
unrolling setting of :mod:`slidingmode._jit`. numba's own cache checks only the caller's file,
so a kernel edited in another file would otherwise be served stale; with the hash, an edit
anywhere in the package gives a new file and a recompile, and an unchanged package hits the
cache in every process (``shared/specs/engine.md`` lists the alternatives that do not).

The component kernels themselves are deliberately *not* ``cache=True``: with ``forceinline``
the loop links their compiled code, and numba's per-function cache checks only the file of the
function itself, so a cached component would keep an old copy of anything it inlines from
another file (``tests/test_cache.py`` edits such a dependency). The loop's own cache holds the
machine code of everything it calls.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
import threading
from functools import cache
from pathlib import Path

import numba

from slidingmode import _jit
from slidingmode.simulation import _template

_LOCK = threading.Lock()
_LOADED: dict[str, object] = {}


def cache_dir() -> Path:
    """Where generated loops and their numba cache live (``$SLIDINGMODE_CACHE_DIR`` or
    ``~/.cache/slidingmode``)."""
    env = os.environ.get("SLIDINGMODE_CACHE_DIR")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "slidingmode"
    return base / f"numba-{numba.__version__}-py{sys.version_info.major}{sys.version_info.minor}"


@cache
def package_digest() -> str:
    """SHA-256 over the source of every module of this package."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def kernel_name(kernel) -> tuple[str, str]:
    """A kernel's ``(module, qualname)``: what names it in a loop's source and cache key."""
    func = getattr(kernel, "py_func", kernel)
    return func.__module__, func.__qualname__


def _law_dispatch(n_laws: int) -> str:
    """Source of ``control_law(law, ...)``: the law of index ``law`` among ``control_law_0..``
    (numba inlines it at the IR level: it is only calls, so nothing is compiled twice)."""
    args = "t, q, qd, qr, qdr, qddr, M0, h0, gh, xc, p, tau, s, dxc, diag, work"
    lines = ["", "", "@njit(inline='always')", f"def control_law(law, {args}):"]
    if n_laws == 1:
        lines.append(f"    control_law_0({args})")
    for i in range(n_laws if n_laws > 1 else 0):
        lines.append(f"    {'if' if i == 0 else 'elif'} law == {i}:")
        lines.append(f"        control_law_{i}({args})")
    return "\n".join(lines) + "\n"


def loop_source(loop) -> tuple[str, str]:
    """Return ``(key, source)`` of the module of a :class:`~slidingmode.simulation.simulate.Loop`.

    A loop with several laws picks one per run by its index (``run``'s ``law``), so runs of
    several controllers on one plant share one compiled loop. The components' layouts and the
    control mode are constants of the module (and so part of the key)."""
    n, nz, nc, ws = loop.sizes
    refs = {alias: kernel_name(k) for alias, k in loop.kernels}
    refs.update({f"control_law_{i}": kernel_name(k) for i, k in enumerate(loop.laws)})
    imports = "\n".join(f"from {mod} import {name} as {alias}" for alias, (mod, name) in refs.items())
    layouts = dict(loop.layouts)
    consts = {"n": n, "nz": nz, "nc": nc, "ws": ws, "sampled": bool(loop.sampled),
              "layout_reference": tuple(layouts["reference"]), "layout_disturbance": tuple(layouts["disturbance"])}
    spec = repr((refs, consts, package_digest(), numba.__version__, str(numba.config.OPT), _jit.RUNTIME_UNROLL,
                 _template.HEADER, _template.BODY))
    key = hashlib.sha256(spec.encode()).hexdigest()[:24]
    src = _template.HEADER.format(key=key, imports=imports, **consts) + _law_dispatch(len(loop.laws)) + _template.BODY
    return key, src


def is_cached(key: str) -> bool:
    """Whether the loop ``key`` has machine code in the disk cache (numba's index file)."""
    return any((cache_dir() / "__pycache__").glob(f"loop_{key}.run-*.nbc"))


def forget(key: str) -> None:
    """Drop the loop ``key`` from this process's memory, so the next :func:`compiled_loop`
    loads it from the disk cache or, if it is not there, compiles it and writes it there."""
    with _LOCK:
        _LOADED.pop(key, None)


def compiled_loop(loop):
    """The ``run`` dispatcher of the generated module of ``loop`` (written once, atomically)."""
    key, src = loop_source(loop)
    with _LOCK:
        if key in _LOADED:
            return _LOADED[key]
        d = cache_dir()
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"loop_{key}.py"
        if not path.exists() or path.read_text() != src:
            fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
            with os.fdopen(fd, "w") as f:
                f.write(src)
            os.replace(tmp, path)
        modname = f"slidingmode_generated_loop_{key}"
        spec = importlib.util.spec_from_file_location(modname, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[modname] = module
        spec.loader.exec_module(module)
        _LOADED[key] = module.run
        return module.run
