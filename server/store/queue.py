"""The job queue: submission, atomic claim, lease-fenced worker writes, heartbeats, cancel, sweeps.

Semantics (at-least-once, bounded):
- ``claim`` hands the highest-priority oldest runnable job to one worker in a single
  ``UPDATE ... RETURNING`` inside a write transaction; runnable means queued, or running with an
  expired lease (its worker is presumed dead: ``lost_leases`` += 1). Every claim increments ``attempts``
  and issues a fresh random lease token.
- every worker write carries ``WHERE id = ? AND lease_token = ? AND status = 'running'``; a write that
  matches no row means the lease was lost, and the worker must stop.
- a job whose lease expires when ``attempts >= max_attempts`` fails; a run that raises is retried until
  then (``failures`` += 1); a worker that stops gracefully releases its job without using up an attempt.
- cancel: a queued job is cancelled at once; a running one gets ``cancel_requested`` and its worker
  stops at the next checkpoint.

The same statements run on SQLite and PostgreSQL (``server.store.db`` holds what differs: row locks with
``SKIP LOCKED``, the database clock for lease times, ``NOTIFY`` when a job becomes claimable).
"""

from __future__ import annotations

import datetime as dt
import os
import secrets
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

from sqlalchemy import Engine, case, delete, func, insert, or_, select, true, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, selectinload

from ersim.config import SimulationConfig
from server.store.db import (
    database_now,
    lock_claim_candidate,
    notify_jobs_available,
    readonly,
)
from server.store.models import TERMINAL_STATUSES, Job, JobStatus, StoreMeta, Sweep, WorkerRecord

RUNNING = JobStatus.running.value
QUEUED = JobStatus.queued.value


class JobNotFound(LookupError):
    """No job (or sweep) with this id."""


class InvalidTransition(RuntimeError):
    """The job's status does not allow the requested change (e.g. cancel of a completed job)."""


class IdempotencyConflict(RuntimeError):
    """The Idempotency-Key is already bound to a job with a different config."""


class StoreReplaced(RuntimeError):
    """The SQLite database file was deleted or replaced while this process had it open: what it writes
    now goes to a file nobody else sees."""


class LeaseState(str, Enum):
    """Answer to a fenced worker write."""

    held = "held"
    cancel_requested = "cancel_requested"
    lost = "lost"


@dataclass(frozen=True)
class ClaimedJob:
    """What a worker gets from :meth:`JobStore.claim`."""

    id: int
    lease_token: str
    config: dict
    result_path: str
    attempts: int
    reclaimed: bool
    started_at: dt.datetime  # the job's first start (its run time limit counts from here)


#: ``store_meta`` key of the database's random identity (migration 0004).
STORE_ID_KEY = "store_id"


def result_path_for(job_id: int, store_id: str) -> str:
    """Path of a job's HDF5 file, relative to the results directory (shared by server and workers); the
    store's id in the name keeps the files of another database on the same directory apart."""
    return f"job-{job_id:08d}-{store_id[:8]}.h5"


class JobStore:
    """All reads and writes of jobs, sweeps and workers, on one SQLAlchemy engine."""

    def __init__(self, engine: Engine):
        self.engine = engine
        self._reader = readonly(engine)
        self._store_id: str | None = None
        self._opened_file = self._sqlite_file_identity()

    def _sqlite_file_identity(self) -> tuple[int, int] | None:
        """(device, inode) of the SQLite database file; (-1, -1) when it is missing; None for other stores."""
        path = self.engine.url.database if self.engine.dialect.name == "sqlite" else None
        if not path or path == ":memory:":
            return None
        try:
            stat = os.stat(path)
        except FileNotFoundError:
            return (-1, -1)
        return stat.st_dev, stat.st_ino

    def check_database_file(self) -> None:
        """Raise StoreReplaced when the SQLite file is no longer the one this store opened."""
        if self._opened_file is None:
            return
        if self._opened_file == (-1, -1):  # not created yet when this store was made
            self._opened_file = self._sqlite_file_identity()
        elif self._sqlite_file_identity() != self._opened_file:
            raise StoreReplaced(
                "the SQLite database file was deleted or replaced while this process had it open; "
                "restart the server and its workers"
            )

    def check_writable(self) -> None:
        """Raise unless a write transaction commits on the database file this store opened."""
        self.check_database_file()
        with self.engine.begin() as conn:
            conn.execute(update(StoreMeta).where(StoreMeta.key == STORE_ID_KEY).values(value=StoreMeta.value))

    @property
    def store_id(self) -> str:
        """The database's random identity (``store_meta``), read once."""
        if self._store_id is None:
            with self._reader.connect() as conn:
                self._store_id = conn.execute(
                    select(StoreMeta.value).where(StoreMeta.key == STORE_ID_KEY)
                ).scalar_one_or_none()
            if self._store_id is None:
                raise RuntimeError("the job database has no store id: run `ersim db upgrade`")
        return self._store_id

    # -- submission and reads (API side) ---------------------------------------------------------

    def submit(
        self,
        config: SimulationConfig,
        *,
        priority: int = 0,
        name: str | None = None,
        idempotency_key: str | None = None,
        max_attempts: int = 3,
    ) -> tuple[Job, bool]:
        """Queue a job; returns ``(job, created)``. An existing ``idempotency_key`` with the same config and
        options returns that job with ``created = False``; with another config, priority, name or
        max_attempts raises IdempotencyConflict."""
        self.check_database_file()
        config_hash = config.config_hash()
        if idempotency_key is not None:
            existing = self._by_idempotency_key(idempotency_key)
            if existing is not None:
                return self._check_idempotent(existing, config_hash, priority, name, max_attempts), False
        job = Job(
            name=name,
            priority=priority,
            max_attempts=max_attempts,
            config=config.model_dump(mode="json"),
            config_hash=config_hash,
            idempotency_key=idempotency_key,
        )
        store_id = self.store_id
        try:
            with Session(self.engine, expire_on_commit=False) as session, session.begin():
                session.add(job)
                session.flush()
                job.result_path = result_path_for(job.id, store_id)
                notify_jobs_available(session.connection())
        except IntegrityError:
            if idempotency_key is None:
                raise
            existing = self._by_idempotency_key(idempotency_key)  # lost a race with the same key
            if existing is None:
                raise
            return self._check_idempotent(existing, config_hash, priority, name, max_attempts), False
        return job, True

    @staticmethod
    def _check_idempotent(job: Job, config_hash: str, priority: int, name: str | None, max_attempts: int) -> Job:
        """The job of a repeated Idempotency-Key, when the request is the same; else IdempotencyConflict."""
        if job.config_hash != config_hash:
            raise IdempotencyConflict(f"Idempotency-Key already used for job {job.id} with a different config")
        for option, stored, given in (
            ("priority", job.priority, priority),
            ("name", job.name, name),
            ("max_attempts", job.max_attempts, max_attempts),
        ):
            if stored != given:
                raise IdempotencyConflict(
                    f"Idempotency-Key already used for job {job.id} with a different {option} ({stored!r}, not {given!r})"
                )
        return job

    def _by_idempotency_key(self, key: str) -> Job | None:
        with Session(self._reader, expire_on_commit=False) as session:
            return session.scalars(select(Job).where(Job.idempotency_key == key)).one_or_none()

    def get(self, job_id: int) -> Job:
        """The job with this id (raises JobNotFound)."""
        with Session(self._reader, expire_on_commit=False) as session:
            job = session.get(Job, job_id)
        if job is None:
            raise JobNotFound(f"job {job_id} does not exist")
        return job

    def list(self, statuses: list[str] | None = None, limit: int = 50, before_id: int | None = None) -> list[Job]:
        """Jobs newest first, optionally filtered by status; ``before_id`` is the pagination cursor."""
        query = select(Job).order_by(Job.id.desc()).limit(limit)
        if statuses:
            query = query.where(Job.status.in_(statuses))
        if before_id is not None:
            query = query.where(Job.id < before_id)
        with Session(self._reader, expire_on_commit=False) as session:
            return list(session.scalars(query))

    def request_cancel(self, job_id: int) -> Job:
        """Cancel a queued job now, or flag a running one for its worker's next checkpoint."""
        self.check_database_file()
        now = database_now(self.engine)
        with self.engine.begin() as conn:  # the row lock (PostgreSQL) keeps a concurrent claim out
            status = conn.execute(select(Job.status).where(Job.id == job_id).with_for_update()).scalar_one_or_none()
            if status is None:
                raise JobNotFound(f"job {job_id} does not exist")
            if status == QUEUED:
                conn.execute(
                    update(Job)
                    .where(Job.id == job_id)
                    .values(status=JobStatus.cancelled.value, finished_at=now, cancel_requested=True)
                )
            elif status == RUNNING:
                conn.execute(update(Job).where(Job.id == job_id).values(cancel_requested=True))
            else:
                raise InvalidTransition(f"job {job_id} is already {status} and cannot be cancelled")
        return self.get(job_id)

    # -- sweeps ----------------------------------------------------------------------------------

    def create_sweep(
        self,
        base_config: dict,
        cases: list[SimulationConfig],
        *,
        name: str | None = None,
        priority: int = 0,
        max_attempts: int = 3,
    ) -> Sweep:
        """Store a sweep and queue one job per case config, all in one transaction."""
        self.check_database_file()
        store_id = self.store_id
        with Session(self.engine, expire_on_commit=False) as session, session.begin():
            sweep = Sweep(name=name, base_config=base_config)
            session.add(sweep)
            session.flush()
            jobs = [
                Job(
                    name=f"{name or 'sweep'}-{sweep.id}-{index}",
                    priority=priority,
                    max_attempts=max_attempts,
                    config=case_config.model_dump(mode="json"),
                    config_hash=case_config.config_hash(),
                    sweep_id=sweep.id,
                )
                for index, case_config in enumerate(cases)
            ]
            session.add_all(jobs)
            session.flush()
            for job in jobs:
                job.result_path = result_path_for(job.id, store_id)
            notify_jobs_available(session.connection())
        return self.get_sweep(sweep.id)

    def get_sweep(self, sweep_id: int) -> Sweep:
        """The sweep with its jobs loaded (raises JobNotFound)."""
        with Session(self._reader, expire_on_commit=False) as session:
            sweep = session.scalars(
                select(Sweep).where(Sweep.id == sweep_id).options(selectinload(Sweep.jobs))
            ).one_or_none()
        if sweep is None:
            raise JobNotFound(f"sweep {sweep_id} does not exist")
        return sweep

    # -- worker side -----------------------------------------------------------------------------

    def claim(self, worker_id: str, lease_seconds: float) -> ClaimedJob | None:
        """Atomically take the next runnable job (see module docstring), or None when there is none."""
        self.check_database_file()
        now = database_now(self.engine)
        expires = database_now(self.engine, lease_seconds)
        expired = (Job.status == RUNNING) & (Job.lease_expires_at < now)
        no_lease = dict(lease_token=None, lease_expires_at=None)

        def unlocked(condition):  # expired leases no other claimer is settling right now
            return Job.id.in_(lock_claim_candidate(select(Job.id).where(condition), self.engine))

        with self.engine.begin() as conn:
            conn.execute(
                update(Job)
                .where(unlocked(expired & Job.cancel_requested))
                .values(status=JobStatus.cancelled.value, finished_at=now, lost_leases=Job.lost_leases + 1, **no_lease)
            )
            conn.execute(
                update(Job)
                .where(unlocked(expired & (Job.attempts >= Job.max_attempts)))
                .values(
                    status=JobStatus.failed.value,
                    finished_at=now,
                    lost_leases=Job.lost_leases + 1,
                    error="lease lost (worker died or stalled) on the last allowed attempt",
                    **no_lease,
                )
            )
            candidate = lock_claim_candidate(
                select(Job.id).where(or_(Job.status == QUEUED, expired)).order_by(Job.priority.desc(), Job.id).limit(1),
                self.engine,
            ).scalar_subquery()
            token = secrets.token_hex(16)
            row = conn.execute(
                update(Job)
                .where(Job.id == candidate)
                .values(
                    status=RUNNING,
                    lease_owner=worker_id,
                    lease_token=token,
                    lease_expires_at=expires,
                    heartbeat_at=now,
                    attempts=Job.attempts + 1,
                    lost_leases=Job.lost_leases + case((Job.status == RUNNING, 1), else_=0),
                    started_at=func.coalesce(Job.started_at, now),
                )
                .returning(Job.id, Job.config, Job.result_path, Job.attempts, Job.lost_leases, Job.started_at)
            ).one_or_none()
        if row is None:
            return None
        return ClaimedJob(
            id=row.id,
            lease_token=token,
            config=row.config,
            result_path=row.result_path,
            attempts=row.attempts,
            reclaimed=row.lost_leases > 0,
            started_at=row.started_at,
        )

    def _fenced(self, job_id: int, token: str):
        return update(Job).where(Job.id == job_id, Job.lease_token == token, Job.status == RUNNING)

    def heartbeat(
        self,
        job_id: int,
        token: str,
        lease_seconds: float,
        *,
        step: int | None = None,
        time: float | None = None,
        fraction: float | None = None,
    ) -> LeaseState:
        """Renew the lease (and record progress when given); tells the worker whether to go on."""
        values: dict = dict(
            heartbeat_at=database_now(self.engine), lease_expires_at=database_now(self.engine, lease_seconds)
        )
        if step is not None:
            values.update(progress_step=step, progress_time=time, progress_fraction=fraction)
        with self.engine.begin() as conn:
            row = conn.execute(
                self._fenced(job_id, token).values(**values).returning(Job.cancel_requested)
            ).one_or_none()
        if row is None:
            return LeaseState.lost
        return LeaseState.cancel_requested if row.cancel_requested else LeaseState.held

    def _finish(self, job_id: int, token: str, requeues: bool = False, **values) -> bool:
        """End the lease with ``values``; ``lease_owner`` stays as the record of the last worker.
        ``requeues``: the job may go back to the queue, so idle workers are woken."""
        with self.engine.begin() as conn:
            result = conn.execute(self._fenced(job_id, token).values(lease_token=None, lease_expires_at=None, **values))
            if requeues and result.rowcount == 1:
                notify_jobs_available(conn)
        return result.rowcount == 1

    def complete(self, job_id: int, token: str) -> bool:
        """Mark the job completed; False when the lease was lost (another worker owns it now)."""
        return self._finish(
            job_id,
            token,
            status=JobStatus.completed.value,
            finished_at=database_now(self.engine),
            progress_fraction=1.0,
            error=None,
        )

    def mark_cancelled(self, job_id: int, token: str) -> bool:
        """Record that the worker stopped the job at a checkpoint after a cancel request."""
        return self._finish(job_id, token, status=JobStatus.cancelled.value, finished_at=database_now(self.engine))

    def fail(self, job_id: int, token: str, error: str, *, retryable: bool = True) -> bool:
        """Record a failed attempt: back to the queue while attempts remain and ``retryable``, else failed."""
        exhausted = (Job.attempts >= Job.max_attempts) if retryable else true()
        return self._finish(
            job_id,
            token,
            requeues=retryable,
            failures=Job.failures + 1,
            error=error[:4000],
            status=case((exhausted, JobStatus.failed.value), else_=QUEUED),
            finished_at=case((exhausted, database_now(self.engine)), else_=None),
        )

    def release(self, job_id: int, token: str) -> bool:
        """Give the job back to the queue (graceful worker stop); the claim does not use up an attempt."""
        return self._finish(job_id, token, requeues=True, status=QUEUED, attempts=Job.attempts - 1)

    # -- workers ---------------------------------------------------------------------------------

    def register_worker(
        self,
        worker_id: str,
        hostname: str,
        pid: int,
        results_dir: str | None = None,
        forget_after_seconds: float = 3600.0,
    ) -> None:
        """Record a starting worker; rows of workers silent for ``forget_after_seconds`` are dropped."""
        now = database_now(self.engine)
        with self.engine.begin() as conn:
            conn.execute(
                delete(WorkerRecord).where(WorkerRecord.heartbeat_at < database_now(self.engine, -forget_after_seconds))
            )
            conn.execute(delete(WorkerRecord).where(WorkerRecord.id == worker_id))
            conn.execute(
                insert(WorkerRecord).values(
                    id=worker_id, hostname=hostname, pid=pid, results_dir=results_dir, started_at=now, heartbeat_at=now
                )
            )

    def worker_heartbeat(self, worker_id: str, current_job_id: int | None) -> None:
        """Record that the worker is alive and which job it runs (None: idle)."""
        with self.engine.begin() as conn:
            conn.execute(
                update(WorkerRecord)
                .where(WorkerRecord.id == worker_id)
                .values(heartbeat_at=database_now(self.engine), current_job_id=current_job_id)
            )

    def unregister_worker(self, worker_id: str) -> None:
        with self.engine.begin() as conn:
            conn.execute(delete(WorkerRecord).where(WorkerRecord.id == worker_id))

    def alive_workers(self, within_seconds: float) -> list[WorkerRecord]:
        """Workers whose last heartbeat is more recent than ``within_seconds``."""
        since = database_now(self.engine, -within_seconds)
        with Session(self._reader, expire_on_commit=False) as session:
            return list(
                session.scalars(
                    select(WorkerRecord)
                    .where(WorkerRecord.heartbeat_at >= since)
                    .order_by(WorkerRecord.hostname, WorkerRecord.started_at)
                )
            )

    def ping(self) -> None:
        """Raise if the database cannot be read."""
        with self._reader.connect() as conn:
            conn.execute(select(func.count()).select_from(Job)).scalar_one()


def resolve_result_path(results_dir: Path, result_path: str) -> Path:
    """Absolute path of a job's result file in ``results_dir`` (``<data dir>/results`` or a shared mount)."""
    return (Path(results_dir) / result_path).resolve()


__all__ = [
    "TERMINAL_STATUSES",
    "ClaimedJob",
    "IdempotencyConflict",
    "InvalidTransition",
    "JobNotFound",
    "JobStore",
    "LeaseState",
    "StoreReplaced",
    "resolve_result_path",
    "result_path_for",
]
