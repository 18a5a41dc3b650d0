"""``ersim serve`` (uvicorn + K supervised worker processes) and ``ersim db`` (migrations)."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported when a command runs, so that ``ersim --help`` stays quick
    from server.settings import Settings

log = logging.getLogger("ersim.serve")

#: Settings a worker process inherits from ``ersim serve`` (as ERSIM_* environment variables).
WORKER_SETTINGS = (
    "runner",
    "lease_seconds",
    "heartbeat_seconds",
    "poll_seconds",
    "max_attempts",
    "listen",
    "max_job_seconds",
)


class WorkerSupervisor:
    """Keeps ``count`` worker processes running; restarts one that dies (with back-off if it keeps dying)."""

    def __init__(self, settings: Settings, count: int, grace_seconds: float = 30.0):
        self.settings, self.count, self.grace_seconds = settings, count, grace_seconds
        self.processes: list[subprocess.Popen | None] = [None] * count
        self._started_at = [0.0] * count
        self._backoff = [0.0] * count
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="worker-supervisor", daemon=True)
        self.restarts = 0

    def _command(self) -> list[str]:
        return [
            sys.executable,
            "-m",
            "worker.cli",
            "--data-dir",
            str(self.settings.data_dir),
            "--database-url",
            self.settings.resolved_database_url,
            "--no-migrate",
            "--parent-pid",
            str(os.getpid()),
        ]

    def _environment(self) -> dict[str, str]:
        env = dict(os.environ)
        for name in WORKER_SETTINGS:
            env[f"ERSIM_{name.upper()}"] = str(getattr(self.settings, name))
        return env

    def _spawn(self, slot: int) -> None:
        self.processes[slot] = subprocess.Popen(self._command(), env=self._environment())
        self._started_at[slot] = time.monotonic()
        log.info("worker %d started (pid %d)", slot, self.processes[slot].pid)

    def start(self) -> None:
        for slot in range(self.count):
            self._spawn(slot)
        self._thread.start()

    def _watch(self) -> None:
        while not self._stopping.wait(0.5):
            for slot, process in enumerate(self.processes):
                if process is None or process.poll() is None or self._stopping.is_set():
                    continue
                lived = time.monotonic() - self._started_at[slot]
                self._backoff[slot] = 0.0 if lived > 30.0 else min(30.0, max(1.0, 2.0 * self._backoff[slot]))
                log.warning(
                    "worker %d (pid %d) exited with %s after %.1f s; restarting in %.0f s",
                    slot,
                    process.pid,
                    process.returncode,
                    lived,
                    self._backoff[slot],
                )
                if self._stopping.wait(self._backoff[slot]):
                    return
                self._spawn(slot)
                self.restarts += 1

    def stop(self) -> None:
        """SIGTERM every worker (each releases its job at its next checkpoint), SIGKILL after the grace time."""
        self._stopping.set()
        if self._thread.is_alive():
            self._thread.join()
        live = [p for p in self.processes if p is not None and p.poll() is None]
        for process in live:
            process.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + self.grace_seconds
        for process in live:
            try:
                process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("worker pid %d did not stop in %.0f s; killing it", process.pid, self.grace_seconds)
                process.kill()
                process.wait()


def _settings(args: argparse.Namespace, names: tuple[str, ...]) -> Settings:
    from server.settings import Settings

    overrides = {name: getattr(args, name) for name in names if getattr(args, name, None) is not None}
    return Settings(**overrides)


def serve_main(argv: list[str] | None = None) -> int:
    """Start the job API server with its worker processes.

    ``ersim serve``: migrate, start K workers, serve the API with uvicorn until interrupted (the first line
    of this docstring is the command's line in ``ersim --help``).
    """
    parser = argparse.ArgumentParser(prog="ersim serve", description="Serve the job API with worker processes.")
    parser.add_argument("--host", help="bind address (default 127.0.0.1)")
    parser.add_argument("--port", type=int, help="port (default 8000)")
    parser.add_argument("--workers", type=int, help="worker processes (default 2; 0 serves the API alone)")
    parser.add_argument("--data-dir", type=Path, help="database and results directory (default ./ersim-data)")
    parser.add_argument("--database-url", help="SQLAlchemy URL (default: SQLite file in the data directory)")
    parser.add_argument("--runner", help="module:function of the simulation runner (advanced)")
    parser.add_argument(
        "--shutdown-grace", type=float, default=30.0, help="seconds workers get to reach a checkpoint on shutdown"
    )
    parser.add_argument("--log-level", default="info")
    args = parser.parse_args(argv)
    settings = _settings(args, ("host", "port", "workers", "data_dir", "database_url", "runner"))
    if settings.results_dir is not None and settings.results_dir.resolve() != settings.served_results_dir.resolve():
        parser.error(
            f"the server serves results from <data-dir>/{settings.served_results_dir.name} "
            f"({settings.served_results_dir}); ERSIM_RESULTS_DIR={settings.results_dir} is for workers: "
            "point --data-dir at the shared storage instead"
        )
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s[%(process)d] %(message)s")
    logging.getLogger("alembic").setLevel(logging.WARNING)  # no per-plugin start-up lines

    import uvicorn

    from server.app import create_app
    from server.store.migrate import upgrade
    from server.store.storage import ResultsStorageMismatch, bind_results_dir

    settings.prepare_data_dir()
    upgrade(settings.resolved_database_url)
    app = create_app(settings)
    try:  # the results storage the workers must share (server/store/storage.py)
        bind_results_dir(app.state.store, settings.served_results_dir)
    except ResultsStorageMismatch as exc:
        parser.error(str(exc))
    supervisor = WorkerSupervisor(settings, settings.workers, grace_seconds=args.shutdown_grace)
    # uvicorn shuts down gracefully on SIGINT/SIGTERM, then re-raises the signal to the handler found
    # before it started: this one records it, so the workers are stopped below and the exit code is 0.
    received: list[int] = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda signum, _frame: received.append(signum))
    supervisor.start()
    log.warning(
        "ersim serve: http://%s:%d with %d workers; data in %s (database %s)",
        settings.host,
        settings.port,
        settings.workers,
        settings.data_dir.resolve(),
        settings.resolved_database_url,
    )
    try:
        uvicorn.run(app, host=settings.host, port=settings.port, log_level=args.log_level.lower())
    finally:
        supervisor.stop()
    log.info("stopped (signals received: %s)", received)
    return 0


def db_main(argv: list[str] | None = None) -> int:
    """Manage the job database schema (upgrade, downgrade, current).

    ``ersim db upgrade|downgrade|current`` through Alembic.
    """
    parser = argparse.ArgumentParser(prog="ersim db", description="Manage the job database schema (Alembic).")
    parser.add_argument("action", choices=("upgrade", "downgrade", "current"))
    parser.add_argument("revision", nargs="?", help="target revision (upgrade: default head)")
    parser.add_argument("--data-dir", type=Path)
    parser.add_argument("--database-url")
    args = parser.parse_args(argv)
    settings = _settings(args, ("data_dir", "database_url"))

    from server.store import migrate

    url = settings.resolved_database_url
    if args.action == "upgrade":
        settings.prepare_data_dir()
        migrate.upgrade(url, args.revision or "head")
    elif args.action == "downgrade":
        if not args.revision:
            parser.error("downgrade needs a revision (e.g. base)")
        migrate.downgrade(url, args.revision)
    print(migrate.current_revision(url) or "base")
    return 0


if __name__ == "__main__":
    raise SystemExit(serve_main())
