"""The tuning storage: a URL's password never shows (messages, repr, the returned dict, files,
output, logs); a failure to connect is one StorageError line; a restarting PostgreSQL server is
ridden out by retries to the trials of an undisturbed run; one stopped for good ends in one line."""

import logging
import threading
import time
import warnings

import pytest

from tests.conftest import short_sun2022_dict

pytest.importorskip("optuna")

from slidingmode.errors import ParameterError, StorageError  # noqa: E402
from slidingmode.scenario import scenario_from_dict  # noqa: E402
from slidingmode.studies.storage import mask_url, scrub  # noqa: E402
from slidingmode.studies.tune import run_tune  # noqa: E402

PASSWORD = "Zq7-secret-pw"


def _scenario(name: str, horizon: float = 1.0):
    d = short_sun2022_dict(horizon, ("rnftsmc", "ctc_pd"))  # test_tune's scenario: its compiled loop
    d["tuning"] = {"itae": 1.0, "chattering": 1e-4, "torque": 1e-4}
    d["sweep"] = {"plant_scale": {"uniform": [1.0, 1.4]}, "q0": {"normal": [0.0, 0.05]}}
    d["name"] = name
    return scenario_from_dict(d, name)


def test_mask_url():
    assert mask_url("postgresql+psycopg2://user:pw@host/db") == "postgresql+psycopg2://user:***@host/db"
    assert mask_url("postgresql://user:p%40ss%2Fw@host:5432/db?sslmode=require") == \
        "postgresql://user:***@host:5432/db?sslmode=require"
    for same in ("postgresql+psycopg2://user@host/db", "sqlite:////tmp/x/study.db", "mysql://h/db"):
        assert mask_url(same) == same
    assert mask_url(None) is None
    # what SQLAlchemy cannot parse is masked by pattern
    assert mask_url("no url at all") == "no url at all"
    assert "pw" not in mask_url("weird//user:pw@host") and "pw" not in mask_url("user:pw@host/db")
    assert scrub("failed for postgresql://u:p%40ss@h/db (p@ss)", "postgresql://u:p%40ss@h/db") == \
        "failed for postgresql://u:***@h/db (***)"
    # libpq's password in the query, and an unescaped "@" in the password (masked whole, also
    # the piece SQLAlchemy's parser shows apart: it splits at the first "@")
    assert mask_url("postgresql://user@h:1/db?sslmode=x&password=S3CRETPW&a=1") == \
        "postgresql://user@h:1/db?sslmode=x&password=***&a=1"
    assert mask_url("postgresql://user:S3CR@ETPW@h:1/db") == "postgresql://user:***@h:1/db"
    assert scrub("user:***@ETPW@h:1 and S3CR@ETPW", "postgresql://user:S3CR@ETPW@h:1/db") == "user:***@***@h:1 and ***"
    assert mask_url("sqlite:///a@b/study.db") == "sqlite:///a@b/study.db"


def test_a_missing_database_driver_is_one_line_that_says_what_to_install(tmp_path):
    optuna = pytest.importorskip("optuna")
    from slidingmode.errors import StorageError
    from slidingmode.studies.storage import open_storage

    pytest.importorskip("sqlalchemy")
    try:
        import MySQLdb  # noqa: F401
        pytest.skip("MySQLdb is installed")
    except ImportError:
        pass
    with pytest.raises(StorageError) as info:
        open_storage(optuna, f"mysql://user:{PASSWORD}@127.0.0.1:1/db")
    msg = str(info.value)
    assert "\n" not in msg and PASSWORD not in msg
    assert "No module named 'MySQLdb'" in msg and "pip install MySQLdb" in msg and "slidingmode[postgres]" in msg


def test_plain_postgresql_urls_connect_with_the_postgres_extra(postgres_server, tmp_path):
    """SQLAlchemy's driver for postgresql:// is psycopg (3): the extra ships it, so the URL a
    user writes first works (only postgresql+psycopg2:// did)."""
    optuna = pytest.importorskip("optuna")
    from slidingmode.studies.storage import open_storage

    url = postgres_server.url_with_password(PASSWORD).replace("postgresql+psycopg2://", "postgresql://")
    assert url.startswith("postgresql://")
    storage = open_storage(optuna, url)
    assert isinstance(storage.get_all_studies(), list)


def _no_password(*texts):
    for text in texts:
        assert PASSWORD not in str(text), text


def test_connection_failures_are_one_line_without_the_password(postgres_server, tmp_path, capfd, caplog):
    caplog.set_level(logging.INFO)
    sc = _scenario("pwtest")
    port = postgres_server.port
    cases = {  # url -> what the line says after "cannot connect: "
        f"postgresql+psycopg2://postgres:{PASSWORD}@127.0.0.1:9/slidingmode":
            'connection to server at "127.0.0.1", port 9 failed: Connection refused',
        postgres_server.url_with_password(PASSWORD, "nosuchdb"): 'database "nosuchdb" does not exist',
        f"postgresql+nodriver://postgres:{PASSWORD}@127.0.0.1:{port}/slidingmode":
            "Can't load plugin: sqlalchemy.dialects:postgresql.nodriver",
        f"postgresql+psycopg2://nobody:{PASSWORD}@127.0.0.1:{port}/slidingmode": 'role "nobody" does not exist',
    }
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        for url, says in cases.items():
            t0 = time.perf_counter()
            with pytest.raises(StorageError) as exc:
                run_tune(sc, "ctc_pd", 1, tmp_path / "failed", storage=url, workers=1, progress=False)
            assert time.perf_counter() - t0 < 15
            e = exc.value
            assert str(e).startswith(f"storage {mask_url(url)}: cannot connect: "), str(e)
            assert says in str(e) and "\n" not in str(e) and e.url == mask_url(url) and ":***@" in e.url
            _no_password(e, repr(e), e.url, e.args)
            assert e.__suppress_context__ and e.__cause__ is None  # no chained traceback quoting the driver
        with pytest.raises(ParameterError, match=r"storage no:\*\*\*@url: not a database URL"):
            run_tune(sc, "ctc_pd", 1, tmp_path / "failed", storage=f"no:{PASSWORD}@url", workers=1, progress=False)
        # and one that connects: the returned dict, the files, the output and the logs hold no password
        url = postgres_server.url_with_password(PASSWORD)
        res = run_tune(sc, "ctc_pd", 2, tmp_path / "ok", storage=url, seed=2, batch=2, workers=1, progress=False)
        assert res["storage"] == mask_url(url) == f"postgresql+psycopg2://postgres:***@127.0.0.1:{port}/slidingmode"
        assert res["trials"] == 2
        _no_password(repr(res))
        # a mismatching rerun names the study's storage, masked
        with pytest.raises(ParameterError, match=r"in postgresql\+psycopg2://postgres:\*\*\*@127.0.0.1.* was run with"):
            run_tune(sc, "ctc_pd", 2, tmp_path / "ok", storage=url, seed=3, batch=2, workers=1, progress=False)
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert {p.name for p in files} >= {"best.toml", "trials.csv"}
    for p in files:
        assert PASSWORD.encode() not in p.read_bytes(), p
    out, err = capfd.readouterr()
    _no_password(out, err, caplog.text, *(str(w.message) for w in seen))


def _completed(url: str, study: str) -> int:
    import psycopg2

    try:
        with psycopg2.connect(url.replace("postgresql+psycopg2", "postgresql"), connect_timeout=2) as con:
            with con.cursor() as cur:
                cur.execute("select count(*) from trials t join studies s on s.study_id = t.study_id "
                            "where s.study_name = %s and t.state = 'COMPLETE'", (study,))
                return cur.fetchone()[0]
    except psycopg2.Error:
        return 0


def _after_first_trial(server, study: str, action):
    """A thread that runs ``action()`` once the study has a completed trial; the times it did."""
    seen = {}

    def watch():
        deadline = time.time() + 300
        while time.time() < deadline and _completed(server.url, study) < 1:
            time.sleep(0.02)
        seen["start"] = time.time()
        action()
        seen["end"] = time.time()

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    return t, seen


class _Logged(logging.Handler):
    """Sets ``seen`` once a record containing ``text`` is logged."""

    def __init__(self, text: str):
        super().__init__(logging.WARNING)
        self.text = text
        self.seen = threading.Event()

    def emit(self, record):
        if self.text in record.getMessage():
            self.seen.set()


def test_tuning_rides_out_a_server_restart(postgres_server, tmp_path, caplog, capfd):
    """The server stops (fast shutdown: connections dropped) after the first trial, stays down
    until the run has met the outage (a storage call failed and is being retried; at least 2 s)
    and comes back; the run retries through it to the trials of an undisturbed run."""
    caplog.set_level(logging.WARNING, logger="slidingmode")
    sc = _scenario("restart")
    # one short run per trial, so the main thread meets the outage between runs
    kw = dict(seed=4, batch=2, workers=1, samples=0, progress=False)
    lite = run_tune(sc, "ctc_pd", 12, tmp_path / "lite", **kw)  # undisturbed (SQLite: the same trials as PostgreSQL)

    retrying = _Logged("retrying for up to")
    log = logging.getLogger("slidingmode.studies.storage")
    met = {}

    def outage():
        t0 = time.time()
        postgres_server.stop()
        # down until a storage call has failed: an outage that fell between two calls (a run lasting
        # all of a fixed 2 s) let the pool's pre-ping reconnect afterwards without any retry (seen in CI)
        met["retried"] = retrying.seen.wait(120)
        time.sleep(max(0.0, 2.0 - (time.time() - t0)))
        postgres_server.start()

    url = postgres_server.url_with_password(PASSWORD)
    log.addHandler(retrying)
    watcher, seen = _after_first_trial(postgres_server, "restart-ctc_pd", outage)
    try:
        res = run_tune(sc, "ctc_pd", 12, tmp_path / "pg", storage=url, **kw)
        done = time.time()
    finally:
        log.removeHandler(retrying)
        watcher.join(60)
        postgres_server.ensure_running()
    assert met.get("retried"), "the run should have met the outage"
    assert seen["end"] < done, "the outage should fall within the run"
    assert res["storage_retries"] >= 1
    assert (tmp_path / "pg" / "trials.csv").read_bytes() == lite["paths"]["trials"].read_bytes()
    assert (tmp_path / "pg" / "best.toml").read_bytes() == lite["paths"]["best"].read_bytes()
    assert "retrying for up to 30 s" in caplog.text and "succeeded after" in caplog.text
    out, err = capfd.readouterr()
    _no_password(caplog.text, out, err, repr(res))
    assert "Traceback" not in err and "[SQL:" not in err  # no multi-line database messages
    print(f"outage {seen['end'] - seen['start']:.1f} s, {res['storage_retries']} retries")


def test_a_server_stopped_for_good_ends_in_one_storage_error(postgres_server, tmp_path, caplog):
    sc = _scenario("stopped")
    url = postgres_server.url_with_password(PASSWORD)
    watcher, seen = _after_first_trial(postgres_server, "stopped-ctc_pd", postgres_server.stop)
    try:
        with pytest.raises(StorageError) as exc:
            run_tune(sc, "ctc_pd", 12, tmp_path / "pg", storage=url, seed=4, batch=2, workers=1, samples=0,
                     progress=False, storage_retry=3)
        raised = time.time()
    finally:
        watcher.join(60)
        postgres_server.ensure_running()
    e = exc.value
    assert raised - seen["end"] < 3 + 10, "retries for 3 s (not the default 30 s), then the error"
    masked = f"postgresql+psycopg2://postgres:***@127.0.0.1:{postgres_server.port}/slidingmode"
    assert str(e).startswith(f"storage {masked}: ") and " failed (retried for 3 s): " in str(e), str(e)
    assert "\n" not in str(e) and e.url == masked
    _no_password(e, repr(e), caplog.text)
    assert not (tmp_path / "pg" / "best.toml").exists()
    print(f"{raised - seen['end']:.1f} s after the stop: {e}")
