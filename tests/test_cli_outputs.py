"""What a run folder holds and what the command line says while it works, as a user meets them:
the default output folder, the phase lines on a terminal and ``--quiet``, ``scenario list``,
``slidingmode plot DIR`` redrawing a folder's figures from its files, and the trajectories as
xarray (in memory and in ``trajectories.nc``)."""

import os
import pty
import select
import subprocess
import sys
import time

import numpy as np
import pytest

xr = pytest.importorskip("xarray")


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "slidingmode", *args], capture_output=True, text=True,
                          timeout=600, **kw)


def _short(tmp_path, name="short.toml"):
    """sun2022 over 2 s, its load step at 1 s (the file a user edits from ``scenario show``)."""
    text = _cli("scenario", "show", "sun2022").stdout
    text = text.replace("horizon = 20.0", "horizon = 2.0").replace("time = 10.0", "time = 1.0").replace(
        "after = 10.0", "after = 1.0").replace("uniform = [8.0, 12.0]", "uniform = [0.8, 1.2]")  # the load_time drawn
    assert "horizon = 2.0" in text and "time = 1.0" in text and "[0.8, 1.2]" in text
    f = tmp_path / name
    f.write_text(text)
    return f


def _on_a_terminal(*args, cwd=None, timeout=600):
    """Run the command with its standard error on a pseudo-terminal; (returncode, stdout, stderr)."""
    master, slave = pty.openpty()
    try:
        proc = subprocess.Popen([sys.executable, "-m", "slidingmode", *args], stdout=subprocess.PIPE,
                                stderr=slave, text=True, cwd=cwd)
    finally:
        os.close(slave)
    chunks, deadline = [], time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 1.0)
            if not ready:
                if proc.poll() is not None:
                    break
                continue
            try:
                data = os.read(master, 4096)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        out = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))[0]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)
    return proc.returncode, out, b"".join(chunks).decode().replace("\r\n", "\n")


def test_default_out_is_results_name_and_the_phases_show_on_a_terminal(tmp_path):
    f = _short(tmp_path)
    code, out, err = _on_a_terminal("run", str(f), "--only", "rnftsmc", "--no-figures", cwd=tmp_path)
    assert code == 0, err
    folder = tmp_path / "results" / "sun2022"  # the default --out: results/NAME, relative to where it runs
    # the marker that lets a later run replace the folder, and the six files
    assert sorted(p.name for p in folder.iterdir()) == [".slidingmode-run", "metrics.csv", "report.html", "report.md",
                                                       "scenario.toml", "table1.csv", "trajectories.nc"]
    lines = err.strip().splitlines()
    assert lines and all(line.startswith("slidingmode: ") for line in lines), lines
    assert "slidingmode: running 1 controller of sun2022 over 2 s" in lines
    assert lines[-1] == "slidingmode: writing files"
    assert f"wrote 6 files to {os.path.join('results', 'sun2022')}" in out

    code, out, err = _on_a_terminal("run", str(f), "--only", "rnftsmc", "--no-figures", "--quiet", cwd=tmp_path)
    assert code == 0 and err == "", err  # --quiet: nothing on standard error, even on a terminal
    assert "wrote 6 files" in out
    # not a terminal (a log file, CI): no phase lines either
    res = _cli("run", str(f), "--only", "rnftsmc", "--no-figures", "--out", str(tmp_path / "o"))
    assert res.returncode == 0 and res.stderr == "", res.stderr


def test_a_sweep_draws_its_progress_bar_on_a_terminal_and_nothing_with_quiet(tmp_path):
    f = _short(tmp_path)
    args = ("sweep", str(f), "--samples", "2", "--workers", "1", "--no-figures")
    code, out, err = _on_a_terminal(*args, "--out", str(tmp_path / "a"))
    assert code == 0, err
    assert "sweep sun2022" in err and "2/2" in err, err  # rich's bar: description, count
    code, out, err = _on_a_terminal(*args, "--out", str(tmp_path / "b"), "--quiet")
    assert code == 0 and err == "", err
    assert (tmp_path / "b" / "summary.csv").stat().st_size > 0


def test_scenario_list_names_every_built_in_scenario_and_each_runs_from_its_name():
    res = _cli("scenario", "list")
    assert res.returncode == 0, res.stderr
    names = res.stdout.split()
    assert names == ["panda", "sun2022", "ur5"]
    listed = _cli("list", "scenarios").stdout.splitlines()
    assert [line.split()[0] for line in listed] == names  # the same set, with a description each
    for name in names:
        shown = _cli("scenario", "show", name)
        assert shown.returncode == 0 and f'name = "{name}"' in shown.stdout, shown.stderr


def test_plot_redraws_a_folders_figures_from_its_files(tmp_path):
    from matplotlib.image import imread

    f = _short(tmp_path)
    drawn = tmp_path / "drawn"
    res = _cli("run", str(f), "--only", "rnftsmc", "--only", "nftsmc", "--out", str(drawn))
    assert res.returncode == 0, res.stderr
    bare = tmp_path / "bare"
    res = _cli("run", str(f), "--only", "rnftsmc", "--only", "nftsmc", "--out", str(bare), "--no-figures")
    assert res.returncode == 0, res.stderr
    assert not list(bare.glob("fig*")) and "data:image/png" not in (bare / "report.html").read_text()
    res = _cli("plot", str(bare))
    assert res.returncode == 0, res.stderr
    names = sorted(p.name for p in drawn.glob("fig*"))
    assert names == sorted(p.name for p in bare.glob("fig*")) and len(names) >= 12
    # the figures, those of extended/ and report.html (now with the figures it lacked)
    assert res.stdout.strip() == f"drew {len(names) + len(list((drawn / 'extended').glob('*'))) + 1} files in {bare}"
    html = (bare / "report.html").read_text()
    assert html.count("data:image/png;base64,") == (drawn / "report.html").read_text().count(
        "data:image/png;base64,") == len([n for n in names if n.endswith(".png")])
    assert f"made by <code>slidingmode run {f} --only rnftsmc --only nftsmc --out {bare} --no-figures</code>" in html
    for name in names:
        if name.endswith(".png"):  # drawn from trajectories.nc, pixel for pixel what the run drew
            a, b = imread(drawn / name), imread(bare / name)
            assert a.shape == b.shape and np.array_equal(a, b), name
    assert not [p for p in bare.rglob("*") if p.name.startswith(".") and p.name != ".slidingmode-run"]  # no tmp left

    # a folder without its report.md (an older or hand-made one): the figures still, and no report.html rebuilt
    (bare / "report.md").unlink()
    (bare / "fig2.png").unlink()
    html_before = (bare / "report.html").read_text()
    res = _cli("plot", str(bare))
    assert res.returncode == 0, res.stderr
    assert np.array_equal(imread(drawn / "fig2.png"), imread(bare / "fig2.png"))
    assert (bare / "report.html").read_text() == html_before

    # a folder that is not a run folder: one line naming what is missing
    empty = tmp_path / "empty"
    empty.mkdir()
    res = _cli("plot", str(empty))
    assert res.returncode != 0 and len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert "scenario.toml" in res.stderr or "trajectories.nc" in res.stderr, res.stderr


def test_to_xarray_carries_every_signal_with_its_units_and_the_file_is_compressed_and_exact(tmp_path):
    import slidingmode as sm
    from slidingmode.results import SIGNALS

    r = sm.simulate(sm.TruePlant(sm.TwoLinkArm().scaled(1.2)), sm.TwoLinkArm(), sm.NFTSMC.sun2022(),
                    sm.Reference.sun2022(), q0=[0.8, 1.5], qd0=[-1, 1], horizon=0.5, observer=sm.NDOB((20.0, 20.0)))
    ds = r.to_xarray()
    assert ds.sizes["time"] == r.t.shape[0] and ds.sizes["joint"] == 2
    np.testing.assert_array_equal(ds.time.values, r.t)
    assert ds.time.attrs["units"] == "s" and list(ds.joint.values) == [1, 2]
    for k, (long_name, units) in SIGNALS.items():
        assert ds[k].dims == ("time", "joint") and ds[k].attrs == {"long_name": long_name, "units": units}
        np.testing.assert_array_equal(ds[k].values, getattr(r, k))
    assert ds.e.attrs["units"] == "rad" and ds.tau.attrs["units"] == "N m"
    np.testing.assert_array_equal(ds.z.values, r.z)  # the observer's state, as logged
    assert ds.attrs["stats_steps"] == r.stats["steps"]

    f = _short(tmp_path)
    out = tmp_path / "o"
    assert _cli("run", str(f), "--no-figures", "--out", str(out)).returncode == 0
    with xr.open_dataset(out / "trajectories.nc", engine="h5netcdf") as nc:
        assert nc.e.dims == ("controller", "time", "joint") and nc.e.attrs["units"] == "rad"
        assert nc.e.encoding.get("compression") == "gzip" or nc.e.encoding.get("zlib"), nc.e.encoding
        assert nc.attrs["Conventions"] == "CF-1.8"
        raw = sum(v.size * v.dtype.itemsize for v in nc.data_vars.values())
        assert (out / "trajectories.nc").stat().st_size < 0.8 * raw  # compressed, losslessly:
        # the same run in memory, to the bit
        from slidingmode.experiment import run_scenario
        from slidingmode.scenario import load_scenario

        run = run_scenario(load_scenario(str(f)), ["rnftsmc"], theory=False)
        np.testing.assert_array_equal(nc.e.sel(controller="rnftsmc").values, run.results["rnftsmc"].e)
        np.testing.assert_array_equal(nc.tau.sel(controller="rnftsmc").values, run.results["rnftsmc"].tau)


def test_plot_of_a_damaged_trajectories_file_is_one_line_naming_it(tmp_path):
    """A cut-short, overwritten or foreign trajectories.nc is bad input (exit 2), not a bug."""
    import tomli_w

    from tests.conftest import short_sun2022_dict

    f = tmp_path / "s.toml"
    f.write_text(tomli_w.dumps(short_sun2022_dict(0.05, ("rnftsmc", "nftsmc"))))
    out = tmp_path / "o"
    res = _cli("run", str(f), "--out", str(out), "--no-figures", "-q")
    assert res.returncode == 0, res.stderr
    nc = out / "trajectories.nc"
    good = nc.read_bytes()
    foreign = tmp_path / "foreign.nc"
    xr.Dataset({"a": ("x", [1.0, 2.0])}).to_netcdf(foreign, engine="h5netcdf")
    for damaged, why in ((good[:3000], "truncated file"), (b"not hdf5\n", "file signature not found"),
                         (foreign.read_bytes(), "no attribute 'controller'")):
        nc.write_bytes(damaged)
        res = _cli("plot", str(out))
        assert res.returncode == 2, res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(
            f"slidingmode: error: {nc} is not a readable results file of slidingmode (") and why in lines[0], lines
    nc.write_bytes(good)
    assert _cli("plot", str(out)).returncode == 0


def test_plot_of_a_run_with_a_users_law_imports_it_from_the_scenarios_folder(tmp_path):
    """The run folder's scenario.toml names the user's module (``super_twisting:...``); plot finds
    it where the scenario was loaded from, not beside the run folder (nor in the cwd)."""
    import shutil
    from pathlib import Path

    examples = Path(__file__).resolve().parents[1] / "examples"
    src = tmp_path / "mine"
    src.mkdir()
    shutil.copy(examples / "super_twisting.py", src / "super_twisting.py")
    text = (examples / "sta_sun2022.toml").read_text()
    short = text.replace("horizon = 20.0 ", "horizon = 0.05 ").replace("time = 10.0", "time = 0.02").replace(
        "after = 10.0", "after = 0.02")
    assert "horizon = 0.05 " in short
    (src / "sta.toml").write_text(short)
    out = tmp_path / "runs" / "sta"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    res = _cli("run", str(src / "sta.toml"), "--out", str(out), "--no-figures", "-q", cwd=elsewhere)
    assert res.returncode == 0, res.stderr
    res = _cli("plot", str(out), cwd=elsewhere)
    assert res.returncode == 0, res.stderr
    assert (out / "fig2.png").is_file() and (out / "fig2.pdf").is_file()
    assert (out / "scenario.toml").read_text().splitlines()[0] == f'# scenario folder: "{src}"'
    # the folder's scenario.toml reruns from anywhere: its law is found where the scenario came from
    again = tmp_path / "runs" / "again"
    res = _cli("run", str(out / "scenario.toml"), "--out", str(again), "--no-figures", "-q", cwd=elsewhere)
    assert res.returncode == 0, res.stderr
    assert (again / "metrics.csv").read_text() == (out / "metrics.csv").read_text()
