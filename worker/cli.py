"""``ersim worker``: run one worker process against the job database and a results directory.

On one machine: ``ersim worker --data-dir D`` (SQLite in D, files in D/results). On other hosts:
``ersim worker --database-url postgresql+psycopg://... --results-dir /shared/ersim/results`` where the
results directory is the server's ``<data-dir>/results`` mounted from shared storage.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported when the command runs, so that ``ersim --help`` stays quick
    from server.settings import Settings


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ersim worker", description="Run one job worker process.")
    parser.add_argument("--data-dir", type=Path, help="data directory (default $ERSIM_DATA_DIR or ./ersim-data)")
    parser.add_argument(
        "--database-url",
        help="SQLAlchemy URL, e.g. postgresql+psycopg://user@host/ersim (default: the data directory's SQLite file)",
    )
    parser.add_argument(
        "--results-dir",
        type=Path,
        help="where job files are written: the server's <data-dir>/results, e.g. on a network "
        "filesystem (default: <data-dir>/results)",
    )
    parser.add_argument("--max-jobs", type=int, help="exit after running this many jobs")
    parser.add_argument("--idle-timeout", type=float, help="exit after this many seconds without a job")
    parser.add_argument(
        "--no-listen",
        dest="listen",
        action="store_false",
        default=None,
        help="PostgreSQL: poll every --poll-seconds instead of waiting on LISTEN/NOTIFY",
    )
    parser.add_argument("--runner", help="module:function of the simulation runner (advanced)")
    parser.add_argument("--lease-seconds", type=float)
    parser.add_argument("--heartbeat-seconds", type=float)
    parser.add_argument("--poll-seconds", type=float)
    parser.add_argument("--burst", action="store_true", help="exit when the queue is empty")
    parser.add_argument("--no-migrate", action="store_true", help="do not apply database migrations at start")
    parser.add_argument("--parent-pid", type=int, help=argparse.SUPPRESS)
    return parser


def settings_from_args(args: argparse.Namespace) -> Settings:
    """Settings from the environment, overridden by the options given on the command line."""
    from server.settings import Settings

    names = (
        "data_dir",
        "database_url",
        "results_dir",
        "runner",
        "lease_seconds",
        "heartbeat_seconds",
        "poll_seconds",
        "listen",
        "max_jobs",
        "idle_timeout",
    )
    overrides = {name: getattr(args, name) for name in names if getattr(args, name, None) is not None}
    return Settings(**overrides)


def main(argv: list[str] | None = None) -> int:
    """Run one job worker process against a data directory.

    ``ersim worker``: claim jobs from the store and run them until stopped.
    """
    args = build_parser().parse_args(argv)
    settings = settings_from_args(args)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s[%(process)d] %(message)s")
    logging.getLogger("alembic").setLevel(logging.WARNING)  # no per-plugin start-up lines

    from sqlalchemy.exc import DBAPIError

    from server.store import JobStore, make_engine
    from server.store.db import storage_failure
    from server.store.queue import StoreReplaced
    from server.store.storage import ResultsStorageMismatch, bind_results_dir
    from worker.loop import Worker
    from worker.wakeup import make_waiter

    settings.prepare_data_dir()
    url = settings.resolved_database_url
    if not args.no_migrate:
        from server.store.migrate import upgrade

        upgrade(url)
    store = JobStore(make_engine(url))
    try:
        bind_results_dir(store, settings.resolved_results_dir)
    except ResultsStorageMismatch as exc:
        raise SystemExit(f"ersim worker: {exc}") from exc
    worker = Worker(
        store,
        settings.resolved_results_dir,
        runner_path=settings.runner,
        lease_seconds=settings.lease_seconds,
        heartbeat_seconds=settings.heartbeat_seconds,
        poll_seconds=settings.poll_seconds,
        max_job_seconds=settings.max_job_seconds,
        waiter=make_waiter(url, settings.poll_seconds, settings.lease_seconds, settings.listen),
        parent_pid=args.parent_pid,
    )
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: worker.stop_event.set())
    try:
        worker.run_forever(burst=args.burst, max_jobs=settings.max_jobs, idle_timeout=settings.idle_timeout)
    except (DBAPIError, StoreReplaced) as exc:  # riding_out_transient let it through: a retry will not cure it
        failure = storage_failure(exc)
        reason = f"the job database is {failure}" if failure else f"{type(exc).__name__}: {exc}"
        logging.getLogger("ersim.worker").error("worker %s: stopping, not retrying: %s", worker.id, reason)
        return 3
    if worker.file_left_open is not None:  # skip the interpreter's clean-up, which would retry HDF5's failed close
        logging.shutdown()
        os._exit(4)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
