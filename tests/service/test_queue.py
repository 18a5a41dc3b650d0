"""Contract of the job queue, run on both backends (a real SQLite file and a real PostgreSQL database, see
the ``backend`` fixture): atomic claim, fencing, leases, attempts, cancel, priorities, idempotency,
migrations from empty and from the previous revision, and what each backend does differently."""

from __future__ import annotations

import json
import multiprocessing
import threading
import time

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, select, text, update

from ersim.config import SimulationConfig
from server.store import (
    IdempotencyConflict,
    InvalidTransition,
    Job,
    JobNotFound,
    JobStore,
    LeaseState,
    make_engine,
)
from server.store.db import readonly
from server.store.migrate import current_revision, downgrade, upgrade
from server.store.models import Base
from tests.support.service import expire_leases

CONFIG = SimulationConfig(n_particles=4, duration=1.0, output_interval=0.1)


def submit_many(store: JobStore, count: int, **kwargs) -> list[int]:
    return [store.submit(CONFIG.model_copy(update={"seed": i}), **kwargs)[0].id for i in range(count)]


def _claimer(url: str, worker_id: str, out_path: str, start_line) -> None:
    store = JobStore(make_engine(url))
    store.ping()
    claimed = []
    start_line.wait()
    while (job := store.claim(worker_id, lease_seconds=60)) is not None:
        claimed.append([job.id, job.lease_token])
        time.sleep(0.005)  # the "run": without it one process re-takes the lock while the others back off
        assert store.complete(job.id, job.lease_token)
    with open(out_path, "w") as handle:
        json.dump(claimed, handle)


@pytest.mark.slow  # 4 claiming processes
def test_claim_is_atomic_across_processes(store, db_url, tmp_path):
    ids = submit_many(store, 160)
    ctx = multiprocessing.get_context("spawn")
    start_line = ctx.Barrier(5)  # the race starts when all 4 processes have imported and connected
    outs = [tmp_path / f"claims-{i}.json" for i in range(4)]
    procs = [ctx.Process(target=_claimer, args=(db_url, f"w{i}", str(out), start_line)) for i, out in enumerate(outs)]
    for proc in procs:
        proc.start()
    start_line.wait(60)
    started = time.monotonic()
    for proc in procs:
        proc.join(60)
        assert proc.exitcode == 0
    elapsed = time.monotonic() - started
    claims = [json.loads(out.read_text()) for out in outs]
    claimed_ids = [job_id for per_worker in claims for job_id, _ in per_worker]
    assert sorted(claimed_ids) == ids  # every job exactly once: no duplicate, none lost
    assert sum(1 for per_worker in claims if per_worker) >= 2  # the claimers really competed
    print(f"\n160 jobs claimed by 4 racing processes in {elapsed:.2f} s, per process {[len(c) for c in claims]}")
    with store.engine.connect() as conn:
        rows = conn.execute(select(Job.status, Job.attempts)).all()
    assert {tuple(r) for r in rows} == {("completed", 1)}


def test_claim_order_follows_priority_then_age(store):
    low_old, high_old, low_new, high_new = (
        store.submit(CONFIG.model_copy(update={"seed": i}), priority=p)[0].id for i, p in enumerate((0, 5, 0, 5))
    )
    order = [store.claim("w", 60).id for _ in range(4)]
    assert order == [high_old, high_new, low_old, low_new]
    assert store.claim("w", 60) is None


def test_writes_are_fenced_by_the_lease_token(store):
    (job_id,) = submit_many(store, 1)
    first = store.claim("w1", 60)
    assert store.heartbeat(job_id, first.lease_token, 60, step=4, time=0.1, fraction=0.1) == LeaseState.held
    assert store.heartbeat(job_id, "not-the-token", 60) == LeaseState.lost
    assert not store.complete(job_id, "not-the-token")
    expire_leases(store)
    second = store.claim("w2", 60)
    assert second.id == job_id and second.reclaimed and second.lease_token != first.lease_token
    # the old holder is fenced off from every write
    assert store.heartbeat(job_id, first.lease_token, 60) == LeaseState.lost
    assert not store.complete(job_id, first.lease_token)
    assert not store.fail(job_id, first.lease_token, "late error")
    assert not store.release(job_id, first.lease_token)
    job = store.get(job_id)
    assert (job.status, job.lease_owner, job.attempts, job.lost_leases, job.failures) == ("running", "w2", 2, 1, 0)
    assert job.progress_step == 4 and job.progress_fraction == pytest.approx(0.1)
    assert store.complete(job_id, second.lease_token)
    job = store.get(job_id)
    assert (job.status, job.lease_token, job.progress_fraction) == ("completed", None, 1.0)


def test_live_lease_is_not_reclaimed_and_heartbeat_extends_it(store):
    (job_id,) = submit_many(store, 1)
    held = store.claim("w1", lease_seconds=1.0)
    for _ in range(5):  # 1.5 s in all, longer than the lease, kept alive by heartbeats
        time.sleep(0.3)
        assert store.heartbeat(job_id, held.lease_token, 1.0) == LeaseState.held
        assert store.claim("w2", 60) is None
    time.sleep(1.2)  # heartbeats stop: the lease runs out and any worker takes the job over
    taken = store.claim("w2", 60)
    assert taken is not None and taken.id == job_id and taken.attempts == 2


def test_lost_leases_use_up_attempts_then_fail(store):
    (job_id,) = submit_many(store, 1, max_attempts=2)
    for _ in range(2):
        assert store.claim("w", 60).id == job_id
        expire_leases(store)
    assert store.claim("w", 60) is None
    job = store.get(job_id)
    assert (job.status, job.attempts, job.lost_leases, job.failures) == ("failed", 2, 2, 0)
    assert "lease lost" in job.error and job.finished_at is not None


def test_failures_are_retried_until_attempts_run_out(store):
    (job_id,) = submit_many(store, 1, max_attempts=2)
    first = store.claim("w", 60)
    assert store.fail(job_id, first.lease_token, "RuntimeError: transient")
    assert (store.get(job_id).status, store.get(job_id).failures) == ("queued", 1)
    second = store.claim("w", 60)
    assert store.fail(job_id, second.lease_token, "RuntimeError: again")
    job = store.get(job_id)
    assert (job.status, job.attempts, job.failures, job.lost_leases) == ("failed", 2, 2, 0)
    assert job.error == "RuntimeError: again"


def test_permanent_failure_is_not_retried(store):
    (job_id,) = submit_many(store, 1, max_attempts=5)
    claimed = store.claim("w", 60)
    assert store.fail(job_id, claimed.lease_token, "EngineUnavailable: missing", retryable=False)
    assert (store.get(job_id).status, store.get(job_id).attempts) == ("failed", 1)


def test_release_returns_the_job_without_using_an_attempt(store):
    (job_id,) = submit_many(store, 1, max_attempts=1)
    for _ in range(3):
        claimed = store.claim("w", 60)
        assert claimed.attempts == 1
        assert store.release(job_id, claimed.lease_token)
    assert (store.get(job_id).status, store.get(job_id).attempts) == ("queued", 0)


def test_cancel_queued_running_and_finished(store):
    queued_id, running_id = submit_many(store, 2)
    job = store.request_cancel(queued_id)
    assert job.status == "cancelled" and job.finished_at is not None
    running = store.claim("w", 60)
    assert running.id == running_id  # the cancelled job is never claimed
    assert store.request_cancel(running_id).status == "running"
    assert store.heartbeat(running_id, running.lease_token, 60) == LeaseState.cancel_requested
    assert store.mark_cancelled(running_id, running.lease_token)
    assert store.get(running_id).status == "cancelled"
    with pytest.raises(InvalidTransition, match="already cancelled"):
        store.request_cancel(running_id)
    with pytest.raises(JobNotFound):
        store.request_cancel(999)


def test_cancel_racing_a_claim_flags_the_running_job(store):
    """A cancel that reads the job while a claim of it is uncommitted must not mark the claimed job cancelled."""
    (job_id,) = submit_many(store, 1)
    answers = []
    with store.engine.connect() as claimer:  # a claim of this job, not yet committed
        claimer.execute(update(Job).where(Job.id == job_id).values(status="running", lease_token="t"))
        canceller = threading.Thread(target=lambda: answers.append(store.request_cancel(job_id)))
        canceller.start()
        time.sleep(0.3)
        assert answers == []  # the cancel waits for the claim's transaction
        claimer.commit()
    canceller.join(10)
    assert (answers[0].status, answers[0].cancel_requested) == ("running", True)
    assert store.heartbeat(job_id, "t", 60) == LeaseState.cancel_requested


def test_cancel_of_a_job_whose_worker_died_settles_at_reclaim(store):
    (job_id,) = submit_many(store, 1)
    store.claim("w", 60)
    store.request_cancel(job_id)
    expire_leases(store)
    assert store.claim("w2", 60) is None
    job = store.get(job_id)
    assert (job.status, job.lost_leases) == ("cancelled", 1)


def test_idempotency_key_returns_the_existing_job(store):
    job, created = store.submit(CONFIG, idempotency_key="abc")
    again, created_again = store.submit(CONFIG, idempotency_key="abc")
    assert created and not created_again and again.id == job.id
    with pytest.raises(IdempotencyConflict, match=f"job {job.id}"):
        store.submit(CONFIG.model_copy(update={"seed": 9}), idempotency_key="abc")
    assert len(store.list()) == 1


def test_idempotent_submissions_race_to_one_job(store):
    results = []
    threads = [
        threading.Thread(target=lambda: results.append(store.submit(CONFIG, idempotency_key="k"))) for _ in range(8)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len({job.id for job, _ in results}) == 1
    assert sum(created for _, created in results) == 1


def test_list_filters_and_paginates(store):
    ids = submit_many(store, 7)
    store.request_cancel(ids[0])
    pages, cursor = [], None
    while True:
        page = store.list(limit=3, before_id=cursor)
        if not page:
            break
        pages.append([job.id for job in page])
        cursor = page[-1].id
    assert pages == [ids[6:3:-1], ids[3:0:-1], ids[0:1]]
    assert [job.id for job in store.list(["cancelled"])] == [ids[0]]


def test_readers_are_not_blocked_by_a_writer(store, backend):
    (job_id,) = submit_many(store, 1)
    with store.engine.connect() as writer:
        writer.execute(update(Job).where(Job.id == job_id).values(priority=7))  # holds the write lock
        started = time.monotonic()
        with readonly(store.engine).connect() as reader:
            if backend == "sqlite":
                assert reader.execute(text("PRAGMA journal_mode")).scalar() == "wal"
            assert reader.execute(select(Job.priority).where(Job.id == job_id)).scalar() == 0  # snapshot
        assert time.monotonic() - started < 1.0
        writer.commit()
    assert store.get(job_id).priority == 7


HEAD = "0004"


def test_migrations_from_empty_match_the_models_and_downgrade(empty_db_url):
    assert current_revision(empty_db_url) is None
    upgrade(empty_db_url)
    engine = make_engine(empty_db_url)
    assert current_revision(empty_db_url) == HEAD
    with engine.connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []
    downgrade(empty_db_url, "base")
    assert set(inspect(engine).get_table_names()) == {"alembic_version"}
    upgrade(empty_db_url)
    assert {"jobs", "sweeps", "workers"} <= set(inspect(engine).get_table_names())
    engine.dispose()


def test_migration_from_the_previous_revision_keeps_the_jobs(empty_db_url):
    """A store at 0001 (file paths relative to the data directory) upgrades in place to head and back."""
    upgrade(empty_db_url, "0001")
    engine = make_engine(empty_db_url)
    with engine.begin() as conn:
        for job_id in (1, 2):
            conn.execute(
                text(
                    "INSERT INTO jobs (id, status, priority, attempts, max_attempts, failures, lost_leases, "
                    "cancel_requested, progress_fraction, created_at, config, config_hash, result_path) VALUES "
                    f"({job_id}, 'queued', 0, 0, 3, 0, 0, false, 0.0, '2026-12-01 10:00:00', '{{}}', 'h', "
                    f"'results/job-{job_id:08d}.h5')"
                )
            )
    upgrade(empty_db_url)
    assert current_revision(empty_db_url) == HEAD
    with engine.connect() as conn:
        assert conn.execute(text("SELECT result_path FROM jobs ORDER BY id")).scalars().all() == [
            "job-00000001.h5",
            "job-00000002.h5",
        ]
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []
    store = JobStore(engine)
    store.register_worker("h:1:a", "h", 1, results_dir="/shared/results")  # the new column works
    assert store.alive_workers(60)[0].results_dir == "/shared/results"
    claimed = store.claim("h:1:a", 60)
    assert (claimed.id, claimed.result_path) == (1, "job-00000001.h5")
    if engine.dialect.name == "postgresql":  # ids inserted explicitly: move the sequence past them
        with engine.begin() as conn:
            conn.execute(text("SELECT setval('jobs_id_seq', 2)"))
    new_job, _ = store.submit(CONFIG)
    assert new_job.result_path == f"job-{new_job.id:08d}-{store.store_id[:8]}.h5"
    downgrade(empty_db_url, "0001")
    with engine.connect() as conn:
        assert conn.execute(text("SELECT result_path FROM jobs ORDER BY id")).scalars().all() == [
            "results/job-00000001.h5",
            "results/job-00000002.h5",
            f"results/{new_job.result_path}",
        ]
        assert "results_dir" not in {c["name"] for c in inspect(conn).get_columns("workers")}
    engine.dispose()


def test_migration_to_the_store_id_keeps_the_file_names_of_earlier_jobs(empty_db_url, tmp_path):
    """0002 -> 0003 adds store_meta (the results storage id); 0003 -> 0004 gives the store an id that new job
    file names carry, while earlier jobs keep theirs; down again drops both and keeps the jobs."""
    from server.store.storage import bind_results_dir

    upgrade(empty_db_url, "0002")
    engine = make_engine(empty_db_url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO jobs (id, status, priority, attempts, max_attempts, failures, lost_leases, "
                "cancel_requested, progress_fraction, created_at, config, config_hash, result_path) VALUES "
                "(1, 'queued', 0, 0, 3, 0, 0, false, 0.0, '2026-12-01 10:00:00', '{}', 'h', 'job-00000001.h5')"
            )
        )
    if engine.dialect.name == "postgresql":
        with engine.begin() as conn:
            conn.execute(text("SELECT setval('jobs_id_seq', 1)"))
    upgrade(empty_db_url)
    assert current_revision(empty_db_url) == HEAD
    store = JobStore(engine)
    assert len(store.store_id) == 32 and store.get(1).result_path == "job-00000001.h5"
    (new_id,) = submit_many(store, 1)
    assert store.get(new_id).result_path == f"job-{new_id:08d}-{store.store_id[:8]}.h5"
    assert JobStore(make_engine(empty_db_url)).store_id == store.store_id  # one id per database
    storage_id = bind_results_dir(store, tmp_path / "results")
    assert bind_results_dir(store, tmp_path / "results") == storage_id != store.store_id
    downgrade(empty_db_url, "0003")
    with engine.connect() as conn:
        assert conn.execute(text("SELECT key FROM store_meta")).scalars().all() == ["results_storage_id"]
    downgrade(empty_db_url, "0002")
    assert "store_meta" not in inspect(engine).get_table_names() and store.get(new_id).status == "queued"
    engine.dispose()


def test_postgresql_claim_skips_locked_rows_and_sqlite_needs_no_row_lock():
    from types import SimpleNamespace

    from sqlalchemy.dialects import postgresql, sqlite

    from server.store.db import lock_claim_candidate

    candidate = select(Job.id).where(Job.status == "queued").order_by(Job.priority.desc(), Job.id).limit(1)
    pg = lock_claim_candidate(candidate, SimpleNamespace(dialect=SimpleNamespace(name="postgresql")))
    assert str(pg.compile(dialect=postgresql.dialect())).endswith("FOR UPDATE SKIP LOCKED")
    lite = lock_claim_candidate(candidate, SimpleNamespace(dialect=SimpleNamespace(name="sqlite")))
    assert "FOR UPDATE" not in str(lite.compile(dialect=sqlite.dialect()))


def captured_statements(engine, action) -> tuple[object, list[str]]:
    from sqlalchemy import event

    statements: list[str] = []
    listener = lambda conn, cursor, statement, *args: statements.append(" ".join(statement.split()))
    event.listen(engine, "before_cursor_execute", listener)
    try:
        return action(), statements
    finally:
        event.remove(engine, "before_cursor_execute", listener)


def test_claim_is_one_update_returning_with_the_backends_lock(store, backend):
    submit_many(store, 1)
    claimed, statements = captured_statements(store.engine, lambda: store.claim("w", 60))
    assert claimed is not None
    returning = [s for s in statements if "RETURNING" in s]
    assert len(returning) == 1 and returning[0].startswith("UPDATE jobs SET status=")
    if backend == "sqlite":
        assert statements[0] == "BEGIN IMMEDIATE"
        assert "WHERE jobs.id = (SELECT jobs.id FROM jobs WHERE jobs.status = ? OR" in returning[0]
    else:  # one statement: the candidate row is locked, skipping rows other claimers hold
        assert "WHERE jobs.id = (SELECT jobs.id FROM jobs WHERE jobs.status = " in returning[0]
        assert "ORDER BY jobs.priority DESC, jobs.id LIMIT " in returning[0]
        assert returning[0].split("::INTEGER ")[-1].startswith("FOR UPDATE SKIP LOCKED) RETURNING jobs.id")
        assert "lease_expires_at=(timezone(" in returning[0]  # lease times from the server's clock
        assert "statement_timestamp()) + " in returning[0]
        settles = [s for s in statements if s.startswith("UPDATE jobs") and s not in returning]
        assert len(settles) == 2 and all(s.endswith("FOR UPDATE SKIP LOCKED)") for s in settles)


@pytest.fixture
def pg_store(pg_url) -> JobStore:
    store = JobStore(make_engine(pg_url))
    yield store
    store.engine.dispose()


def test_postgresql_claim_does_not_wait_for_a_row_another_claimer_holds(pg_store):
    store = pg_store
    first, second = submit_many(store, 2)
    with store.engine.connect() as other:  # another claimer's open transaction holds the first job's row
        other.execute(select(Job.id).where(Job.id == first).with_for_update())
        started = time.monotonic()
        claimed = store.claim("w", 60)
        assert time.monotonic() - started < 1.0
        assert claimed.id == second
        other.rollback()
    assert store.claim("w", 60).id == first


def test_submissions_notify_listening_workers(pg_store, pg_url):
    import psycopg

    from server.store.db import JOBS_CHANNEL, libpq_conninfo

    store = pg_store
    with psycopg.connect(libpq_conninfo(pg_url), autocommit=True) as listener:
        listener.execute(f"LISTEN {JOBS_CHANNEL}")
        assert list(listener.notifies(timeout=0.2)) == []
        (job_id,) = submit_many(store, 1)
        assert [n.channel for n in listener.notifies(timeout=2.0, stop_after=1)] == [JOBS_CHANNEL]
        claimed = store.claim("w", 60)
        assert list(listener.notifies(timeout=0.2)) == []  # a claim makes nothing claimable
        assert store.release(job_id, claimed.lease_token)
        assert len(list(listener.notifies(timeout=2.0, stop_after=1))) == 1


def test_sqlite_commits_reach_the_disk_before_they_return(tmp_path):
    """synchronous=FULL (2): an accepted job survives a power loss (server/README.md, Durability)."""
    engine = make_engine(f"sqlite:///{tmp_path / 'durable.db'}")
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 2
    engine.dispose()
