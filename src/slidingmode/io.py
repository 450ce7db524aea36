"""Writing results so that nothing is left half-done.

- :func:`atomic_path`: a file appears complete or not at all (written beside its target, then
  renamed), with the permissions the user's umask gives;
- :func:`staged`: a run's output folder is all old or all new: everything is written into a
  fresh folder beside it, which replaces the old one only once complete; on any failure
  (including Ctrl-C or a full disk) the old folder is left as it was;
- :func:`check_out`: the output folder is checked before any work;
- :func:`cache_root` and :func:`private_folder`: the cache folder (compiled loops, PDF font
  subsets), created private, and refused when another user could write to it.

Failures of the file system are one :class:`~slidingmode.errors.OutputError` line naming the path
and the cause; an output folder that is a file or holds files slidingmode did not write is a bad
argument (:class:`~slidingmode.errors.ParameterError`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
import uuid
import zlib
from pathlib import Path

from slidingmode._signals import held
from slidingmode.errors import OutputError, ParameterError

MARKER = ".slidingmode-run"  # in every folder slidingmode writes: what makes it safe to replace


def cache_root() -> Path:
    """``$SLIDINGMODE_CACHE_DIR``, else ``$XDG_CACHE_HOME/slidingmode`` or ``~/.cache/slidingmode``."""
    env = os.environ.get("SLIDINGMODE_CACHE_DIR")
    return Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "slidingmode"


def private_folder(folder: Path) -> Path:
    """``folder`` created (with its parents) mode 0700 if missing, and checked: one owned by or
    writable by another user is refused (:class:`OutputError`), since what is cached there is
    run, or embedded, by this process."""
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the cache folder {folder}: {exc.strerror or exc}", str(folder)) from None
    st = folder.stat()
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        raise OutputError(f"refusing the cache folder {folder}: it belongs to another user (uid {st.st_uid}); set "
                          "SLIDINGMODE_CACHE_DIR to a folder of your own", str(folder))
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise OutputError(f"refusing the cache folder {folder}: other users can write to it (mode "
                          f"{stat.S_IMODE(st.st_mode):o}), so they could put code there that this process runs; "
                          f"make it private (chmod 700 {folder}) or set SLIDINGMODE_CACHE_DIR", str(folder))
    return folder


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fail(exc: OSError, what: str, path) -> OutputError:
    return OutputError(f"{what} {path} failed: {exc.strerror or exc}", str(path))


#: what a writer raises when it fails again while cleaning up after a failed write (matplotlib's
#: PDF writer on a full disk: an AttributeError on its half-made stream, or a zlib error)
_CLEAN_UP_ERRORS = (AttributeError, zlib.error)


def _os_error(exc: BaseException) -> OSError | None:
    """The file system's error behind ``exc``: ``exc`` itself if it is an OSError (not already
    an OutputError), or the OSError that one of :data:`_CLEAN_UP_ERRORS` was raised while
    handling; None otherwise (a bug, bad input or an interrupt stays itself)."""
    if isinstance(exc, OutputError):
        return None
    if isinstance(exc, OSError):
        return exc
    if isinstance(exc, _CLEAN_UP_ERRORS) and not exc.__suppress_context__:
        ctx = exc.__context__
        if isinstance(ctx, OSError) and not isinstance(ctx, OutputError):
            return ctx
    return None


@contextlib.contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path beside ``path``; on success rename it over ``path``."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
    except OSError as exc:
        raise _fail(exc, "writing", path) from None
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if (os_exc := _os_error(exc)) is not None:
            raise _fail(os_exc, "writing", path) from None
        raise


def write_text(path: str | Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


#: what each command leaves in its output folder, by the names that tell it (looked for in this
#: order: a run folder that a study was later written into is a study's, not to be replaced)
KINDS = (("tune", "a tuning study", ("study.db", "best.toml", "trials.csv")),
         ("sweep", "a Monte Carlo sweep", ("chunks/", "sweep.json", "runs.parquet")),
         ("study", "a study", ("ranking.md", "ranking.json", "ranking.csv")),
         ("run", "a run's results", (MARKER,)))


def folder_kind(entries) -> tuple[str, str] | None:
    """``(command, "a tuning study (study.db)")``: which command's results the names ``entries``
    of a folder are, and the file that tells; ``None`` for none of them."""
    entries = set(entries)
    for kind, what, names in KINDS:
        for name in names:
            if name.rstrip("/") in entries:
                return kind, f"{what} ({name})"
    return None


#: what staging adds to the output folder's name: ``.NAME.xxxxxxxx.tmp`` (and ``.NAME.old-xxxxxxxx``)
_STAGING_CHARS = 14


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (one whose name is too long for the file
    system, ENAMETOOLONG, does not)."""
    while path != path.parent:
        with contextlib.suppress(OSError):
            if path.exists():
                break
        path = path.parent
    return path


def _check_name_lengths(out: Path, staging: bool) -> None:
    """Refuse a path the file system cannot take (a name longer than its NAME_MAX: with
    ``staging``, the characters the staging folder beside it adds count; a whole path longer than
    PATH_MAX), before ``exists()`` fails on it with ENAMETOOLONG."""
    path = Path(os.path.abspath(out))
    probe = _nearest_existing(path)
    try:
        name_max, path_max = os.pathconf(probe, "PC_NAME_MAX"), os.pathconf(probe, "PC_PATH_MAX")
    except (AttributeError, ValueError, OSError):
        name_max, path_max = 255, 4096
    size = len(os.fsencode(str(path)))
    if size >= path_max - (_STAGING_CHARS if staging else 0):
        raise ParameterError(f"the output folder {str(out)[:40]}...: its path is {size} bytes "
                             f"long; this file system takes paths of up to {path_max - 1}", "out",
                             f"a path of at most {path_max - 1} bytes", str(out))
    last = path.name
    if staging:  # staged beside the folder a link points to
        with contextlib.suppress(OSError):
            last = Path(os.path.realpath(out)).name
    parts = [*path.parts[1:-1], last]
    for k, part in enumerate(parts):
        size = len(os.fsencode(part))
        extra = _STAGING_CHARS if staging and k == len(parts) - 1 else 0
        if size + extra > name_max:
            also = f" (less the {extra} characters of the folder a run is staged in beside it)" if extra else ""
            raise ParameterError(f"the output folder {out}: the name {part[:24]}... is {size} bytes long; this file "
                                 f"system takes names of up to {name_max} bytes{also}", "out",
                                 f"names of at most {name_max - extra} bytes", str(out))


def check_out(out: str | Path, command: str = "run") -> Path:
    """``out`` as a folder the ``command`` (``run``, ``sweep``, ``tune``, ``study``) may write: not
    a file, not another command's results (a run replaces its folder and would delete them; a
    sweep or a study resumes in its own), for ``run`` not a folder of other files
    (:class:`~slidingmode.errors.ParameterError`: a bad argument), and in a folder this process
    can write to (:class:`OutputError`: the environment)."""
    out = Path(out)
    _check_name_lengths(out, staging=command == "run")
    if out.exists() and not out.is_dir():
        raise ParameterError(f"the output folder {out} is a file, not a folder", "out", "a folder", str(out))
    if out.is_dir():
        try:
            entries = [p.name for p in out.iterdir()]
        except OSError as exc:
            raise _fail(exc, "reading", out) from None
        kind = folder_kind(entries)
        if kind is not None and kind[0] != command:
            raise ParameterError(f"the output folder {out} holds {kind[1]}; choose another --out", "out",
                                 f"a new, empty or {command}'s folder", str(out))
        if command == "run" and entries and kind is None:
            raise ParameterError(f"refusing to replace {out}: it holds files that slidingmode did not write (no "
                                 f"{MARKER}); choose a new or empty folder", "out", "a new, empty or slidingmode's "
                                 "folder", str(out))
    probe = _nearest_existing(Path(os.path.abspath(out)).parent)  # as the user wrote it (no symlinks resolved)
    if not probe.is_dir():
        raise ParameterError(f"the output folder {out}: {probe} is not a folder", "out", "a folder", str(out))
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"the output folder {out}: cannot write to {probe} ({_why_not_writable(probe)})", str(out))
    return out


def _why_not_writable(folder: Path) -> str:
    """Why this process cannot write to ``folder``: its file system is mounted read-only, or the
    folder's permissions."""
    try:
        readonly = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except (OSError, AttributeError):  # no statvfs (or no flag) here: say what os.access saw
        readonly = False
    return "read-only file system" if readonly else "permission denied"


@contextlib.contextmanager
def staged(out: str | Path):
    """Yield a fresh folder beside ``out`` to write a run into; when the block ends it replaces
    ``out`` (an earlier run's folder is removed only after the new one is in place). If the block
    fails for any reason, the fresh folder is removed and ``out`` is left as it was.

    An ``out`` that is a symbolic link (a ``latest`` pointing at a run) is followed: the folder it
    points to is replaced, beside itself, and the link stays."""
    out = check_out(out)
    target = Path(os.path.realpath(out))  # what is replaced: the link's target, not the link
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
        os.chmod(tmp, 0o777 & ~_umask())
    except OSError as exc:
        raise _fail(exc, "creating a folder beside", out) from None
    try:
        yield tmp
        # an interrupt during the swap is raised once it is done: between the two renames it
        # left no run at all in ``out`` (the earlier one set aside as .NAME.old-*, left behind)
        with held():
            (tmp / MARKER).write_text("written by slidingmode; this folder may be replaced by the next run into it\n")
            if target.exists():
                old = target.parent / f".{target.name}.old-{uuid.uuid4().hex[:8]}"
                os.replace(target, old)
                try:
                    os.replace(tmp, target)
                except BaseException:
                    os.replace(old, target)  # the earlier run back in its place
                    raise
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, target)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if (os_exc := _os_error(exc)) is not None:
            raise _fail(os_exc, "writing", out) from None
        raise
