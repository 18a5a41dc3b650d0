"""The job store shared by the server and the workers: models, engine setup, queue operations."""

from server.store.db import make_engine
from server.store.models import Base, Job, JobStatus, Sweep, WorkerRecord
from server.store.queue import (
    ClaimedJob,
    IdempotencyConflict,
    InvalidTransition,
    JobNotFound,
    JobStore,
    LeaseState,
    resolve_result_path,
)

__all__ = [
    "Base",
    "ClaimedJob",
    "IdempotencyConflict",
    "InvalidTransition",
    "Job",
    "JobNotFound",
    "JobStatus",
    "JobStore",
    "LeaseState",
    "Sweep",
    "WorkerRecord",
    "make_engine",
    "resolve_result_path",
]
