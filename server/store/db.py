"""Engine construction and every piece of dialect-specific SQL of the job store.

SQLite (default): WAL journal so readers never block the writer, ``synchronous=FULL`` (each commit is on disk
before it returns), a busy timeout, and transactions begun
with ``BEGIN IMMEDIATE`` (the write lock is taken at the start, so two claimers serialise instead of
failing on a lock upgrade); read-only work opts into a plain deferred ``BEGIN``.
PostgreSQL: the claim's candidate row (and the expired leases a claim settles) are locked with
``FOR UPDATE SKIP LOCKED``, so concurrent claimers never wait on each other; lease times come from the
database server's clock (workers on many hosts need not agree on the time); a transaction that puts a job
in the queue sends ``NOTIFY ersim_jobs`` so idle workers waiting in ``LISTEN`` wake up at once.
"""

from __future__ import annotations

import datetime as dt
import errno
import sqlite3

from sqlalchemy import (
    Connection,
    DateTime,
    Engine,
    Interval,
    Select,
    create_engine,
    event,
    func,
    literal,
    text,
    type_coerce,
)
from sqlalchemy.engine import make_url
from sqlalchemy.exc import DBAPIError, OperationalError

from server.store.models import utcnow

#: SQLite added ``UPDATE ... RETURNING`` in 3.35.
MIN_SQLITE_VERSION = (3, 35, 0)

#: Execution option marking a connection whose transactions only read.
READONLY = "ersim_readonly"

#: PostgreSQL notification channel: "a job may be claimable now".
JOBS_CHANNEL = "ersim_jobs"


def make_engine(url: str) -> Engine:
    """Create the store's engine for ``url`` (``sqlite:///path`` or ``postgresql+psycopg://...``)."""
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite":
        return create_engine(url, pool_pre_ping=True)
    if sqlite3.sqlite_version_info < MIN_SQLITE_VERSION:
        raise RuntimeError(
            f"SQLite {sqlite3.sqlite_version} is too old: the job queue needs UPDATE ... RETURNING (>= 3.35)"
        )
    engine = create_engine(url, connect_args={"timeout": 30.0, "check_same_thread": False})

    @event.listens_for(engine, "connect")
    def _configure(dbapi_connection, _record):
        dbapi_connection.isolation_level = None  # SQLAlchemy emits BEGIN itself (below)
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA synchronous=FULL")  # an accepted job survives power loss (server/README.md)
        cursor.execute("PRAGMA busy_timeout=30000")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _begin(connection):
        mode = "DEFERRED" if connection.get_execution_options().get(READONLY) else "IMMEDIATE"
        connection.exec_driver_sql(f"BEGIN {mode}")

    return engine


def readonly(engine: Engine) -> Engine:
    """A view of ``engine`` whose transactions begin deferred (SQLite) and take no write lock."""
    return engine.execution_options(**{READONLY: True})


def lock_claim_candidate(statement: Select, engine: Engine) -> Select:
    """Make the claim's candidate SELECT skip rows other claimers hold (PostgreSQL); SQLite needs nothing
    because ``BEGIN IMMEDIATE`` already serialises claimers."""
    if is_postgresql(engine):
        return statement.with_for_update(skip_locked=True)
    return statement


def is_postgresql(engine: Engine | Connection) -> bool:
    return engine.dialect.name == "postgresql"


def database_now(engine: Engine, offset_seconds: float = 0.0):
    """The current UTC time plus ``offset_seconds``, for use inside a statement.

    PostgreSQL: the server's clock (``timezone('UTC', statement_timestamp())``), one clock for workers on
    every host; SQLite (one host): this process's clock as a bound value.
    """
    offset = dt.timedelta(seconds=offset_seconds)
    if not is_postgresql(engine):
        return utcnow() + offset
    now = type_coerce(func.timezone("UTC", func.statement_timestamp()), DateTime())
    return now + literal(offset, Interval()) if offset_seconds else now


def notify_jobs_available(connection: Connection) -> None:
    """Wake idle workers (PostgreSQL ``NOTIFY``, delivered when the transaction commits); no-op on SQLite."""
    if is_postgresql(connection):
        connection.execute(text("SELECT pg_notify(:channel, '')"), {"channel": JOBS_CHANNEL})


def libpq_conninfo(url: str) -> str:
    """The libpq URL (for a raw psycopg connection) of a ``postgresql+psycopg://`` SQLAlchemy URL."""
    return make_url(url).set(drivername="postgresql").render_as_string(hide_password=False)


#: SQLSTATEs (PostgreSQL) and SQLite messages of a store that takes no writes, by what is wrong.
_STORAGE_SQLSTATES = {"53100": "full", "53400": "full", "25006": "read-only"}
_STORAGE_MESSAGES = {
    "database or disk is full": "full",
    "readonly database": "read-only",
    "no such table": "missing its tables",
}
#: errno values of a filesystem that takes no writes.
_STORAGE_ERRNOS = {errno.ENOSPC: "full", errno.EDQUOT: "full", errno.EROFS: "read-only"}


def storage_failure(exc: BaseException) -> str | None:
    """What is wrong when ``exc`` says the store's storage takes no writes ("full", "read-only", "missing its
    tables"), a state a retry does not cure; None for any other error."""
    if isinstance(exc, OSError) and not isinstance(exc, DBAPIError):
        return _STORAGE_ERRNOS.get(exc.errno)
    if not isinstance(exc, DBAPIError):
        return None
    orig = exc.orig
    state = getattr(orig, "sqlstate", None) or getattr(orig, "pgcode", None)
    if state in _STORAGE_SQLSTATES:
        return _STORAGE_SQLSTATES[state]
    message = str(orig).lower()
    return next((what for text, what in _STORAGE_MESSAGES.items() if text in message), None)


def is_transient(exc: BaseException) -> bool:
    """A database error that a retry may cure: unreachable server, dropped connection, lock timeout (not a
    full, read-only or emptied store: :func:`storage_failure`)."""
    transient = isinstance(exc, OperationalError) or (isinstance(exc, DBAPIError) and exc.connection_invalidated)
    return transient and storage_failure(exc) is None
