"""Off the paper's path, through the command line as a user meets it: Ctrl-C and SIGTERM at any
moment, a full or read-only disk, bad arguments. Each ends in one line, with its exit code, no
traceback, no stray process and nothing half-written; an earlier run's folder is left as it was.

Interrupts are real signals to a real ``slidingmode`` process; the full and read-only disks are
real (small tmpfs mounts) where this process may mount them (root), else the test is skipped
and the injected-error test below covers the same path."""

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from slidingmode.scenario import load_scenario
from tests.conftest import short_sun2022_file

CLI = [sys.executable, "-m", "slidingmode.cli"]


def _scenario(tmp_path: Path, horizon: float, name: str = "s") -> Path:
    text = load_scenario("sun2022").text.replace("horizon = 20.0 ", f"horizon = {horizon} ")
    if horizon < 10.0:
        text = text.replace("time = 10.0", f"time = {horizon / 2}").replace("after = 10.0", f"after = {horizon / 2}")
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return p


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(x) for x in out.split()]


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(".") and (".tmp" in p.name or ".old-" in p.name)]


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    """A loop of the scenario's two controllers compiled into the session's cache (the interrupt
    tests then interrupt the runs, not the compile)."""
    tmp = tmp_path_factory.mktemp("warm")
    for ids in IDS:
        res = subprocess.run([*CLI, "run", str(_scenario(tmp, 0.01)), *_only(ids), "--out", str(tmp / "o"),
                              "--no-figures"], capture_output=True, text=True, timeout=900)
        assert res.returncode == 0, res.stderr
    return True


# as many controllers as the pool has workers (2 on these machines), and more: then the pool has
# runs queued behind the running ones, which a stopped pool's workers must not start
IDS = [("rnftsmc", "nftsmc"), ("rnftsmc", "nftsmc", "tsmc", "smc", "ctc_pd")]


def _only(ids):
    return [a for cid in ids for a in ("--only", cid)]


@pytest.mark.parametrize("ids", IDS, ids=lambda ids: f"{len(ids)}-controllers")
@pytest.mark.parametrize("sig, code, line", [(signal.SIGINT, 130, "slidingmode: interrupted"),
                                             (signal.SIGTERM, 143, "slidingmode: terminated")])
def test_a_signal_inside_the_compiled_loops_ends_the_run_at_once(warm, tmp_path, sig, code, line, ids):
    """The controllers run in the pool's worker processes, each inside its compiled loop, for
    minutes; the signal reaches the whole process group, as Ctrl-C from a terminal does."""
    out = tmp_path / "out"
    out.mkdir()
    (out / ".slidingmode-run").write_text("")
    (out / "table1.csv").write_text("an earlier run\n")
    proc = subprocess.Popen([*CLI, "run", str(_scenario(tmp_path, 600.0)), *_only(ids),
                             "--out", str(out), "--no-figures"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(_children(proc.pid)) < 2:  # the pool's workers are running
        time.sleep(0.2)
    time.sleep(2.0)
    children = _children(proc.pid)
    assert proc.poll() is None and children, "the runs did not start"
    t0 = time.time()
    os.killpg(proc.pid, sig)
    _, err = proc.communicate(timeout=30)
    assert time.time() - t0 < 3.0, "the signal took more than a few seconds to end the run"
    assert proc.returncode == code, err
    assert err.strip().splitlines() == [line], err
    time.sleep(0.5)
    assert not [c for c in children if Path(f"/proc/{c}").exists()], "a worker outlived the run"
    assert (out / "table1.csv").read_text() == "an earlier run\n"  # the earlier run, untouched
    assert _leftovers(tmp_path) == []


def _drawing(folder: Path) -> bool:
    """Whether a run staged under ``folder`` has begun writing its figures."""
    return any(p.name.startswith("fig") for d in folder.iterdir() if d.is_dir() and d.name.startswith(".")
               for p in d.rglob("*"))


@pytest.mark.parametrize("sig, code, line", [(None, 0, None), (signal.SIGINT, 130, "slidingmode: interrupted"),
                                             (signal.SIGTERM, 143, "slidingmode: terminated")])
def test_a_signal_while_the_figures_draw_is_one_line(warm, tmp_path, sig, code, line):
    """The figures are drawn by forked pool workers, which once inherited the command line's own
    SIGTERM handler: leaving the pool printed a worker's traceback, even after a run that went
    well, and an interrupt printed dozens of lines."""
    out = tmp_path / "out"
    proc = subprocess.Popen([*CLI, "run", str(_scenario(tmp_path, 0.01)), "--only", "rnftsmc", "--only", "nftsmc",
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    if sig is not None:
        deadline = time.time() + 120
        while time.time() < deadline and proc.poll() is None and not _drawing(tmp_path):
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before its figures were drawn"
        os.killpg(proc.pid, sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "Traceback" not in err and "Error" not in err, err
    if line is not None:
        assert err.strip().splitlines() == [line], err
        assert not out.exists() and _leftovers(tmp_path) == []
    else:
        assert (out / "fig2.png").exists()


def _group(pgid: int, grace: float = 1.0) -> list[str]:
    """The processes left in a process group (a stray worker of the run) ``grace`` seconds after
    the run's own process ended, with their state and command line; zombies (ended, waiting for
    init to collect them) do not count. The grace is the issue's "within about a second": a
    worker on its way out when its parent exits was once still listed (CI, 1 of 12 moments)."""
    deadline = time.monotonic() + grace
    while True:
        pids = subprocess.run(["pgrep", "-g", str(pgid)], capture_output=True, text=True).stdout.split()
        ps = subprocess.run(["ps", "-o", "pid=,stat=,args=", "-p", ",".join(pids)], capture_output=True,
                            text=True).stdout.splitlines() if pids else []
        left = [line.strip() for line in ps if len(line.split()) > 1 and not line.split()[1].startswith("Z")]
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.05)


def test_ctrl_c_at_any_moment_of_a_run_with_figures_into_an_earlier_run(warm, tmp_path):
    """Ctrl-C (to the whole process group, as a terminal and ``timeout`` send it) at moments
    spread over a run with figures into an earlier run's folder: loading, running, starting the
    figures' pools, drawing, writing, swapping the folder in. It hung about one time in ten (a
    worker that lost its pool's SIGTERM), took 2-3 s (waiting for every figure queued and for
    the tables' thread), and left .out.*.tmp or .out.old-* behind. Each must end within 2 s of
    the signal with exit 130 and one line, no process of the run left, and ``out`` holding a
    complete run (the earlier one, or the new one if the signal came as it was swapped in)."""
    out = tmp_path / "out"
    scenario = _scenario(tmp_path, 0.05)
    # the console script, as `slidingmode run` starts it: its handling of Ctrl-C is in place before
    # the package's imports, which the earliest moments (0.15 of a fast run: under a second) reach
    # (`python -m slidingmode` imports the package before any code of ours runs)
    cmd = [sys.executable, "-c", "import _slidingmode; _slidingmode.entry()", "run", str(scenario), *_only(IDS[0]),
           "--out", str(out)]
    t0 = time.monotonic()
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    took = time.monotonic() - t0
    assert first.returncode == 0, first.stderr
    files = sorted(p.name for p in out.iterdir())
    for i in range(12):
        delay = took * (0.15 + 0.8 * i / 11)
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGINT)
        t = time.monotonic()
        try:
            _, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            pytest.fail(f"Ctrl-C at {delay:.2f} s: still running 30 s later")
        ended = time.monotonic() - t
        if proc.returncode == 0:  # the run was over before the signal
            continue
        assert proc.returncode == 130, f"at {delay:.2f} s: {err}"
        assert err.strip().splitlines() == ["slidingmode: interrupted"], f"at {delay:.2f} s: {err}"
        assert ended < 2.0, f"Ctrl-C at {delay:.2f} s took {ended:.2f} s to end the run"
        assert _group(proc.pid) == [], f"at {delay:.2f} s: processes left"
        assert _leftovers(tmp_path) == [], f"at {delay:.2f} s"
        assert sorted(p.name for p in out.iterdir()) == files, f"at {delay:.2f} s"


INTERRUPT_IN_ENCODE = """
import io, signal, sys, threading, time, types
import slidingmode.results as results
from slidingmode.experiment import run_scenario, write_outputs
from slidingmode.scenario import load_scenario

main = threading.main_thread().ident


class Slow(io.BytesIO):  # trajectories.nc's buffer: HDF5 calls its write holding h5py's lock
    sent = False

    def write(self, b):
        if not Slow.sent:
            Slow.sent = True
            signal.pthread_kill(main, signal.SIGINT)  # Ctrl-C while the tables' thread encodes
        time.sleep(0.05)
        return super().write(b)


results.io = types.SimpleNamespace(BytesIO=Slow)
run = run_scenario(load_scenario(sys.argv[1]), theory=False)
write_outputs(run, sys.argv[2], workers=2)
"""


def test_ctrl_c_while_the_trajectories_encode_ends_a_script(tmp_path):
    """A script of the library's (no command line, so the interpreter's whole exit runs): Ctrl-C
    while the tables' thread encodes trajectories.nc, which the figures draw beside. The thread
    held h5py's lock in HDF5's call back into Python when the exit stopped it, and the exit, freeing
    h5py's objects, waited for the lock for ever. It must end with KeyboardInterrupt and nothing
    left."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", INTERRUPT_IN_ENCODE, str(_scenario(tmp_path, 0.05)), str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _, err = proc.communicate(timeout=90)  # the run itself takes a few seconds
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail("still running 90 s after it started")
    assert proc.returncode != 0 and err.strip().splitlines()[-1] == "KeyboardInterrupt", err
    assert not out.exists() and _leftovers(tmp_path) == []


def test_ctrl_c_while_compiling_ends_at_once(tmp_path):
    """An empty cache: the loop is compiling when the signal comes."""
    env = {**os.environ, "SLIDINGMODE_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.Popen([*CLI, "run", str(_scenario(tmp_path, 0.01)), "--only", "rnftsmc", "--out",
                             str(tmp_path / "out"), "--no-figures"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, start_new_session=True)
    time.sleep(6.0)
    assert proc.poll() is None, proc.communicate()
    t0 = time.time()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert time.time() - t0 < 5.0
    assert proc.returncode == 130 and err.strip().splitlines() == ["slidingmode: interrupted"], err
    assert not (tmp_path / "out").exists()
    cache = next((tmp_path / "cache").iterdir())
    assert not [p for p in cache.iterdir() if p.suffix == ".tmp"]


def _mount_tmpfs(path: Path, size: str, readonly: bool = False) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    opts = f"size={size}" + (",ro" if readonly else "")
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True).returncode == 0
    return ok


def _umount(path: Path) -> None:
    subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_a_full_disk_is_one_line_and_leaves_the_earlier_run(warm, tmp_path):
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "1500k"):
        pytest.skip("cannot mount a tmpfs here (needs root); test_a_failed_write_leaves_the_earlier_run covers it")
    try:
        out = disk / "out"
        small = subprocess.run([*CLI, "run", str(_scenario(tmp_path, 0.01, "small")), "--only", "rnftsmc", "--only",
                                "nftsmc", "--out", str(out), "--no-figures"], capture_output=True, text=True,
                               timeout=600)
        assert small.returncode == 0, small.stderr
        before = {p.name: p.read_bytes() for p in out.iterdir()}
        big = subprocess.run([*CLI, "run", str(_scenario(tmp_path, 8.0, "big")), "--only", "rnftsmc", "--only",
                              "nftsmc", "--out", str(out), "--no-figures"], capture_output=True, text=True, timeout=600)
        assert big.returncode == 1
        lines = big.stderr.strip().splitlines()
        assert len(lines) == 1 and "No space left on device" in lines[0] and str(disk) in lines[0], big.stderr
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # all old, not a mix
        assert _leftovers(disk) == []
    finally:
        _umount(disk)


def test_a_pdf_on_a_full_disk_is_the_disk_error(tmp_path):
    """matplotlib's PDF writer, when the disk fills up, often fails again in its clean-up (an
    AttributeError or a zlib error raised while handling the OSError): still one OutputError
    naming the file, and no temporary file left. A plain bug stays itself."""
    import errno

    from matplotlib.figure import Figure

    from slidingmode import io
    from slidingmode.errors import OutputError, ParameterError

    def fails_in_clean_up(kind, suppress=False):
        try:
            raise OSError(errno.ENOSPC, "No space left on device")
        except OSError:
            if suppress:
                raise kind("'Stream' object has no attribute 'pos'") from None
            raise kind("'Stream' object has no attribute 'pos'")  # noqa: B904  (as matplotlib raises it)

    import zlib

    for kind in (AttributeError, zlib.error):
        with pytest.raises(OutputError, match=r"writing .*fig.pdf failed: No space left on device"):
            with io.atomic_path(tmp_path / "fig.pdf"):
                fails_in_clean_up(kind)
    # a bug, bad input or an interrupt raised while an OSError was handled stays itself
    for kind, suppress in ((AttributeError, True), (TypeError, False), (KeyboardInterrupt, False),
                           (ParameterError, False)):
        with pytest.raises(kind):
            with io.atomic_path(tmp_path / "fig.pdf"):
                fails_in_clean_up(kind, suppress)
    with pytest.raises(AttributeError, match="a bug"):
        with io.atomic_path(tmp_path / "fig.pdf"):
            raise AttributeError("a bug")
    assert _leftovers(tmp_path) == []
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "400k"):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        fig = Figure()
        fig.subplots().plot(np.random.default_rng(1).random(5000))
        kinds = set()
        for fill in range(0, 400, 23):  # the disk fills up at every stage of the PDF
            for p in disk.iterdir():
                p.unlink()
            with contextlib.suppress(OSError):
                (disk / "fill").write_bytes(b"x" * fill * 1024)
            try:
                with io.atomic_path(disk / "fig.pdf") as tmp:
                    fig.savefig(tmp, format="pdf")
            except OutputError as exc:
                kinds.add("OutputError")
                assert "No space left on device" in str(exc), exc
            assert [p.name for p in disk.iterdir() if p.suffix == ".tmp"] == []
        assert "OutputError" in kinds
    finally:
        _umount(disk)


def test_a_read_only_folder_is_refused_before_any_work(tmp_path):
    disk = tmp_path / "ro"
    if not _mount_tmpfs(disk, "1m", readonly=True):
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        t0 = time.time()
        res = subprocess.run([*CLI, "run", "sun2022", "--out", str(disk / "out")], capture_output=True, text=True,
                             timeout=120)
        assert res.returncode == 1 and time.time() - t0 < 30  # refused before the runs
        assert res.stderr.strip().splitlines() == [f"slidingmode: error: the output folder {disk / 'out'}: cannot write to "
                                                   f"{disk} (read-only file system)"]
    finally:
        _umount(disk)


def test_a_failed_write_leaves_the_earlier_run(tmp_path, monkeypatch):
    """The same as the full disk, injected: any failure inside the staged folder keeps the old one."""
    import errno

    from slidingmode import io
    from slidingmode.errors import OutputError

    out = tmp_path / "out"
    with io.staged(out) as d:
        io.write_text(d / "a.csv", "old\n")
    assert (out / "a.csv").read_text() == "old\n"

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OutputError, match=r"writing .*b.csv failed: No space left on device"):
        with io.staged(out) as d:
            io.write_text(d / "a.csv", "new\n")
            monkeypatch.setattr(io.os, "replace", full)
            io.write_text(d / "b.csv", "new\n")
    monkeypatch.undo()
    assert (out / "a.csv").read_text() == "old\n" and not (out / "b.csv").exists()
    assert _leftovers(tmp_path) == []
    with pytest.raises(KeyboardInterrupt):  # an interrupt in the middle: the same
        with io.staged(out) as d:
            io.write_text(d / "a.csv", "new\n")
            raise KeyboardInterrupt
    assert (out / "a.csv").read_text() == "old\n" and _leftovers(tmp_path) == []


def test_output_files_follow_the_umask(tmp_path):
    from slidingmode import io

    old = os.umask(0o027)
    try:
        with io.staged(tmp_path / "out") as d:
            io.write_text(d / "a.csv", "x\n")
    finally:
        os.umask(old)
    assert oct(os.stat(tmp_path / "out" / "a.csv").st_mode & 0o777) == oct(0o640)
    assert oct(os.stat(tmp_path / "out").st_mode & 0o777) == oct(0o750)


@pytest.mark.parametrize("args, code, message", [
    (["run", "sun2022", "--out", "FILE"], 2, "the output folder {FILE} is a file, not a folder"),
    (["run", "sun2022", "--out", "FILE/sub"], 2, "the output folder {FILE}/sub: {FILE} is not a folder"),
    (["run", "sun2022", "--out", "HOME"], 2,
     "refusing to replace {HOME}: it holds files that slidingmode did not write (no .slidingmode-run); choose a new or "
     "empty folder"),
    (["run", "sun2023"], 2, "scenario 'sun2023' is neither a built-in scenario (panda, sun2022, ur5) nor a file "
                            "(did you mean 'sun2022'?)"),
    (["run", "sun2022", "--only", "rnftmsc"], 2,
     "no controller 'rnftmsc' in scenario 'sun2022' (did you mean 'rnftsmc'?); it has rnftsmc, nftsmc, nftsmc_bl, tsmc, "
     "yang2011, boukattaya2018, ctc_pd, smc"),
    (["bench", "sun2022", "--repeat", "0"], 2, "repeat must be an integer >= 1, got 0"),
    (["run", "sun2022", "--out", "LONG/x"], 2, f"the output folder LONG/x: the name {'a' * 24}... is 300 bytes long; "
                                               "this file system takes names of up to 255 bytes"),
    (["sweep", "sun2022", "--samples", "2", "--out", "DEEP"], 2,
     "the output folder DEEP40...: its path is 5000 bytes long; this file system takes paths of up to 4095"),
    (["plot", "MISSING"], 2, "MISSING does not exist"),
])
def test_bad_arguments_are_one_line_before_any_work(tmp_path, args, code, message):
    f = tmp_path / "a-file"
    f.write_text("x")
    home = tmp_path / "home"
    home.mkdir()
    (home / "notes.txt").write_text("mine")
    deep = str(tmp_path / "d")
    deep += "/" + "d" * (5000 - len(deep) - 1)  # 5000 bytes: longer than PATH_MAX
    names = {"{FILE}": str(f), "{HOME}": str(home), "LONG": str(tmp_path / ("a" * 300)), "MISSING": str(tmp_path / "no"),
             "DEEP40": deep[:40], "DEEP": deep}
    args = [a.replace("FILE", str(f)).replace("HOME", str(home)).replace("LONG", names["LONG"])
            .replace("MISSING", names["MISSING"]).replace("DEEP", deep) for a in args]
    t0 = time.time()
    res = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    want = message
    for k, v in names.items():
        want = want.replace(k, v)
    assert res.returncode == code
    assert res.stderr.strip().splitlines() == [f"slidingmode: error: {want}"], res.stderr
    assert (home / "notes.txt").read_text() == "mine" and f.read_text() == "x"
    assert time.time() - t0 < 30  # refused before any simulation


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_an_empty_out_is_refused_not_taken_for_the_default(tmp_path, command):
    res = subprocess.run([*CLI, command, "sun2022", "--out", ""], capture_output=True, text=True, timeout=120,
                         cwd=tmp_path)
    assert res.returncode == 2 and res.stderr.strip().splitlines() == [
        f"slidingmode {command}: error: argument --out: must be a folder's path, got an empty one (see slidingmode "
        f"{command} --help)"]
    assert list(tmp_path.iterdir()) == []  # no results/ made


def test_debug_shows_the_traceback(tmp_path):
    res = subprocess.run([*CLI, "--debug", "run", "sun2023"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "Traceback" in res.stderr
    res = subprocess.run([*CLI, "run", "sun2023"], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "SLIDINGMODE_DEBUG": "1"})
    assert "Traceback" in res.stderr
    res = subprocess.run([*CLI, "run", "sun2023"], capture_output=True, text=True, timeout=120)
    assert "Traceback" not in res.stderr


def test_version_and_every_flag_has_help():
    import argparse

    from slidingmode import __version__
    from slidingmode.cli import parser

    for cli in (CLI, [sys.executable, "-m", "slidingmode"]):  # python -m slidingmode is the command too
        res = subprocess.run([*cli, "--version"], capture_output=True, text=True, timeout=60)
        assert res.returncode == 0 and res.stdout.strip() == f"slidingmode {__version__}"

    def walk(p: argparse.ArgumentParser, where: str):
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, f"{where} {name}")
            elif not isinstance(action, argparse._HelpAction | argparse._VersionAction):
                assert action.help, (where, action.option_strings or action.dest)
                assert "``" not in action.help, (where, action.help)  # no raw reST markup in --help
        assert "``" not in (p.description or ""), where

    walk(parser(), "slidingmode")
    res = subprocess.run([*CLI, "run", "--help"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and "--only ID" in res.stdout and "--add-controllers FILE" in res.stdout


def test_a_symlinked_out_replaces_the_folder_it_points_to_and_keeps_the_link(tmp_path):
    """``--out latest`` where ``latest -> real/run1``: run1 gets the new files, the link stays a
    link, and nothing is left beside either."""
    from slidingmode import io

    real = tmp_path / "real"
    with io.staged(real / "run1") as d:
        io.write_text(d / "a.csv", "old\n")
    (tmp_path / "latest").symlink_to("real/run1")
    with io.staged(tmp_path / "latest") as d:
        io.write_text(d / "a.csv", "new\n")
    assert (tmp_path / "latest").is_symlink() and os.readlink(tmp_path / "latest") == "real/run1"
    assert (real / "run1" / "a.csv").read_text() == "new\n"
    assert _leftovers(tmp_path) == [] and _leftovers(real) == [] and sorted(os.listdir(real)) == ["run1"]
    (tmp_path / "dangling").symlink_to("real/run2")  # a link to a folder not made yet: made there
    with io.staged(tmp_path / "dangling") as d:
        io.write_text(d / "a.csv", "two\n")
    assert (tmp_path / "dangling").is_symlink() and (real / "run2" / "a.csv").read_text() == "two\n"
    assert _leftovers(real) == []


def test_a_run_where_every_controller_diverged_leaves_the_earlier_run(tmp_path):
    """Nothing succeeded, so nothing is written: the earlier folder stays byte for byte, and the
    command says which runs diverged and exits 1."""
    out = tmp_path / "keep"
    good = subprocess.run([*CLI, "run", str(short_sun2022_file(tmp_path, "good")), "--out", str(out), "--no-figures"],
                          capture_output=True, text=True, timeout=600)
    assert good.returncode == 0, good.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    bad = subprocess.run([*CLI, "run", str(short_sun2022_file(tmp_path, "bad", max_abs=0.5)), "--out", str(out),
                          "--no-figures", "-q"], capture_output=True, text=True, timeout=600)
    assert bad.returncode == 1 and "Traceback" not in bad.stderr
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 3 and all("diverged" in line for line in lines), bad.stderr
    assert "'rnftsmc'" in lines[0] and "'nftsmc'" in lines[1] and "exceeded max_abs = 0.5" in lines[0]
    assert lines[2] == f"slidingmode: every run diverged: nothing written ({out} left as it was)"
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert _leftovers(tmp_path) == []
    # one of two diverging: the other's results are written, and the exit is still 1
    half = subprocess.run([*CLI, "run", str(short_sun2022_file(tmp_path, "half", max_torque=190.0)), "--out", str(out),
                           "--no-figures", "-q"], capture_output=True, text=True, timeout=600)
    assert half.returncode == 1, half.stderr  # rnftsmc's 200 N m exceed the bound, nftsmc's 181 do not
    assert half.stderr.strip().splitlines() == [line for line in half.stderr.strip().splitlines()
                                                if "controller 'rnftsmc'" in line and "max_torque = 190" in line]
    assert (out / "metrics.csv").read_text().count("\nnftsmc,") == 2 and "rnftsmc" not in (out / "metrics.csv").read_text()


def _results_folders(tmp_path: Path) -> dict[str, Path]:
    """A folder as each command leaves it (the names that tell them, with stand-in contents)."""
    folders = {}
    for kind, names in (("RUN", [".slidingmode-run", "metrics.csv", "trajectories.nc"]),
                        ("TUNE", ["study.db", "trials.csv", "best.toml"]),
                        ("SWEEP", ["chunks/chunk_0_00000.parquet", "sweep.json", "runs.parquet", "summary.csv"]),
                        ("STUDY", ["ranking.md", "ranking.json", "tune/a/study.db"])):
        folder = tmp_path / kind.lower()
        for name in names:
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_text(f"{kind} {name}")
        folders[kind] = folder
    return folders


_TUNE = ["tune", "sun2022", "--controller", "rnftsmc", "--trials", "1", "--workers", "1"]
_SWEEP = ["sweep", "sun2022", "--samples", "1", "--workers", "1"]
_STUDY = ["study", "sun2022-ranking", "--trials", "1", "--samples", "2", "--workers", "1"]
_HOLDS = {"RUN": "a run's results (.slidingmode-run)", "TUNE": "a tuning study (study.db)",
          "SWEEP": "a Monte Carlo sweep (chunks/)", "STUDY": "a study (ranking.md)"}


@pytest.mark.parametrize("args, other", [
    (["run", "sun2022"], "TUNE"), (["run", "sun2022"], "SWEEP"), (["run", "sun2022"], "STUDY"),
    (_TUNE, "RUN"), (_TUNE, "SWEEP"), (_SWEEP, "RUN"), (_SWEEP, "TUNE"), (_STUDY, "RUN"), (_STUDY, "TUNE"),
], ids=lambda a: a[0] if isinstance(a, list) else a)
def test_an_out_holding_another_commands_results_is_refused_before_any_work(tmp_path, args, other):
    """A run replaces its folder (it would delete a study's database); a sweep or tuning writes
    and resumes in its own: each refuses another command's folder, saying what it holds, and
    leaves it as it was."""
    folders = _results_folders(tmp_path)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    t0 = time.time()
    res = subprocess.run([*CLI, *args, "--out", str(folders[other])], capture_output=True, text=True, timeout=120,
                         cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [f"slidingmode: error: the output folder {folders[other]} holds "
                                               f"{_HOLDS[other]}; choose another --out"]
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before
    assert time.time() - t0 < 30  # refused before any simulation


def test_each_command_may_write_its_own_kind_of_folder():
    """The check lets a rerun into a command's own folder through (a sweep or tuning resumes there,
    a run replaces its own); only another command's is refused."""
    from slidingmode.io import folder_kind

    assert folder_kind([".slidingmode-run", "metrics.csv"]) == ("run", "a run's results (.slidingmode-run)")
    assert folder_kind([".slidingmode-run", "study.db"])[0] == "tune"  # a run folder tuned into: the study wins
    assert folder_kind(["chunks", "summary.csv"])[0] == "sweep" and folder_kind(["notes.txt"]) is None


@pytest.mark.parametrize("command, other", [("run", "RUN"), ("tune", "TUNE"), ("sweep", "SWEEP"), ("study", "STUDY")])
def test_check_out_lets_a_command_rewrite_its_own_folder(tmp_path, command, other):
    from slidingmode.io import check_out

    folder = _results_folders(tmp_path)[other]
    assert check_out(folder, command) == folder


def test_a_signal_after_the_command_finished_does_not_kill_its_exit():
    """Once a command has done its work, the interpreter's exit puts the signals' default handling
    back, and a Ctrl-C then killed the process by the signal (status -2, no line) after a complete
    run (3 of 36 moments near a run's end). The console script ignores both signals once ``main``
    returned a result of its own: seen from an exit handler, which runs during that exit."""
    code = ("import atexit, signal, sys\n"
            "atexit.register(lambda: print('ignored:', *(signal.getsignal(s) == signal.SIG_IGN"
            " for s in (signal.SIGINT, signal.SIGTERM)), file=sys.stderr))\n"
            "sys.argv = ['slidingmode', 'list', 'laws']\n"
            "from _slidingmode import entry\n"
            "entry()\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip().splitlines()[-1] == "ignored: True True", r.stderr


_HALF_BUILT = """
import sys
from slidingmode import cli


class HalfBuilt:  # as pyparsing's Forward, interrupted in its __init__: its __del__ fails
    def __del__(self):
        raise AttributeError("'HalfBuilt' object has no attribute 'expr'")


HalfBuilt()  # before the command: Python's own hook prints it


def interrupted():
    raise KeyboardInterrupt


kept = HalfBuilt()  # collected at the exit, after the interrupt's line
cli.parser = interrupted  # the Ctrl-C lands while the command starts
sys.argv = ["slidingmode", "--version"]
cli.entry()
"""


def test_after_an_interrupt_a_half_built_objects_destructor_prints_nothing():
    """An interrupt can leave an object half-built (pyparsing's, inside matplotlib's mathtext
    parser, seen once in the any-moment test), whose ``__del__`` then fails when collected: after
    the one line the console script prints nothing more; before an interrupt Python's own hook
    still reports such a failure."""
    out = subprocess.run([sys.executable, "-c", _HALF_BUILT], capture_output=True, text=True, timeout=120)
    assert out.returncode == 130, out.stderr
    lines = out.stderr.strip().splitlines()
    assert lines[0].startswith("Exception ignored") and lines[-1] == "slidingmode: interrupted", out.stderr
    assert sum("Exception ignored" in line for line in lines) == 1, out.stderr
