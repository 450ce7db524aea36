import signal

import numpy as np
import pytest

import slidingmode as sm
from slidingmode.scenario import load_scenario


def pytest_configure(config):
    """A suite started in the background by a shell without job control inherits SIGINT ignored,
    and so would every command a test starts (an ignored disposition survives exec): the
    interrupt tests' Ctrl-C would never reach them. Ctrl-C is given back its default here, which
    the commands the tests start inherit."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def sun2022():
    return load_scenario("sun2022")


@pytest.fixture(scope="session")
def sun2022_run(sun2022):
    from slidingmode.experiment import run_scenario

    return run_scenario(sun2022)


@pytest.fixture
def rng():
    return np.random.default_rng(20221213)


def passive_arm_run(dt, horizon=1.0, method="rk4", q0=(0.3, -0.4), qd0=(0.5, -0.2)):
    """The unforced, frictionless arm (gravity only) under zero torque."""
    arm = sm.TwoLinkArm()
    return sm.simulate(sm.TruePlant(arm), arm, sm.ZeroTorque(2), sm.Reference.constant([0.0, 0.0]),
                       q0=q0, qd0=qd0, horizon=horizon,
                       options=sm.SimOptions(dt=dt, method=method, log_interval=horizon / 10))


def short_sun2022_dict(horizon: float, controllers: tuple[str, ...]) -> dict:
    """The resolved sun2022 scenario as a dict, cut to ``horizon`` with the load step halfway and
    only ``controllers`` (the first one drawn in the figures): small studies for tests."""
    import tomllib

    from slidingmode.scenario import dump_toml

    d = tomllib.loads(dump_toml(load_scenario("sun2022")))
    d["simulation"]["horizon"] = horizon
    d["plant"]["events"][0]["time"] = horizon / 2
    d["controllers"] = [c for c in d["controllers"] if c["id"] in controllers]
    d["figures"]["controllers"] = [controllers[0]]
    d["metrics"]["after"] = horizon / 2
    if "load_time" in d.get("sweep", {}):  # the sweep's load step as the scenario's: 40-60 % of the run
        d["sweep"]["load_time"] = {"uniform": [0.4 * horizon, 0.6 * horizon]}
    return d


def short_sun2022_file(tmp_path, name: str, controllers=("rnftsmc", "nftsmc"), horizon: float = 0.05,
                       **simulation):
    """:func:`short_sun2022_dict` over ``horizon`` with ``simulation`` options added, written as
    ``tmp_path/NAME.toml`` for a command line."""
    import tomli_w

    d = short_sun2022_dict(horizon, controllers)
    d["simulation"].update(simulation)
    p = tmp_path / f"{name}.toml"
    p.write_text(tomli_w.dumps(d))
    return p


@pytest.fixture(scope="session")
def dask_scheduler(tmp_path_factory):
    """A real ``dask scheduler`` and two ``dask worker`` processes on loopback; yields the address."""
    import subprocess
    import sys
    import time

    distributed = pytest.importorskip("distributed")
    from pathlib import Path

    d = tmp_path_factory.mktemp("dask")
    sfile = d / "scheduler.json"
    cli = [sys.executable, "-m", "dask"]
    root = Path(__file__).resolve().parents[1]  # the cwd, on the path of `python -m`: tasks of test modules import
    procs = [subprocess.Popen([*cli, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sfile)], cwd=root,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.time() + 60
        while not sfile.exists() and time.time() < deadline:
            time.sleep(0.1)
        assert sfile.exists(), "dask scheduler did not start"
        for k in range(2):
            procs.append(subprocess.Popen([*cli, "worker", "--scheduler-file", str(sfile), "--nthreads", "1",
                                           "--nworkers", "1", "--no-dashboard", "--name", f"w{k}"], cwd=root,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with distributed.Client(scheduler_file=str(sfile), timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            address = client.scheduler.address
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def _postgres_bindir():
    import glob
    import shutil
    from pathlib import Path

    found = shutil.which("initdb")
    if found:
        return Path(found).resolve().parent
    dirs = sorted(glob.glob("/usr/lib/postgresql/*/bin"))
    return Path(dirs[-1]) if dirs else None


class PostgresServer:
    """A PostgreSQL server of the tests: ``url`` (no password: the server trusts loopback, so a
    URL may carry any password), and ``stop()``, ``start()``, ``restart()`` of the same server
    on the same port and data (for outages in the middle of a study)."""

    def __init__(self, bindir, data: str, log: str, port: int, socket_dir: str, as_user: list):
        self.bindir, self.data, self.log, self.port, self.socket_dir = bindir, data, log, port, socket_dir
        self.as_user = as_user
        self.url = f"postgresql+psycopg2://postgres@127.0.0.1:{port}/slidingmode"

    def url_with_password(self, password: str, database: str = "slidingmode") -> str:
        return f"postgresql+psycopg2://postgres:{password}@127.0.0.1:{self.port}/{database}"

    def pg(self, *cmd, check: bool = True):
        import subprocess

        res = subprocess.run([*self.as_user, *cmd], capture_output=True, text=True, timeout=120)
        if check and res.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({res.returncode}): {res.stderr or res.stdout}")
        return res

    def start(self):
        self.pg(str(self.bindir / "pg_ctl"), "-D", self.data, "-l", self.log, "-w", "-o",
                f"-p {self.port} -k {self.socket_dir} -c listen_addresses=127.0.0.1 -c fsync=off", "start")

    def stop(self, mode: str = "fast"):
        self.pg(str(self.bindir / "pg_ctl"), "-D", self.data, "-m", mode, "-w", "stop", check=False)

    def restart(self):
        self.stop()
        self.start()

    def running(self) -> bool:
        return self.pg(str(self.bindir / "pg_ctl"), "-D", self.data, "status", check=False).returncode == 0

    def ensure_running(self):
        if not self.running():
            self.start()


@pytest.fixture(scope="session")
def postgres_server():
    """A real PostgreSQL server on loopback in a fresh data directory (:class:`PostgresServer`).

    Needs the server binaries (``.ci/run`` installs them and sets SLIDINGMODE_REQUIRE_POSTGRES=1,
    which turns their absence into a failure instead of a skip). As root, the server runs as the
    ``postgres`` user, since PostgreSQL refuses to run as root."""
    import os
    import shutil
    import socket
    import tempfile

    required = os.environ.get("SLIDINGMODE_REQUIRE_POSTGRES") == "1"
    try:
        import psycopg2  # noqa: F401
    except ImportError:
        if required:
            pytest.fail("psycopg2 is not installed (the dev extra has it)")
        pytest.skip("psycopg2 is not installed")
    bindir = _postgres_bindir()
    if bindir is None:
        if required:
            pytest.fail("PostgreSQL server binaries not found (initdb, pg_ctl)")
        pytest.skip("PostgreSQL server binaries not found; .ci/run installs them")
    as_user = []
    d = tempfile.mkdtemp(prefix="slidingmode-pg-")
    if os.geteuid() == 0:
        shutil.chown(d, "postgres")
        as_user = ["runuser", "-u", "postgres", "--"]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = PostgresServer(bindir, os.path.join(d, "data"), os.path.join(d, "log"), port, d, as_user)
    try:
        server.pg(str(bindir / "initdb"), "-D", server.data, "-U", "postgres", "--auth=trust", "--no-sync")
        server.start()
        server.pg(str(bindir / "createdb"), "-h", "127.0.0.1", "-p", str(port), "-U", "postgres", "slidingmode")
        yield server
    finally:
        server.stop("immediate")
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture(scope="session")
def postgres_url(postgres_server):
    """The SQLAlchemy URL of the tests' PostgreSQL server (:func:`postgres_server`)."""
    return postgres_server.url
