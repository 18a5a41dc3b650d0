"""Workers as on many hosts: real ``ersim worker`` processes on a real PostgreSQL queue, writing into a
results directory shared with the server (here reached through a different path, as a network mount is),
killed with SIGKILL, cut off from the database; plus the worker-side rules on both backends (checkpoint
published only after it is on disk, LISTEN wake-up, --max-jobs)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from ersim.config import SimulationConfig
from server.store import JobStore, make_engine
from server.store.queue import resolve_result_path
from tests.support import pg, toy_runner
from tests.support.service import (
    ServerProcess,
    assert_same_as_uninterrupted,
    result_file,
    run_log,
    service_env,
    wait_for,
)
from worker.loop import Worker
from worker.wakeup import NotifyWaiter

pytestmark = pytest.mark.slow  # real worker processes on a shared queue

TINY = {"n_particles": 3, "duration": 0.2, "output_interval": 0.1}  # 2 outputs, one checkpoint
MEDIUM = {"n_particles": 5, "duration": 4.0, "output_interval": 0.05}  # 80 outputs, 16 checkpoints


def start_worker(url: str, results_dir: Path, log_dir: Path, *extra: str, **env: str) -> subprocess.Popen:
    """``ersim worker --database-url URL --results-dir DIR`` as a separate process (log in ``log_dir``)."""
    log = open(log_dir / f"worker-{time.monotonic_ns()}.log", "ab")
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ersim",
            "worker",
            "--database-url",
            url,
            "--results-dir",
            str(results_dir),
            "--no-migrate",
            *extra,
        ],
        env=service_env(**env),
        stdout=log,
        stderr=subprocess.STDOUT,
        cwd=log_dir,
    )


def logs(directory: Path) -> str:
    return "\n".join(p.read_text(errors="replace")[-3000:] for p in sorted(directory.glob("worker-*.log")))


def test_eight_workers_drain_200_jobs_on_postgresql_without_running_any_twice(pg_url, tmp_path):
    store = JobStore(make_engine(pg_url))
    ids = [store.submit(SimulationConfig(**TINY, seed=s))[0].id for s in range(200)]
    results, run_path = tmp_path / "results", tmp_path / "runs.log"
    results.mkdir()
    started = time.monotonic()
    workers = [
        start_worker(pg_url, results, tmp_path, "--idle-timeout", "3", ERSIM_TOY_RUN_LOG=str(run_path))
        for _ in range(8)
    ]
    try:
        codes = [w.wait(120) for w in workers]  # each exits by itself once idle for 3 s
    finally:
        for w in workers:
            if w.poll() is None:
                w.kill()
    elapsed = time.monotonic() - started
    assert codes == [0] * 8, logs(tmp_path)
    jobs = [store.get(i) for i in ids]
    assert {(j.status, j.attempts, j.lost_leases, j.failures) for j in jobs} == {("completed", 1, 0, 0)}
    runs = run_log(run_path)
    assert sorted(name for name, _, _ in runs) == sorted(j.result_path for j in jobs)  # every job run once
    assert all(k == 0 for _, _, k in runs)
    owners = Counter(j.lease_owner for j in jobs)
    assert len(owners) >= 4, owners  # the work really was shared
    assert len({pid for _, pid, _ in runs}) == len(owners)
    assert store.alive_workers(3600) == []  # each unregistered on exit
    print(
        f"\n200 tiny jobs, 8 worker processes on PostgreSQL: {elapsed:.1f} s incl. start-up and 3 s idle exit; "
        f"jobs per worker {sorted(owners.values())}"
    )
    store.engine.dispose()


def test_workers_on_shared_storage_listed_killed_and_resumed(pg_url, tmp_path):
    """Server and workers see one results directory under different paths; kill -9 of the worker running a
    job: another worker resumes it from its last checkpoint, and the server serves the file throughout."""
    data_dir = tmp_path / "server-data"
    (data_dir / "results").mkdir(parents=True)
    mount = tmp_path / "mnt"
    mount.mkdir()
    (mount / "ersim-results").symlink_to(data_dir / "results")  # the workers' view of the shared storage
    run_path = tmp_path / "runs.log"
    server = ServerProcess(data_dir, workers=0, ERSIM_DATABASE_URL=pg_url).start()
    env = {"ERSIM_TOY_RUN_LOG": str(run_path), "ERSIM_TOY_OUTPUT_SECONDS": "0.02"}
    workers = [start_worker(pg_url, mount / "ersim-results", tmp_path, **env) for _ in range(2)]
    try:
        with server.client() as http:
            wait_for(lambda: len(http.get("/workers").json()["workers"]) == 2, 60, what="2 workers listed")
            config = {**MEDIUM, "seed": 7}
            job_id = http.post("/jobs", json=config).json()["id"]
            job = wait_for(
                lambda: (j := http.get(f"/jobs/{job_id}").json())["progress"]["fraction"] >= 0.25 and j,
                60,
                what="25% progress",
            )
            listed = {w["id"]: w for w in http.get("/workers").json()["workers"]}
            holder = listed[job["worker"]]
            assert holder["current_job"] == job_id and holder["host"] == job["worker"].split(":")[0]
            assert holder["results_dir"] == str((mount / "ersim-results").resolve())
            victim = holder["pid"]
            os.kill(victim, signal.SIGKILL)
            killed_at = job["progress"]["fraction"]
            partial = http.get(f"/jobs/{job_id}/observables", params={"names": "eta_T"})
            assert partial.status_code == 200  # served from the shared storage, as the killed writer left it
            assert len(partial.json()["series"]["eta_T"]["time"]) >= killed_at * 80
            done = wait_for(
                lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] != "running" and j,
                60,
                what="completion after the kill",
            )
            assert done["status"] == "completed", done["error"]
            assert (done["attempts"], done["lost_leases"], done["failures"]) == (2, 1, 0)
            assert int(done["worker"].split(":")[1]) != victim
            assert [w["pid"] for w in http.get("/workers").json()["workers"]] != [victim]
            assert http.get(f"/jobs/{job_id}/result.h5").status_code == 200
    finally:
        for w in workers:
            w.send_signal(signal.SIGTERM)
        for w in workers:
            w.wait(30)
        server.stop()
    path = result_file(data_dir / "results", job_id)
    runs = [r for r in run_log(run_path) if r[0] == path.name]
    assert len(runs) == 2 and runs[0][1] == victim and runs[0][2] == 0
    assert 0 < runs[1][2] <= killed_at * 80 + 5  # resumed from a checkpoint, not from the start
    assert_same_as_uninterrupted(path, config, tmp_path)


def test_worker_rides_out_a_database_outage_without_losing_or_repeating_its_job(pg_url, tmp_path):
    """The database refuses connections and drops the worker's for 2.5 s, from 60 % of the job to past its
    end: heartbeats and the completion retry, the job completes once, and the worker goes on to the next."""
    store = JobStore(make_engine(pg_url))
    configs = [{**MEDIUM, "seed": 11}, {**TINY, "seed": 12}]
    first, second = (store.submit(SimulationConfig(**c))[0].id for c in configs)
    database = pg_url.rsplit("/", 1)[1]
    results, run_path = tmp_path / "results", tmp_path / "runs.log"
    results.mkdir()
    worker = start_worker(
        pg_url,
        results,
        tmp_path,
        "--idle-timeout",
        "2",
        ERSIM_TOY_RUN_LOG=str(run_path),
        ERSIM_TOY_OUTPUT_SECONDS="0.05",
    )
    try:
        wait_for(lambda: store.get(first).progress_fraction >= 0.6, 60, interval=0.05, what="60% progress")
        store.engine.dispose()
        pg.admin_execute(f'ALTER DATABASE "{database}" ALLOW_CONNECTIONS false')
        try:
            dropped = pg.admin_execute(
                "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = %s", database
            )
            assert len(dropped) >= 1
            time.sleep(2.5)
        finally:
            pg.admin_execute(f'ALTER DATABASE "{database}" ALLOW_CONNECTIONS true')
        assert worker.wait(60) == 0, logs(tmp_path)
    finally:
        if worker.poll() is None:
            worker.kill()
    log_text = logs(tmp_path)
    assert "not recorded" in log_text and "heartbeat of job 1 failed" in log_text, log_text  # the outage was felt
    for job_id, config in zip((first, second), configs):
        job = store.get(job_id)
        assert (job.status, job.attempts, job.lost_leases, job.failures) == ("completed", 1, 0, 0), job.error
        assert_same_as_uninterrupted(results / job.result_path, config, tmp_path)
    assert [(name, k) for name, _, k in run_log(run_path)] == [
        (store.get(first).result_path, 0),
        (store.get(second).result_path, 0),
    ]
    store.engine.dispose()


def test_worker_exits_after_max_jobs(pg_url, tmp_path):
    store = JobStore(make_engine(pg_url))
    ids = [store.submit(SimulationConfig(**TINY, seed=s))[0].id for s in range(3)]
    worker = start_worker(pg_url, tmp_path, tmp_path, "--max-jobs", "2")
    assert worker.wait(60) == 0, logs(tmp_path)
    assert [store.get(i).status for i in ids] == ["completed", "completed", "queued"]
    store.engine.dispose()


def test_idle_worker_on_listen_wakes_at_once_for_a_new_job(pg_url, tmp_path):
    store = JobStore(make_engine(pg_url))
    waiter = NotifyWaiter(pg_url, fallback_seconds=30.0)  # polling alone would claim only after 30 s
    worker = Worker(
        store, tmp_path, runner=toy_runner.run_toy, lease_seconds=60.0, heartbeat_seconds=0.5, waiter=waiter
    )
    thread = threading.Thread(target=worker.run_forever, kwargs={"idle_timeout": 20.0})
    thread.start()
    try:
        wait_for(
            lambda: (
                pg.admin_execute(
                    "SELECT count(*) FROM pg_stat_activity WHERE application_name = "
                    "'ersim-worker-listen' AND query LIKE 'LISTEN%%'"
                )[0][0]
                == 1
            ),
            10,
            what="worker listening",
        )
        time.sleep(0.3)
        job, _ = store.submit(SimulationConfig(**TINY, seed=1))
        submitted = time.monotonic()
        wait_for(lambda: store.get(job.id).status == "completed", 5, interval=0.02, what="job completed")
        latency = time.monotonic() - submitted
    finally:
        worker.stop_event.set()
        thread.join(10)
    assert latency < 2.0
    print(f"\nsubmit -> completed on a LISTENing idle worker: {latency * 1e3:.0f} ms")
    store.engine.dispose()


CHECK_FILE = """
import json, sys, h5py
from ersim.io.h5md import load_checkpoint

with h5py.File(sys.argv[1], "r", swmr=True) as f:
    step = load_checkpoint(f)[0]
    n = int((f["observables/eta_T/step"][:] >= 0).sum())
print(json.dumps([step, n]))
"""


def test_checkpoint_position_is_published_only_after_it_is_on_disk(store, tmp_path):
    """At the moment a checkpoint's step reaches the database, another process already reads that
    checkpoint (and the outputs up to it) from the file."""
    job, _ = store.submit(SimulationConfig(n_particles=4, duration=1.5, output_interval=0.1))
    seen: list[tuple[int, list[int]]] = []
    publish = store.heartbeat

    def checked_heartbeat(job_id, token, lease_seconds, *, step=None, **progress):
        if step is not None and len(seen) < 2:
            path = resolve_result_path(tmp_path, job.result_path)
            reader = subprocess.run(
                [sys.executable, "-c", CHECK_FILE, str(path)],
                capture_output=True,
                text=True,
                env=service_env(),
                timeout=60,
                check=False,
            )
            seen.append((step, json.loads(reader.stdout) if reader.returncode == 0 else reader.stderr))
        return publish(job_id, token, lease_seconds, step=step, **progress)

    store.heartbeat = checked_heartbeat
    assert Worker(store, tmp_path, runner=toy_runner.run_toy, lease_seconds=30, heartbeat_seconds=10).run_once()
    # checkpoints every 5 outputs of 4 substeps: steps 20 and 40, with outputs 0..5 and 0..10 on disk
    assert seen == [(20, [20, 6]), (40, [40, 11])]
    assert store.get(job.id).status == "completed"
