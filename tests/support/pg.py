"""A real PostgreSQL server for the service tests: the one on 127.0.0.1, or a private one started here.

Order of preference: ``ERSIM_TEST_POSTGRES_URL`` (a libpq URL of a role that may create databases);
a server already listening on 127.0.0.1:5432 (roles ``$PGUSER``, postgres, the current user; trust or
``$PGPASSWORD`` authentication); a throw-away cluster made with ``initdb`` and ``pg_ctl`` in a temporary
directory on a free port (not possible as root, which ``initdb`` refuses). Each test session works in its
own database ``ersim_test_<random>``, dropped at the end; :func:`reset_schema` empties it between tests.
"""

from __future__ import annotations

import atexit
import getpass
import os
import secrets
import shutil
import socket
import subprocess
import tempfile
import time

try:
    import psycopg
except ImportError:  # the tests that need PostgreSQL skip, naming the missing driver
    psycopg = None

#: Why no server could be used (the skip message), set by :func:`admin_conninfo`.
unavailable_reason: str | None = None
_admin: str | None = None
_searched = False


def _try(conninfo: str) -> bool:
    try:
        with psycopg.connect(conninfo, connect_timeout=3) as conn:
            conn.execute("SELECT 1")
        return True
    except psycopg.Error:
        return False


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _start_private_cluster() -> str | None:
    """initdb + pg_ctl start in a temporary directory; returns its admin conninfo, or None."""
    global unavailable_reason
    initdb, pg_ctl = shutil.which("initdb"), shutil.which("pg_ctl")
    if initdb is None or pg_ctl is None:
        unavailable_reason = "no PostgreSQL server on 127.0.0.1:5432 and no initdb/pg_ctl on PATH to start one"
        return None
    if os.geteuid() == 0:
        unavailable_reason = "no PostgreSQL server on 127.0.0.1:5432, and initdb refuses to run as root"
        return None
    root = tempfile.mkdtemp(prefix="ersim-pg-")
    data, port = os.path.join(root, "data"), _free_port()
    subprocess.run([initdb, "-D", data, "-A", "trust", "-U", "postgres"], check=True, capture_output=True)
    subprocess.run(
        [
            pg_ctl,
            "-D",
            data,
            "-l",
            os.path.join(root, "log"),
            "-w",
            "-o",
            f"-p {port} -k {root} -c listen_addresses=127.0.0.1",
            "start",
        ],
        check=True,
        capture_output=True,
    )
    atexit.register(
        lambda: (
            subprocess.run([pg_ctl, "-D", data, "-m", "immediate", "stop"], capture_output=True, check=False),
            shutil.rmtree(root, ignore_errors=True),
        )
    )
    return f"postgresql://postgres@127.0.0.1:{port}/postgres"


def admin_conninfo() -> str | None:
    """A libpq URL of a role allowed to create databases, or None (see ``unavailable_reason``)."""
    global _admin, _searched, unavailable_reason
    if _searched:
        return _admin
    _searched = True
    if psycopg is None:
        unavailable_reason = "the psycopg driver is not installed (pip install 'psycopg[binary]')"
        return None
    if os.environ.get("ERSIM_TEST_POSTGRES_URL"):
        _admin = os.environ["ERSIM_TEST_POSTGRES_URL"]
        if not _try(_admin):
            unavailable_reason = f"ERSIM_TEST_POSTGRES_URL={_admin} is not reachable"
            _admin = None
        return _admin
    password = os.environ.get("PGPASSWORD")
    for user in dict.fromkeys(filter(None, (os.environ.get("PGUSER"), "postgres", getpass.getuser()))):
        for database in ("postgres", "template1"):
            auth = f"{user}:{password}" if password else user
            candidate = f"postgresql://{auth}@127.0.0.1:5432/{database}"
            if _try(candidate):
                _admin = candidate
                return _admin
    _admin = _start_private_cluster()
    return _admin


def create_database() -> tuple[str, str]:
    """Create ``ersim_test_<random>``; returns (its SQLAlchemy URL for psycopg, its name)."""
    name = f"ersim_test_{secrets.token_hex(4)}"
    with psycopg.connect(admin_conninfo(), autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    base = admin_conninfo().rsplit("/", 1)[0]
    return base.replace("postgresql://", "postgresql+psycopg://", 1) + f"/{name}", name


def drop_database(name: str) -> None:
    with psycopg.connect(admin_conninfo(), autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def admin_execute(sql: str, *params) -> list:
    """Run one statement on the admin connection (e.g. pg_terminate_backend); returns its rows."""
    with psycopg.connect(admin_conninfo(), autocommit=True) as conn:
        cursor = conn.execute(sql, params or None)
        return cursor.fetchall() if cursor.description else []


def reset_schema(name: str) -> None:
    """Drop every table of database ``name`` (a fresh, empty public schema) for the next test."""
    with psycopg.connect(admin_conninfo().rsplit("/", 1)[0] + f"/{name}", autocommit=True) as conn:
        conn.execute(
            "SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
            "WHERE datname = current_database() AND pid <> pg_backend_pid()"
        )
        deadline = time.monotonic() + 5
        while conn.execute(
            "SELECT count(*) FROM pg_stat_activity WHERE datname = current_database() "
            "AND pid <> pg_backend_pid() AND backend_type = 'client backend'"
        ).fetchone()[0]:
            if time.monotonic() > deadline:
                break
            time.sleep(0.02)
        conn.execute("DROP SCHEMA public CASCADE")
        conn.execute("CREATE SCHEMA public")
