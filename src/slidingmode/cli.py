"""The ``slidingmode`` command line: a thin layer over the library.

Every command takes a built-in scenario name or a scenario file. Errors are one line on standard
error (exit 2 for bad input, 1 for a run that diverged or a failed environment: a full disk, a
database); Ctrl-C ends with exit 130 and SIGTERM with 143, each with one line and nothing left
behind. ``--debug`` (or ``SLIDINGMODE_DEBUG=1``) shows the traceback of an error, for bug reports.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import signal
import sys
import time
import traceback

from slidingmode import __version__
from slidingmode.errors import OutputError, ParameterError, SimulationDivergedError, StorageError

LISTS = ("laws", "surfaces", "reaching", "switching", "observers", "robots", "scenarios")


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every ``finally`` and cleanup runs."""


def _load(source: str, extra: str | None = None):
    from slidingmode.scenario import load_scenario

    sc = load_scenario(source)
    if extra:
        from slidingmode.studies.tune import merge_controllers

        sc = merge_controllers(sc, extra)
    return sc


def _folder(text: str) -> str:
    """An ``--out`` value: a folder's path, not empty (an empty one would silently mean the default)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a folder's path, got an empty one")
    return text


def _default_out(sc) -> str:
    return os.path.join("results", sc.name)


def _command_line(argv) -> str:
    return " ".join(["slidingmode", *argv])


def _run(args, fb, argv) -> int:
    from slidingmode.errors import ScenarioError, SimulationDivergedError
    from slidingmode.experiment import format_table, mujoco_comparison, run_scenario, table1_rows, write_outputs
    from slidingmode.io import check_out
    from slidingmode.simulation.batch import missing_loops

    t0 = time.perf_counter()
    sc = _load(args.scenario, args.add_controllers)
    out = args.out or _default_out(sc)
    check_out(out)  # before any work
    only = args.only
    if only:
        for cid in only:
            sc.controller(cid)
    mujoco = args.mujoco_controller or ("rnftsmc" if args.mujoco else None)  # the controller to compare
    ids = [c.id for c in sc.controllers]
    if mujoco and mujoco not in ids:  # before any work
        from slidingmode.params import did_you_mean

        hint = "" if args.mujoco_controller else "; choose one with --mujoco-controller ID"
        raise ScenarioError(f"--mujoco compares the controller {mujoco!r}, which scenario {sc.name!r} does not have"
                            f"{did_you_mean(mujoco, ids)}; it has {', '.join(ids)}{hint}", "controller",
                            "a controller id", mujoco)
    from slidingmode.experiment import scenario_jobs

    specs = sc.controllers if not only else [sc.controller(c) for c in only]
    jobs = scenario_jobs(sc, specs)
    missing = missing_loops(jobs)
    if missing:
        from slidingmode.feedback import estimate_compile

        est = sum(estimate_compile(lp) for lp in missing)
        laws = sum(len(lp.laws) for lp in missing)
        fb.phase(f"compiling the closed loop ({laws} law{'s' if laws != 1 else ''}; about {est:.0f} s, once: later "
                 "runs load it from the cache)")
    fb.phase(f"running {len(jobs)} controller{'s' if len(jobs) != 1 else ''} of {sc.name} over {sc.horizon:g} s")
    run = run_scenario(sc, only, theory=not only)
    if not run.results:  # every run diverged: nothing to write, and an earlier run's folder stays as it was
        for exc in run.failed.values():
            print(f"slidingmode: {exc}", file=sys.stderr)
        print(f"slidingmode: every run diverged: nothing written ({out} left as it was)", file=sys.stderr)
        return 1
    if mujoco:
        fb.phase(f"running {mujoco} with MuJoCo as the true plant")
        try:
            run.engines = mujoco_comparison(sc, mujoco)
        except SimulationDivergedError as exc:  # the controllers' files are written all the same
            run.failed["mujoco comparison"] = exc
    fb.phase("drawing figures and writing files" if not args.no_figures else "writing files")
    paths = write_outputs(run, out, figures=not args.no_figures, command=_command_line(argv))
    if run.results:
        print(format_table(table1_rows(run)))
    for exc in run.failed.values():
        print(f"slidingmode: {exc}", file=sys.stderr)
    print(f"\nwrote {len(paths)} files to {out} in {time.perf_counter() - t0:.1f} s")
    return 1 if run.failed else 0


def _list(args) -> int:
    from slidingmode.params import registry

    what = args.what
    families = {"laws": "law", "surfaces": "surface", "reaching": "reaching", "switching": "switching",
                "observers": "observer"}
    if what in families:
        for name, cls in sorted(registry(families[what]).items()):
            eq = f"; eqs {cls.equations}" if cls.equations else ""
            tag = " (reconstruction)" if cls.reconstruction else ""
            print(f"{name:16s} {cls.title or cls.__name__}{tag}")
            print(f"{'':16s} {cls.source}{eq}")
            for row in cls.describe_params():
                tune = f", tune {row['tune']}" if row["tune"] else ""
                cons = f", {row['constraint']}" if row["constraint"] else ""
                print(f"{'':16s}   {row['name']}: {row['shape']}{cons}, default {row['default']}{tune}")
        return 0
    if what == "robots":
        from collections import Counter

        from slidingmode.robots import list_robots

        for r in list_robots():
            counts = Counter(r["joint_types"]).most_common()  # e.g. "4 revolute, 3 continuous"
            kinds = counts[0][0] if len(counts) == 1 else ", ".join(f"{c} {k}" for k, c in counts)
            print(f"{r['name']:22s} {r['joints']} joints ({kinds})  {r['description']}")
        return 0
    from slidingmode.scenario import builtin_names, load_scenario

    for name in builtin_names():
        sc = load_scenario(name)
        print(f"{name:12s} {sc.description}")
    return 0


def _scenario(args) -> int:
    from slidingmode.scenario import builtin_names, dump_toml

    if args.scmd == "list":
        for name in builtin_names():
            print(name)
        return 0
    sc = _load(args.scenario)
    sys.stdout.write(dump_toml(sc) if args.resolved else sc.text)
    return 0


def _robot(args) -> int:
    from slidingmode.robots import format_robot_info, robot_info

    options = {k: v for k, v in (("controlled", args.controlled), ("locked", args.locked), ("tip", args.tip)) if v}
    print(format_robot_info(robot_info(args.robot, **options)))
    return 0


def _loop(args) -> int:
    from slidingmode.experiment import scenario_jobs
    from slidingmode.simulation.batch import shared_loops
    from slidingmode.simulation.compose import loop_source

    sc = _load(args.scenario)
    specs = [sc.controller(args.controller)] if args.controller else sc.controllers
    jobs = scenario_jobs(sc, specs)
    loops = shared_loops(jobs) if not args.controller else [jobs[0].own_loop()]
    seen = set()
    for lp in loops:
        key, src = loop_source(lp)
        if key not in seen:
            seen.add(key)
            sys.stdout.write(src)
    return 0


def _bench(args) -> int:
    from slidingmode.bench import bench, format_bench

    b = bench(_load(args.scenario), args.controller, args.repeat)
    print(json.dumps(b) if args.json else format_bench(b))
    return 0


def _sweep(args, fb) -> int:
    from slidingmode.studies.sweep import every_sample_diverged, run_sweep

    t0 = time.perf_counter()
    sc = _load(args.scenario, args.add_controllers)
    paths = run_sweep(sc, args.samples, args.seed, args.out or os.path.join("results", f"{sc.name}-sweep"),
                      args.workers, args.chunk, not args.no_figures, progress=fb.enabled, scheduler=args.scheduler)
    print(f"wrote {len(paths)} files in {time.perf_counter() - t0:.1f} s")
    lost = every_sample_diverged(paths["runs"])  # flagged rows are data; a controller with no finished run is not
    for line in lost:
        print(f"slidingmode: {line}", file=sys.stderr)
    return 1 if lost else 0


def _tune(args, fb) -> int:
    from slidingmode.errors import JOINT_SIGNALS
    from slidingmode.studies.tune import run_tune

    sc = _load(args.scenario)
    res = run_tune(sc, args.controller, args.trials, args.out or os.path.join("results", f"{sc.name}-tune"),
                   args.storage, args.seed, args.workers, args.scheduler, args.batch, args.samples,
                   progress=fb.enabled)
    if res["all_diverged"]:
        first = res["first_diverged"]
        t = "" if first["diverged_t"] is None else f" at t = {first['diverged_t']:.6g} s"
        what, i = first["diverged_signal"], first.get("diverged_index")
        if i is not None:  # the joint, or the state's entry
            what += f" of joint {i}" if what in JOINT_SIGNALS else f" {i}"
        print(f"slidingmode: every trial of controller {args.controller!r} diverged ({res['trials']} of "
              f"{res['trials']}; trial {first['trial']}{t}, {what}): no best gains, no best.toml "
              f"written; the trials are in {res['paths']['trials']}", file=sys.stderr)
        return 1
    print(f"{res['trials']} trials in {res['storage']}; best objective {res['best_value']:.6g} with "
          f"{res['best_params']}; wrote {res['paths']['best']}")
    return 0


def _study(args, fb) -> int:
    from slidingmode.studies.ranking import run_ranking

    res = run_ranking(args.out or os.path.join("results", args.study), args.trials, args.samples, args.seed,
                      args.tune_samples, args.batch, args.workers, args.scheduler, args.condition,
                      progress=fb.enabled)
    print(res["report"])
    print(f"wrote {res['paths']['report']} in {res['seconds']:.0f} s")
    return 0


def _plot(args) -> int:
    from slidingmode.results import redraw

    paths = redraw(args.folder)
    print(f"drew {len(paths)} files in {args.folder}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse, with a bad argument in one line (argparse prints the whole usage first)."""

    def error(self, message: str):
        import re

        from slidingmode.params import did_you_mean

        hint = ""
        m = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if m:  # a near miss of a command or a choice
            hint = did_you_mean(m[1], re.findall(r"'([^']*)'", m[2]))
        self.exit(2, f"{self.prog}: error: {message}{hint} (see {self.prog} --help)\n")


def parser() -> argparse.ArgumentParser:
    def common(suppress: bool) -> argparse.ArgumentParser:
        c = argparse.ArgumentParser(add_help=False)
        kw = {"default": argparse.SUPPRESS} if suppress else {}
        c.add_argument("--quiet", "-q", action="store_true", help="print no progress on standard error", **kw)
        c.add_argument("--debug", action="store_true", help="show the traceback of an error (also SLIDINGMODE_DEBUG=1)",
                       **kw)
        return c

    p = _Parser(prog="slidingmode", parents=[common(False)],
                description="Robust sliding-mode tracking control of robot manipulators: reproduce Sun (2022), "
                            "run your own scenarios, laws and robots.")
    p.add_argument("--version", action="version", version=f"slidingmode {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")
    shared = [common(True)]
    add_parser = sub.add_parser

    def add(name, **kw):
        return add_parser(name, parents=shared, **kw)

    sub.add_parser = add

    def runner(name: str, help_: str):
        rp = sub.add_parser(name, help=help_, description=help_)
        rp.add_argument("scenario", help="a built-in scenario (sun2022, panda, ur5; see `slidingmode list scenarios`)"
                                         " or a scenario TOML file")
        rp.add_argument("--out", metavar="DIR", type=_folder, help="output folder (default: results/NAME); an earlier "
                                                                   "run there is replaced only once the new one is complete")
        rp.add_argument("--no-figures", action="store_true", help="write the tables, trajectories and report only")
        rp.add_argument("--only", action="append", metavar="ID", help="run only this controller id (repeatable)")
        rp.add_argument("--add-controllers", metavar="FILE",
                        help="add the [[controllers]] of a TOML fragment (e.g. the best.toml that tune writes); "
                             "one with an id of the scenario replaces that controller")
        rp.add_argument("--mujoco", action="store_true",
                        help="also run a controller (rnftsmc, or --mujoco-controller's) with the true plant on MuJoCo "
                             "and compare in the report")
        rp.add_argument("--mujoco-controller", metavar="ID", help="the controller --mujoco runs (default rnftsmc; "
                                                                  "implies --mujoco)")
        rp.set_defaults(fn=_run)

    runner("reproduce", "run every controller of a scenario and write its tables, trajectories, figures and report")
    runner("run", "the same as reproduce (for your own scenario files)")
    bp = sub.add_parser("bench", help="time one run of a scenario's controller (min and median of N, once compiled)")
    bp.add_argument("scenario", nargs="?", default="sun2022", help="built-in name or TOML file (default sun2022)")
    bp.add_argument("--controller", metavar="ID", help="controller id (default rnftsmc, else the first)")
    bp.add_argument("--repeat", type=int, default=10, help="timed runs after the warm-up (default 10)")
    bp.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    bp.set_defaults(fn=_bench)
    wp = sub.add_parser("sweep", help="Monte Carlo sweep over the scenario's [sweep] distributions (resumable)")
    wp.add_argument("scenario", help="built-in name or TOML file")
    wp.add_argument("--samples", type=int, required=True, help="number of Monte Carlo samples")
    wp.add_argument("--seed", type=int, default=0, help="seed of the samples (default 0)")
    wp.add_argument("--workers", type=int, default=None,
                    help="Dask workers of a local cluster (default: one per core; 1: in this process, no Dask)")
    wp.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask cluster, e.g. tcp://10.0.0.5:8786")
    wp.add_argument("--chunk", type=int, default=8, help="samples per saved chunk (the unit of resumption)")
    wp.add_argument("--out", metavar="DIR", type=_folder, help="output folder (default: results/NAME-sweep)")
    wp.add_argument("--no-figures", action="store_true", help="write the tables only")
    wp.add_argument("--add-controllers", metavar="FILE",
                    help="add the [[controllers]] of a TOML fragment; one with an id of the scenario replaces it")
    wp.set_defaults(fn=_sweep)
    tp = sub.add_parser("tune", help="tune one controller's gains with Optuna (resumable through its storage)")
    tp.add_argument("scenario", help="built-in name or TOML file")
    tp.add_argument("--controller", metavar="ID", required=True, help="the controller id to tune")
    tp.add_argument("--trials", type=int, required=True, help="completed trials to reach (a rerun continues)")
    tp.add_argument("--storage", metavar="URL", help="Optuna storage URL (default: SQLite in --out)")
    tp.add_argument("--seed", type=int, default=0, help="seed of the sampler (default 0)")
    tp.add_argument("--samples", type=int, help="score each trial over this many Monte Carlo samples of [sweep] "
                                                "(default: [tuning] samples, else the scenario's own run)")
    tp.add_argument("--batch", type=int, default=4, help="trials asked together (results depend on it, not on workers)")
    tp.add_argument("--workers", type=int, default=None,
                    help="Dask workers of a local cluster (default: one per core; 1: in this process, no Dask)")
    tp.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask cluster")
    tp.add_argument("--out", metavar="DIR", type=_folder, help="output folder (default: results/NAME-tune)")
    tp.set_defaults(fn=_tune)
    yp = sub.add_parser("study", help="run a built-in study (resumable with the same --out)")
    yp.add_argument("study", choices=["sun2022-ranking"], help="the study")
    yp.add_argument("--out", metavar="DIR", type=_folder, help="output folder (default: results/STUDY)")
    yp.add_argument("--trials", type=int, default=24, help="Optuna trials per controller (the same for all)")
    yp.add_argument("--samples", type=int, default=12, help="Monte Carlo samples per condition")
    yp.add_argument("--tune-samples", type=int, default=0,
                    help="score each trial over this many Monte Carlo samples (default 0: the scenario's run)")
    yp.add_argument("--batch", type=int, default=4, help="trials asked together")
    yp.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    yp.add_argument("--condition", action="append", metavar="NAME", help="only this condition (repeatable)")
    yp.add_argument("--workers", type=int, default=None,
                    help="Dask workers of a local cluster (default: one per core; 1: in this process, no Dask)")
    yp.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask cluster")
    yp.set_defaults(fn=_study)
    sp = sub.add_parser("scenario", help="show or list scenarios")
    ssub = sp.add_subparsers(dest="scmd", required=True, metavar="ACTION")
    sh = ssub.add_parser("show", help="print a scenario file as written (comments kept); --resolved: every value")
    sh.add_argument("scenario", help="built-in name or TOML file")
    sh.add_argument("--resolved", action="store_true", help="print the fully resolved scenario instead")
    ssub.add_parser("list", help="list the built-in scenarios")
    sp.set_defaults(fn=_scenario)
    lp = sub.add_parser("list", help="list the laws, surfaces, reaching laws, switching functions, observers, robots "
                                     "or scenarios, with their parameters, sources and equations")
    lp.add_argument("what", nargs="?", choices=LISTS, default="laws", help="what to list (default: laws)")
    lp.set_defaults(fn=_list)
    rp = sub.add_parser("robot", help="inspect a robot")
    rsub = rp.add_subparsers(dest="rcmd", required=True, metavar="ACTION")
    rs = rsub.add_parser("show", help="joints, limits, masses and home pose of a robot (a name or a URDF file)")
    rs.add_argument("robot", help="a built-in robot name (see `slidingmode list robots`) or a URDF file")
    rs.add_argument("--controlled", action="append", metavar="JOINT", help="a controlled joint (repeatable)")
    rs.add_argument("--locked", action="append", metavar="JOINT", help="a locked joint (repeatable)")
    rs.add_argument("--tip", metavar="LINK", help="the tip link")
    rp.set_defaults(fn=_robot)
    op = sub.add_parser("loop", help="print the generated source of a scenario's compiled loop")
    osub = op.add_subparsers(dest="lcmd", required=True, metavar="ACTION")
    ls = osub.add_parser("show", help="print the loop (every controller's, or one's own)")
    ls.add_argument("scenario", help="built-in name or TOML file")
    ls.add_argument("--controller", metavar="ID", help="only this controller's own loop")
    op.set_defaults(fn=_loop)
    pp = sub.add_parser("plot", help="redraw the figures of a run folder from its files (and report.html with them)")
    pp.add_argument("folder", help="a folder written by reproduce or run")
    pp.set_defaults(fn=_plot)
    return p


def _on_sigterm(signum, frame):
    raise Terminated()


def _early(handler) -> bool:
    """Whether ``handler`` is the console script's (``_slidingmode``), which ends the command
    at once while it loads."""
    return getattr(handler, "slidingmode_early", False)


class _QuietAfterAnInterrupt:
    """The console script's ``sys.unraisablehook``: Python's own, until ``main`` has ended a
    command on a Ctrl-C or a SIGTERM (its one line said). After that, an object the interrupted
    code left half-built can fail in its ``__del__`` when collected (pyparsing's, interrupted
    while matplotlib built its mathtext parser: an ``AttributeError`` traceback printed after
    the line, seen once), which says nothing the line does not."""

    ended = False

    def __call__(self, unraisable) -> None:
        if not self.ended:
            sys.__unraisablehook__(unraisable)


_after_interrupt = _QuietAfterAnInterrupt()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    import threading

    from slidingmode._signals import guarded_signals

    previous = {}
    debug = os.environ.get("SLIDINGMODE_DEBUG") == "1"
    try:
        # inside the try: an interrupt from here on is one line, like any other
        if threading.current_thread() is threading.main_thread():
            sigint = signal.getsignal(signal.SIGINT)
            previous[signal.SIGTERM] = signal.getsignal(signal.SIGTERM)  # first: put back even if interrupted here
            signal.signal(signal.SIGTERM, _on_sigterm)
            if _early(sigint):  # Ctrl-C raises KeyboardInterrupt again, so that cleanup runs
                previous[signal.SIGINT] = sigint
                signal.signal(signal.SIGINT, signal.default_int_handler)
        args = parser().parse_args(argv)
        debug = debug or args.debug
        from slidingmode.feedback import Feedback

        fb = Feedback(False if args.quiet else None)
        # the interrupts' exceptions reach the clauses below even when the signal comes while
        # Python runs a callback that ignores exceptions (a gc or weakref callback, a __del__)
        with guarded_signals():
            from slidingmode._workers import start_method

            start_method()  # a bad SLIDINGMODE_START_METHOD is bad input, said before any work
            if args.fn is _run:
                return _run(args, fb, argv)
            if args.fn in (_sweep, _tune, _study):  # a progress bar over their count, unless --quiet
                return args.fn(args, fb)
            return args.fn(args)
    except KeyboardInterrupt:
        _after_interrupt.ended = True
        print("slidingmode: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        _after_interrupt.ended = True
        print("slidingmode: terminated", file=sys.stderr)
        return 143
    except BrokenPipeError:
        return 1
    except (ParameterError, SimulationDivergedError, OutputError, StorageError) as exc:
        if debug:
            traceback.print_exc()
        print(f"slidingmode: error: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ParameterError) else 1
    except Exception as exc:  # a bug: one line, and the traceback on request
        if debug:
            traceback.print_exc()
        print(f"slidingmode: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)",
              file=sys.stderr)
        return 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


# commands that hold no connection or pool at exit (unlike tune and study): they may skip the
# collector's final pass over the loaded loops and matplotlib
_FREEZE_AT_EXIT = {"reproduce", "run", "bench", "scenario", "list", "loop", "robot", "plot"}


def entry() -> None:
    """The ``slidingmode`` console script."""
    sys.unraisablehook = _after_interrupt
    code = main()
    if code not in (130, 143):
        # the command's work is done and said: a Ctrl-C or SIGTERM from here on is ignored. During
        # the interpreter's exit Python puts the signals' default handling back, and one that came
        # then killed the process by the signal (status -2, no line) after a complete run
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    # the command: the first argument that is not an option (the options before it are flags:
    # `slidingmode -q run ...` ran the interpreter's whole exit after an interrupt, and hung there)
    command = next((a for a in sys.argv[1:] if not a.startswith("-")), None)
    if command in _FREEZE_AT_EXIT:
        if code in (130, 143):
            _exit_now(code)
        gc.freeze()
    sys.exit(code)


def _exit_now(code: int) -> None:
    """After an interrupt, once ``main`` has cleaned up: exit without the interpreter's
    finalization, where a thread stopped halfway (the tables' thread, in an import) and objects
    freed in any order (h5py's, a segmentation fault seen once) could hold up or crash the exit;
    unless a worker process is still there for multiprocessing's exit handler to end."""
    import multiprocessing

    if multiprocessing.active_children():
        return
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":
    entry()
