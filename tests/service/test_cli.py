"""The ``ersim serve``, ``ersim worker`` and ``ersim db`` commands and the typed settings."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from ersim.config import SimulationConfig
from server.settings import Settings
from server.store import JobStore, make_engine
from server.store.migrate import upgrade
from tests.support.service import free_port, service_env

pytestmark = pytest.mark.slow  # real ersim serve / worker / db subprocesses


def ersim(*args: str, cwd: Path | None = None, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ersim", *args],
        cwd=cwd,
        env=service_env(**env),
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_settings_come_from_ersim_environment_variables(monkeypatch, tmp_path):
    monkeypatch.setenv("ERSIM_DATA_DIR", str(tmp_path / "d"))
    monkeypatch.setenv("ERSIM_WORKERS", "5")
    monkeypatch.setenv("ERSIM_API_KEY", "k")
    monkeypatch.setenv("ERSIM_LEASE_SECONDS", "12.5")
    settings = Settings()
    assert (settings.data_dir, settings.workers, settings.api_key, settings.lease_seconds) == (
        tmp_path / "d",
        5,
        "k",
        12.5,
    )
    assert settings.resolved_database_url == f"sqlite:///{(tmp_path / 'd' / 'ersim.db').resolve()}"
    assert Settings(database_url="sqlite:////x.db").resolved_database_url == "sqlite:////x.db"
    with pytest.raises(ValueError, match="heartbeat_seconds"):
        Settings(heartbeat_seconds=20.0)
    monkeypatch.setenv("ERSIM_WORKERS", "-1")
    with pytest.raises(ValueError, match="workers"):
        Settings()


def test_db_upgrade_current_downgrade(tmp_path):
    data = str(tmp_path / "data")
    upgraded = ersim("db", "upgrade", "--data-dir", data)
    assert upgraded.returncode == 0 and upgraded.stdout.strip() == "0004", upgraded.stderr
    assert ersim("db", "current", "--data-dir", data).stdout.strip() == "0004"
    assert ersim("db", "downgrade", "base", "--data-dir", data).stdout.strip() == "base"
    assert (tmp_path / "data" / "ersim.db").is_file()


def test_serve_on_a_fresh_default_data_dir(tmp_path):
    port = free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "ersim", "serve", "--workers", "0", "--port", str(port)],
        cwd=tmp_path,
        env=service_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline, health = time.monotonic() + 60, None
        while time.monotonic() < deadline and health is None:
            try:
                health = httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=2).json()
            except httpx.HTTPError:
                assert process.poll() is None, process.stderr.read().decode()
                time.sleep(0.2)
        assert health == {"status": "ok", "database": "ok", "workers": {"alive": 0, "expected": 0}}
        assert (tmp_path / "ersim-data" / "ersim.db").is_file() and (tmp_path / "ersim-data" / "results").is_dir()
    finally:
        process.terminate()
        assert process.wait(30) == 0


def test_standalone_worker_with_a_database_url_drains_the_queue_in_burst_mode(tmp_path):
    url = f"sqlite:///{tmp_path / 'elsewhere.db'}"
    upgrade(url)
    store = JobStore(make_engine(url))
    ids = [
        store.submit(SimulationConfig(n_particles=3, duration=0.5, output_interval=0.1, seed=s))[0].id for s in range(3)
    ]
    done = ersim("worker", "--data-dir", str(tmp_path / "data"), "--database-url", url, "--burst")
    assert done.returncode == 0, done.stderr
    assert [store.get(i).status for i in ids] == ["completed"] * 3
    assert sorted((tmp_path / "data" / "results").glob("*.h5")) == [
        tmp_path / "data" / "results" / store.get(i).result_path for i in ids
    ]
    assert not (tmp_path / "data" / "ersim.db").exists()  # the URL, not the data dir's default, was used


def test_db_commands_on_postgresql_by_flag_and_by_environment(pg_empty_url):
    upgraded = ersim("db", "upgrade", "0001", "--database-url", pg_empty_url)
    assert upgraded.returncode == 0 and upgraded.stdout.strip() == "0001", upgraded.stderr
    assert ersim("db", "upgrade", ERSIM_DATABASE_URL=pg_empty_url).stdout.strip() == "0004"  # from the previous
    assert ersim("db", "current", ERSIM_DATABASE_URL=pg_empty_url).stdout.strip() == "0004"
    assert ersim("db", "downgrade", "base", "--database-url", pg_empty_url).stdout.strip() == "base"


def test_worker_settings_and_serve_refusing_a_results_dir_it_would_not_serve(tmp_path, monkeypatch):
    monkeypatch.setenv("ERSIM_RESULTS_DIR", str(tmp_path / "mnt"))
    monkeypatch.setenv("ERSIM_IDLE_TIMEOUT", "30")
    monkeypatch.setenv("ERSIM_LISTEN", "false")
    settings = Settings(data_dir=tmp_path / "d", database_url="postgresql+psycopg://h/db")
    assert (settings.resolved_results_dir, settings.served_results_dir) == (
        tmp_path / "mnt",
        tmp_path / "d" / "results",
    )
    assert (settings.idle_timeout, settings.max_jobs, settings.listen) == (30.0, None, False)
    settings.prepare_data_dir()
    assert (tmp_path / "mnt").is_dir() and not (tmp_path / "d").exists()  # no SQLite file to hold
    with pytest.raises(ValueError, match="max_jobs"):
        Settings(max_jobs=0)
    refused = ersim(
        "serve", "--data-dir", str(tmp_path / "d"), "--workers", "0", ERSIM_RESULTS_DIR=str(tmp_path / "mnt")
    )
    assert refused.returncode == 2 and "ERSIM_RESULTS_DIR" in refused.stderr and "is for workers" in refused.stderr
