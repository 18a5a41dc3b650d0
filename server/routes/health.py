"""``/healthz`` (the job store and the results directory take writes, enough workers heartbeat) and
``/workers`` (who they are)."""

from __future__ import annotations

import os
import threading
from pathlib import Path

from fastapi import APIRouter

from server.errors import ApiError, storage_error
from server.routes.jobs import SettingsDep, StoreDep, problem_responses
from server.schemas import Health, WorkerList, WorkerPublic, WorkersHealth
from server.settings import Settings

router = APIRouter(tags=["health"])


def alive_window(settings: Settings) -> float:
    """A worker counts as alive while its last heartbeat is within 3 heartbeat (or idle poll) intervals."""
    return 3.0 * max(settings.heartbeat_seconds, settings.poll_seconds)


def probe_results_dir(results_dir: Path) -> None:
    """Write, fsync and remove a 4 KiB file in the results directory (raises OSError when it cannot)."""
    probe = Path(results_dir) / f".ersim-healthz-{os.getpid()}-{threading.get_ident()}"
    try:
        with open(probe, "wb") as handle:
            handle.write(bytes(4096))
            handle.flush()
            os.fsync(handle.fileno())
    finally:
        probe.unlink(missing_ok=True)


@router.get(
    "/healthz",
    response_model=Health,
    responses=problem_responses(503, 507),
    summary="Database writable (the file it opened), results directory writable; workers alive (heartbeat "
    "within 3 intervals) against those expected",
)
def healthz(store: StoreDep, settings: SettingsDep):
    try:
        store.check_writable()
        alive = len(store.alive_workers(alive_window(settings)))
    except Exception as exc:
        error = storage_error(exc)
        if error is not None:
            raise error from exc
        raise ApiError(503, f"database unavailable: {type(exc).__name__}: {exc}") from exc
    try:
        probe_results_dir(settings.served_results_dir)
    except OSError as exc:
        raise storage_error(exc, "the results directory") or ApiError(
            503, f"the results directory cannot be written: {exc.strerror}"
        ) from exc
    return Health(
        status="ok" if alive >= settings.workers else "degraded",
        database="ok",
        workers=WorkersHealth(alive=alive, expected=settings.workers),
    )


@router.get(
    "/workers",
    response_model=WorkerList,
    responses=problem_responses(503),
    summary="Live workers on every host: host, pid, current job, last heartbeat, results directory",
)
def list_workers(store: StoreDep, settings: SettingsDep):
    window = alive_window(settings)
    try:
        records = store.alive_workers(window)
    except Exception as exc:
        raise ApiError(503, f"database unavailable: {type(exc).__name__}: {exc}") from exc
    return WorkerList(
        workers=[
            WorkerPublic(
                id=r.id,
                host=r.hostname,
                pid=r.pid,
                current_job=r.current_job_id,
                last_heartbeat=r.heartbeat_at,
                started_at=r.started_at,
                results_dir=r.results_dir,
            )
            for r in records
        ],
        alive_within_seconds=window,
    )
