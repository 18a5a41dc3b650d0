"""Fixtures of the service tests: migrated stores on SQLite and PostgreSQL, and a shared ``ersim serve``.

``db_url`` and ``store`` are parametrised over both backends (``sqlite``, ``postgresql``), so the queue
contract and the worker loop are proven on each; ``pg_url`` is a fresh PostgreSQL database alone. The
PostgreSQL server is found or started by ``tests.support.pg``; without one those cases skip, saying why.

Servers run the real CLI (uvicorn on 127.0.0.1, a free port, a SQLite file and HDF5 results in a temporary
data directory) through ``tests.support.service``; their workers run ``tests.support.toy_runner.run_toy``.
"""

from __future__ import annotations

import os
import subprocess

import pytest

from server.store import JobStore, make_engine
from server.store.migrate import upgrade
from tests.support import pg
from tests.support.service import ServerProcess


@pytest.fixture
def small_disk(tmp_path):
    """A 16 MiB tmpfs mounted for the test (root only), so a test can fill it; unmounted afterwards."""
    if os.geteuid() != 0:
        pytest.skip("full-disk cases need root to mount a small tmpfs")
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(disk)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {mounted.stderr.decode().strip()}")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


@pytest.fixture(scope="session")
def pg_session_database():
    """One PostgreSQL database for the session (URL, name); dropped at the end."""
    if pg.admin_conninfo() is None:
        pytest.skip(f"PostgreSQL backend not tested: {pg.unavailable_reason}")
    url, name = pg.create_database()
    yield url, name
    pg.drop_database(name)


@pytest.fixture
def pg_empty_url(pg_session_database) -> str:
    """The session's PostgreSQL database with an empty schema (no tables, no Alembic version)."""
    url, name = pg_session_database
    pg.reset_schema(name)
    return url


@pytest.fixture
def pg_url(pg_empty_url) -> str:
    """A migrated, empty PostgreSQL job store."""
    upgrade(pg_empty_url)
    return pg_empty_url


@pytest.fixture(params=["sqlite", "postgresql"])
def backend(request) -> str:
    return request.param


@pytest.fixture
def empty_db_url(backend, tmp_path, request) -> str:
    """An empty database of the parametrised backend (no tables)."""
    if backend == "sqlite":
        return f"sqlite:///{tmp_path / 'ersim.db'}"
    return request.getfixturevalue("pg_empty_url")


@pytest.fixture
def db_url(empty_db_url) -> str:
    """A migrated, empty job store of the parametrised backend."""
    upgrade(empty_db_url)
    return empty_db_url


@pytest.fixture
def store(db_url) -> JobStore:
    store = JobStore(make_engine(db_url))
    yield store
    store.engine.dispose()


@pytest.fixture(scope="session")
def api_server(tmp_path_factory):
    """One ``ersim serve`` with 2 workers shared by the REST and client tests (toy outputs take 20 ms)."""
    server = ServerProcess(tmp_path_factory.mktemp("api") / "data", workers=2, ERSIM_TOY_OUTPUT_SECONDS="0.02")
    server.start()
    yield server
    server.stop()
