"""Results to explore: a run's logged signals as xarray datasets (with units and long names), the
``trajectories.nc`` file of a run folder (compressed NetCDF4, CF-style attributes), and a run
folder read back (``slidingmode plot DIR`` redraws its figures from its files).

``xarray.open_dataset("results/sun2022/trajectories.nc")`` has dims ``controller``, ``time``,
``joint`` (and ``z_index``, ``xc_index`` for the observers' and controllers' states).
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np

from slidingmode.errors import OutputError, ScenarioError

#: name -> (long name, units at a revolute joint) of every per-joint signal a result logs
SIGNALS = {
    "q": ("joint position", "rad"),
    "qd": ("joint velocity", "rad s-1"),
    "qdd": ("joint acceleration", "rad s-2"),
    "q_ref": ("reference position q_d", "rad"),
    "qd_ref": ("reference velocity", "rad s-1"),
    "qdd_ref": ("reference acceleration", "rad s-2"),
    "e": ("tracking error q - q_d", "rad"),
    "edot": ("velocity error", "rad s-1"),
    "tau": ("joint torque applied", "N m"),
    "s": ("sliding variable S", "1"),
    "gamma_hat": ("observer's estimate of the lumped uncertainty (Gamma_hat)", "N m"),
    "gamma": ("true lumped uncertainty Gamma, eq (3)", "N m"),
}
#: a prismatic joint's unit for each unit of :data:`SIGNALS` that is angular (positions in m,
#: efforts in N)
PRISMATIC_UNITS = {"rad": "m", "rad s-1": "m s-1", "rad s-2": "m s-2", "N m": "N", "N m s-1": "N s-1"}
STATES = {"z": "observer state", "xc": "controller state (e.g. adaptive gains)"}


def joint_units(unit: str, joint_types, n: int) -> list[str]:
    """``unit`` (one of :data:`SIGNALS`', a revolute joint's) for each of ``n`` joints of
    ``joint_types`` (empty: all revolute)."""
    types = tuple(joint_types) or ("revolute",) * n
    return [PRISMATIC_UNITS.get(unit, unit) if k == "prismatic" else unit for k in types]


def units_text(unit: str, joint_types) -> str:
    """``unit`` (a revolute joint's, as in :data:`SIGNALS`) in prose for the joints of
    ``joint_types`` (empty: revolute): ``"rad"``, ``"m"``, or, for an arm with both kinds of
    joint, the most joints' unit and the others' (``"rad; m for joint 1"``)."""
    per = [u.replace(" s-1", "/s").replace(" s-2", "/s^2") for u in joint_units(unit, joint_types, len(joint_types))]
    if not per:
        return unit
    base = max(dict.fromkeys(per), key=per.count)  # the most joints' unit (the first joint's on a tie)
    rest: dict[str, list[str]] = {}
    for j, u in enumerate(per):
        if u != base:
            rest.setdefault(u, []).append(str(j + 1))
    return "; ".join([base] + [f"{u} for joint{'s' * (len(js) > 1)} {', '.join(js)}" for u, js in rest.items()])


def _units_attr(unit: str, joint_types, n: int) -> str:
    """A variable's ``units``: one unit, or, for an arm with both kinds of joint, one per joint
    (comma-separated, in joint order; the ``joint_type`` coordinate says which is which)."""
    per = joint_units(unit, joint_types, n)
    return per[0] if len(set(per)) == 1 else ", ".join(per)


def _joint_coords(n: int, joint_types) -> dict:
    return {"joint": ("joint", np.arange(1, n + 1), {"long_name": "joint number"}),
            "joint_type": ("joint", np.array(joint_types, dtype=object),
                           {"long_name": "joint type: revolute, continuous (rad, N m) or prismatic (m, N)"})}
_ENCODING = {"zlib": True, "complevel": 1, "shuffle": True}  # fast, and several times smaller than raw


def _xr():
    try:
        import xarray
    except ImportError:  # pragma: no cover - xarray is a dependency
        raise OutputError("writing trajectories needs xarray: pip install xarray h5netcdf") from None
    return xarray


def result_dataset(r, name: str = ""):
    """One :class:`~slidingmode.simulation.SimulationResult` as an ``xarray.Dataset``."""
    xr = _xr()
    n = r.n_joints
    coords = {"time": ("time", r.t, {"units": "s", "long_name": "time", "standard_name": "time"}),
              **_joint_coords(n, r.joint_types)}
    data = {k: (("time", "joint"), getattr(r, k), {"long_name": ln, "units": _units_attr(u, r.joint_types, n)})
            for k, (ln, u) in SIGNALS.items()}
    for k, ln in STATES.items():
        x = getattr(r, k)
        data[k] = (("time", f"{k}_index"), x, {"long_name": ln})
    attrs = {"title": f"slidingmode run {name}".strip(), "Conventions": "CF-1.8",
             **{f"stats_{k}": v for k, v in r.stats.items() if isinstance(v, int | float | str | bool)}}
    return xr.Dataset(data, coords=coords, attrs={k: (int(v) if isinstance(v, bool) else v) for k, v in attrs.items()})


def run_dataset(run):
    """Every controller of a :class:`~slidingmode.experiment.ScenarioRun` in one dataset (states
    padded with NaN to the largest)."""
    xr = _xr()
    ids = list(run.results)
    first = run.results[ids[0]]
    n = first.n_joints
    data = {}
    for k, (ln, u) in SIGNALS.items():
        data[k] = (("controller", "time", "joint"), np.stack([getattr(run.results[c], k) for c in ids]),
                   {"long_name": ln, "units": _units_attr(u, first.joint_types, n)})
    for k, ln in STATES.items():
        m = max(getattr(run.results[c], k).shape[1] for c in ids)
        arr = np.full((len(ids), first.t.shape[0], m), np.nan)
        for i, c in enumerate(ids):
            x = getattr(run.results[c], k)
            arr[i, :, :x.shape[1]] = x
        data[k] = (("controller", "time", f"{k}_index"), arr, {"long_name": ln})
    coords = {"controller": ("controller", np.array(ids, dtype=object), {"long_name": "controller id"}),
              "label": ("controller", np.array([run.results[c].config.get("label", c) for c in ids], dtype=object),
                        {"long_name": "controller label"}),
              "time": ("time", first.t, {"units": "s", "long_name": "time", "standard_name": "time"}),
              **_joint_coords(n, first.joint_types)}
    return xr.Dataset(data, coords=coords,
                      attrs={"title": f"slidingmode trajectories, scenario {run.scenario.name}", "Conventions": "CF-1.8"})


def write_trajectories(run, path: Path, write=None) -> None:
    """``trajectories.nc``: :func:`run_dataset` as compressed NetCDF4, written atomically.
    ``write()``, if given, is a context manager entered around the writing of the file."""
    from slidingmode.io import atomic_path

    ds = run_dataset(run)  # the first call imports xarray: a second or more on a busy machine
    enc = {k: dict(_ENCODING) for k in ds.data_vars}
    # encoded in memory, then written by Python: HDF5 writing straight to a disk that fills up can
    # crash the process (a segmentation fault seen on a full tmpfs) instead of raising. The encoding
    # is a write too: h5py holds its lock while HDF5 calls back into Python (the buffer's write), so
    # a thread stopped there by the interpreter's exit would keep it for ever, and the exit, freeing
    # h5py's objects, would wait for it (an interrupted run that never ended)
    buf = io.BytesIO()
    with write() if write is not None else contextlib.nullcontext():
        ds.to_netcdf(buf, engine="h5netcdf", encoding=enc)
    with write() if write is not None else contextlib.nullcontext(), atomic_path(path) as tmp:
        Path(tmp).write_bytes(buf.getbuffer())


def scenario_file_text(sc) -> str:
    """The ``scenario.toml`` of a run folder: the resolved scenario, headed (for a scenario file)
    by a comment with the folder it was loaded from, where its own modules (``law =
    "mylaws:MyLaw"``) are imported from when the file is read back (``slidingmode plot``, or a
    rerun of the file)."""
    import json
    import os

    from slidingmode.scenario import FOLDER_LINE, dump_toml

    text = dump_toml(sc)
    if sc.folder is None:
        return text
    return f"{FOLDER_LINE}{json.dumps(os.path.abspath(sc.folder))}\n{text}"


def load_run(folder):
    """A run folder (``scenario.toml``, ``trajectories.nc``) read back as a
    :class:`~slidingmode.experiment.ScenarioRun`: what ``slidingmode plot DIR`` redraws."""
    from slidingmode.experiment import ScenarioRun
    from slidingmode.scenario import load_scenario

    folder = Path(folder)
    if not folder.is_dir():
        what = "is a file, not a run folder" if folder.exists() else "does not exist"
        raise ScenarioError(f"{folder} {what}", "folder", "a run folder", str(folder))
    for name in ("scenario.toml", "trajectories.nc"):
        if not (folder / name).is_file():
            raise ScenarioError(f"{folder} is not a run folder: it has no {name}", "folder", "a run folder",
                                str(folder))
    sc = load_scenario(folder / "scenario.toml")
    path = folder / "trajectories.nc"
    try:
        return ScenarioRun(sc, _read_trajectories(path))
    except PermissionError as exc:  # the environment, not the file
        raise OutputError(f"reading {path} failed: {exc.strerror or exc}", str(path)) from None
    except (OSError, ValueError, KeyError, AttributeError, IndexError, TypeError) as exc:
        # not HDF5 (cut short, overwritten), or HDF5 without a run's variables
        why = (str(exc).splitlines() or [""])[0] or type(exc).__name__
        raise ScenarioError(f"{path} is not a readable results file of slidingmode ({why})", "folder",
                            "a run folder", str(folder)) from None


def _read_trajectories(path: Path) -> dict:
    """The per-controller results of a ``trajectories.nc``."""
    from slidingmode.simulation import SimulationResult

    xr = _xr()
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        ds = ds.load()
    results = {}
    # a file without the coordinate (written before it was): its joints read as revolute
    types = tuple(str(k) for k in ds.joint_type.values) if "joint_type" in ds.coords else ()
    for i, cid in enumerate(ds.controller.values):
        cid = str(cid)
        sel = ds.isel(controller=i)

        def states(k, sel=sel):
            x = sel[k].values
            return x[:, ~np.all(np.isnan(x), axis=0)] if x.size else x

        results[cid] = SimulationResult(
            t=ds.time.values, q=sel.q.values, qd=sel.qd.values, qdd=sel.qdd.values, q_ref=sel.q_ref.values,
            qd_ref=sel.qd_ref.values, qdd_ref=sel.qdd_ref.values, tau=sel.tau.values, s=sel.s.values,
            gamma_hat=sel.gamma_hat.values, gamma=sel.gamma.values, z=states("z"), xc=states("xc"),
            config={"controller": cid, "label": str(sel.label.values)}, joint_types=types)
    return results


def figure_plan(run, folder: Path) -> list:
    """The figure sets of a run folder, for :func:`slidingmode.plotting.figure_sets`: Figs 2-8 of
    the scenario's figure controllers (png, pdf) in ``folder``, and of every controller in
    ``extended/`` (png) when the run has others."""
    ran = list(run.results)
    main = [c for c in run.scenario.figure_controllers if c in ran] or ran
    sets = [(folder, main, ("png", "pdf"))]
    if set(ran) - set(main):
        sets.append((folder / "extended", ran, ("png",)))
    return sets


def drawn_paths(drawn: list[dict]) -> dict:
    """The paths :func:`~slidingmode.plotting.figure_sets` drew for :func:`figure_plan`'s sets,
    in one dict (``extended/`` ones under ``extended/NAME``)."""
    out = dict(drawn[0])
    for extra in drawn[1:]:
        out.update({f"extended/{k}": v for k, v in extra.items()})
    return out


def write_html(path: Path, run, report: str, scenario: str, command: str, figures: dict) -> None:
    """``report.html`` (atomically): the report, the PNGs among ``figures`` (the main set's)
    and the scenario, made by ``command``."""
    from slidingmode.io import write_text
    from slidingmode.report import render_html

    pngs = {k: v for k, v in figures.items() if str(v).endswith(".png")}
    write_text(path, render_html(report, pngs, scenario, command, f"slidingmode: {run.scenario.name}"))


def redraw(folder) -> dict:
    """Draw the figures of a run folder again from its ``scenario.toml`` and ``trajectories.nc``
    (into the folder; each file replaced atomically), and rebuild ``report.html`` with them when
    the folder has its ``report.md``."""
    import re

    from slidingmode.plotting import figure_sets
    from slidingmode.simulation.batch import default_workers

    folder = Path(folder)
    run = load_run(folder)
    texts = _folder_texts(folder)  # before any drawing
    drawn = figure_sets(run, figure_plan(run, folder), workers=default_workers())
    out = drawn_paths(drawn)
    if texts is not None:
        report, scenario = texts
        # the command that made the run: the report's own "Made by" line (the last, after any description)
        made_by = re.findall(r"^Made by `(.+)`\.$", report, re.MULTILINE)
        out["html"] = folder / "report.html"
        write_html(out["html"], run, report, scenario, made_by[-1] if made_by else "", drawn[0])
    return out


def _folder_texts(folder: Path) -> tuple[str, str] | None:
    """``(report.md, scenario.toml)`` of a run folder; ``None`` without a report.md."""
    try:
        return ((folder / "report.md").read_text(encoding="utf-8"),
                (folder / "scenario.toml").read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{folder} is not a run folder slidingmode wrote: {exc}", "folder", "a run folder",
                            str(folder)) from None
    except OSError as exc:
        raise OutputError(f"reading {folder} failed: {exc.strerror or exc}", str(folder)) from None
