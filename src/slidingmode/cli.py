"""Command line: ``slidingmode reproduce|run|bench|sweep|tune|study|scenario show``."""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time

from slidingmode._validate import ParameterError
from slidingmode.scenario import BUILTIN, dump_toml, load_scenario
from slidingmode.simulation import SimulationDivergedError


def _load(source: str, extra: str | None):
    sc = load_scenario(source)
    if extra:
        from slidingmode.studies.tune import merge_controllers

        sc = merge_controllers(sc, extra)
    return sc


def _prepare_figures(n_joints: int):
    def prepare() -> None:
        from slidingmode.plotting import prepare

        prepare(n_joints)
    return prepare


def _run(source: str, out: str, figures: bool, controllers: list[str] | None, mujoco: bool = False,
         extra: str | None = None) -> int:
    from slidingmode.experiment import format_table, mujoco_comparison, run_scenario, table1_rows, write_outputs

    t0 = time.perf_counter()
    sc = _load(source, extra)
    # the figures' plotting loads here while the loop compiles (cold cache) or the runs run
    run = run_scenario(sc, controllers, theory=controllers is None,
                       alongside=_prepare_figures(sc.nominal.n_joints) if figures else None)
    if mujoco:
        run.engines = mujoco_comparison(sc)
    paths = write_outputs(run, out, figures=figures)
    print(format_table(table1_rows(run)))
    print(f"\nwrote {len(paths)} files to {out} in {time.perf_counter() - t0:.1f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="slidingmode", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    rp = sub.add_parser("reproduce", help="run a built-in scenario and write table, metrics, trajectories, figures")
    rp.add_argument("scenario", choices=BUILTIN)
    rp.add_argument("--out", required=True)
    rp.add_argument("--no-figures", action="store_true")
    rp.add_argument("--controller", action="append", help="run only this controller id (repeatable)")
    rp.add_argument("--mujoco", action="store_true",
                    help="also run rnftsmc with the true plant on MuJoCo and compare in report.md")
    rn = sub.add_parser("run", help="run a scenario TOML file (see `slidingmode scenario show sun2022`)")
    rn.add_argument("file")
    rn.add_argument("--out", required=True)
    rn.add_argument("--no-figures", action="store_true")
    rn.add_argument("--controller", action="append")
    rn.add_argument("--controllers", metavar="FILE",
                    help="add the [[controllers]] of a TOML fragment (e.g. tune's best.toml)")
    bp = sub.add_parser("bench", help="time one run of a scenario's controller (min and median of N, once compiled)")
    bp.add_argument("scenario", nargs="?", default="sun2022", help="built-in name or TOML file (default sun2022)")
    bp.add_argument("--controller", help="controller id (default rnftsmc)")
    bp.add_argument("--repeat", type=int, default=10)
    bp.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    wp = sub.add_parser("sweep", help="Monte Carlo sweep over the scenario's [sweep] distributions (resumable)")
    wp.add_argument("scenario", help="built-in name or TOML file")
    wp.add_argument("--samples", type=int, required=True)
    wp.add_argument("--seed", type=int, default=0)
    wp.add_argument("--workers", type=int, default=None,
                    help="Dask workers of a local cluster (default: one per core; 1: in this process, no Dask)")
    wp.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask cluster, e.g. tcp://10.0.0.5:8786")
    wp.add_argument("--chunk", type=int, default=8, help="samples per saved chunk (the unit of resumption)")
    wp.add_argument("--out", required=True)
    wp.add_argument("--no-figures", action="store_true")
    wp.add_argument("--controllers", metavar="FILE", help="add the [[controllers]] of a TOML fragment")
    tp = sub.add_parser("tune", help="tune one controller's gains with Optuna (resumable through its storage)")
    tp.add_argument("scenario")
    tp.add_argument("--controller", required=True)
    tp.add_argument("--trials", type=int, required=True, help="completed trials to reach (a rerun continues)")
    tp.add_argument("--storage", help="Optuna storage URL (default: SQLite in --out)")
    tp.add_argument("--seed", type=int, default=0)
    tp.add_argument("--samples", type=int, help="score each trial over this many Monte Carlo samples of [sweep] "
                                                "(default: [tuning] samples, else the scenario's own run)")
    tp.add_argument("--batch", type=int, default=4, help="trials asked together (results depend on it, not on workers)")
    tp.add_argument("--workers", type=int, default=None,
                    help="Dask workers of a local cluster (default: one per core; 1: in this process, no Dask)")
    tp.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask cluster")
    tp.add_argument("--out", required=True)
    yp = sub.add_parser("study", help="run a built-in study (resumable with the same --out)")
    yp.add_argument("study", choices=["sun2022-ranking"])
    yp.add_argument("--out", required=True)
    yp.add_argument("--trials", type=int, default=24, help="Optuna trials per controller (the same for all)")
    yp.add_argument("--samples", type=int, default=12, help="Monte Carlo samples per condition")
    yp.add_argument("--tune-samples", type=int, default=0,
                    help="score each trial over this many Monte Carlo samples (default 0: the scenario's run)")
    yp.add_argument("--batch", type=int, default=4, help="trials asked together")
    yp.add_argument("--seed", type=int, default=0)
    yp.add_argument("--condition", action="append", help="only this condition (repeatable; default: all)")
    yp.add_argument("--workers", type=int, default=None,
                    help="Dask workers of a local cluster (default: one per core; 1: in this process, no Dask)")
    yp.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask cluster")
    sp = sub.add_parser("scenario", help="inspect built-in scenarios")
    ssub = sp.add_subparsers(dest="scmd", required=True)
    sh = ssub.add_parser("show", help="print the fully resolved TOML of a scenario")
    sh.add_argument("scenario")
    args = p.parse_args(argv)
    try:
        if args.cmd == "scenario":
            sys.stdout.write(dump_toml(load_scenario(args.scenario)))
            return 0
        if args.cmd == "sweep":
            from slidingmode.studies.sweep import run_sweep

            t0 = time.perf_counter()
            paths = run_sweep(_load(args.scenario, args.controllers), args.samples, args.seed, args.out, args.workers,
                              args.chunk, not args.no_figures, scheduler=args.scheduler)
            print(f"wrote {len(paths)} files to {args.out} in {time.perf_counter() - t0:.1f} s")
            return 0
        if args.cmd == "tune":
            from slidingmode.studies.tune import run_tune

            res = run_tune(load_scenario(args.scenario), args.controller, args.trials, args.out, args.storage,
                           args.seed, args.workers, args.scheduler, args.batch, args.samples)
            print(f"{res['trials']} trials in {res['storage']}; best objective {res['best_value']:.6g} with "
                  f"{res['best_params']}; wrote {res['paths']['best']}")
            return 0
        if args.cmd == "study":
            from slidingmode.studies.ranking import run_ranking

            res = run_ranking(args.out, args.trials, args.samples, args.seed, args.tune_samples, args.batch,
                              args.workers, args.scheduler, args.condition)
            print(res["report"])
            print(f"wrote {res['paths']['report']} in {res['seconds']:.0f} s")
            return 0
        if args.cmd == "bench":
            from slidingmode.bench import bench, format_bench

            b = bench(load_scenario(args.scenario), args.controller, args.repeat)
            print(json.dumps(b) if args.json else format_bench(b))
            return 0
        source = args.scenario if args.cmd == "reproduce" else args.file
        return _run(source, args.out, not args.no_figures, args.controller, getattr(args, "mujoco", False),
                    getattr(args, "controllers", None))
    except (ParameterError, SimulationDivergedError) as exc:
        print(f"slidingmode: error: {exc}", file=sys.stderr)
        return 2


# commands that hold no connection or pool at exit (unlike tune and study): they may skip the
# collector's final pass
_FREEZE_AT_EXIT = {"reproduce", "run", "bench", "scenario"}


def entry() -> None:
    """The ``slidingmode`` console script: :func:`main`; after ``reproduce``, ``run``, ``bench``
    and ``scenario``, exit without the collector's pass over every object the run left (loaded
    loops, matplotlib), about 0.3 s of a warm ``reproduce``: the process is ending and its files
    are closed, so no finalizer of an object in a reference cycle is needed."""
    code = main()
    if sys.argv[1:2] and sys.argv[1] in _FREEZE_AT_EXIT:
        gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    entry()
