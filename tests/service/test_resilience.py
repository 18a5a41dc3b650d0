"""Failure handling of the running service: many workers, kill -9 of a worker, server restart."""

from __future__ import annotations

import os
import signal
import sqlite3
import threading
from collections import Counter

import numpy as np
import pytest

from ersim import io
from tests.support.service import ServerProcess, assert_same_as_uninterrupted, run_log, wait_for

pytestmark = pytest.mark.slow  # real ersim serve processes, killed and restarted

SMALL = {"n_particles": 4, "duration": 1.0, "output_interval": 0.05}
MEDIUM = {"n_particles": 5, "duration": 6.0, "output_interval": 0.05}  # 120 outputs, 24 checkpoints


def rows(data_dir, query: str) -> list:
    with sqlite3.connect(data_dir / "ersim.db") as conn:
        return conn.execute(query).fetchall()


def test_four_workers_drain_forty_jobs_without_running_any_twice(tmp_path):
    # drain time and GET latency under this load: benchmarks/bench_api.py
    log_path = tmp_path / "runs.log"
    server = ServerProcess(tmp_path / "data", workers=4, ERSIM_TOY_RUN_LOG=str(log_path)).start()
    statuses: list[int] = []
    try:
        with server.client() as http:
            ids = [http.post("/jobs", json={**SMALL, "seed": i}).json()["id"] for i in range(40)]
            done = threading.Event()

            def poll():  # GET /jobs/{id} while the workers drain the queue
                with server.client() as poller:
                    while not done.is_set():
                        statuses.extend(poller.get(f"/jobs/{job_id}").status_code for job_id in ids[::5])

            pollers = [threading.Thread(target=poll) for _ in range(2)]
            for thread in pollers:
                thread.start()
            wait_for(
                lambda: rows(server.data_dir, "SELECT count(*) FROM jobs WHERE status = 'completed'")[0][0] == 40,
                120,
                interval=0.2,
                what="40 completed jobs",
            )
            done.set()
            for thread in pollers:
                thread.join()
    finally:
        server.stop()
    table = rows(
        server.data_dir, "SELECT id, status, attempts, lost_leases, failures, lease_owner, result_path FROM jobs"
    )
    assert [(r[1], r[2], r[3], r[4]) for r in table] == [("completed", 1, 0, 0)] * 40
    owners = Counter(r[5] for r in table)
    assert len(owners) >= 2, owners  # the work really was shared
    runs = run_log(log_path)
    assert sorted(name for name, _, _ in runs) == sorted(os.path.basename(r[6]) for r in table)  # each once
    assert all(k == 0 for _, _, k in runs)
    for _, _, _, _, _, _, result_path in table:
        steps = io.read_observables(server.data_dir / "results" / result_path, names=["eta_T"])["eta_T"]["step"]
        assert len(steps) == 21 and np.all(np.diff(steps) > 0)
    assert statuses and set(statuses) == {200}  # the API answered throughout the drain


def test_killed_worker_job_resumes_elsewhere_with_identical_numbers(tmp_path):
    log_path = tmp_path / "runs.log"
    server = ServerProcess(
        tmp_path / "data", workers=2, ERSIM_TOY_RUN_LOG=str(log_path), ERSIM_TOY_OUTPUT_SECONDS="0.02"
    ).start()
    try:
        with server.client() as http:
            job_id = http.post("/jobs", json={**MEDIUM, "seed": 5}).json()["id"]
            job = wait_for(
                lambda: (j := http.get(f"/jobs/{job_id}").json())["progress"]["fraction"] >= 0.2 and j,
                60,
                what="20% progress",
            )
            victim = int(job["worker"].split(":")[1])
            os.kill(victim, signal.SIGKILL)
            killed_at = job["progress"]["fraction"]
            after_crash = http.get(f"/jobs/{job_id}/observables", params={"names": "eta_T"})
            assert after_crash.status_code == 200  # the killed writer left a readable file
            assert len(after_crash.json()["series"]["eta_T"]["time"]) >= killed_at * 120
            done = wait_for(
                lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] in ("completed", "failed") and j,
                60,
                what="completion after the kill",
            )
            assert done["status"] == "completed", done["error"]
            assert (done["attempts"], done["lost_leases"], done["failures"]) == (2, 1, 0)
            assert int(done["worker"].split(":")[1]) != victim
            server.wait_healthy(30, workers=2)  # the supervisor replaced the killed worker
            assert "exited with -9" in server.log()
    finally:
        server.stop()
    runs = [r for r in run_log(log_path) if r[0] == f"job-{job_id:08d}.h5"]
    assert len(runs) == 2 and runs[0][1] == victim and runs[0][2] == 0
    assert 0 < runs[1][2] <= killed_at * 120 + 5  # resumed from a checkpoint, not from the start
    assert_same_as_uninterrupted(server.data_dir / f"results/job-{job_id:08d}.h5", {**MEDIUM, "seed": 5}, tmp_path)


def test_server_restart_with_jobs_queued_and_running(tmp_path):
    data_dir = tmp_path / "data"
    server = ServerProcess(data_dir, workers=2, ERSIM_TOY_OUTPUT_SECONDS="0.03").start()  # > 3.6 s per job
    with server.client() as http:
        ids = [http.post("/jobs", json={**MEDIUM, "seed": 20 + i}).json()["id"] for i in range(3)]
        wait_for(
            lambda: sum(http.get(f"/jobs/{i}").json()["progress"]["fraction"] > 0 for i in ids) == 2,
            60,
            what="two jobs running",
        )
    assert server.stop(signal.SIGTERM) == 0
    statuses = rows(data_dir, "SELECT status, attempts, lease_token FROM jobs ORDER BY id")
    assert statuses == [("queued", 0, None)] * 3  # running jobs were released at a checkpoint
    assert rows(data_dir, "SELECT count(*) FROM workers") == [(0,)]
    partial = [r[0] for r in rows(data_dir, "SELECT progress_fraction FROM jobs ORDER BY id")]
    assert sum(0 < f < 1 for f in partial) == 2

    restarted = ServerProcess(data_dir, workers=2).start()
    try:
        with restarted.client() as http:
            for job_id in ids:
                job = wait_for(
                    lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] == "completed" and j,
                    90,
                    what=f"job {job_id} completed after restart",
                )
                assert (job["attempts"], job["lost_leases"], job["failures"]) == (1, 0, 0)
    finally:
        restarted.stop()
    for i, job_id in enumerate(ids):
        if 0 < partial[i] < 1:  # the runs interrupted by the restart
            assert_same_as_uninterrupted(
                data_dir / f"results/job-{job_id:08d}.h5", {**MEDIUM, "seed": 20 + i}, tmp_path
            )


def process_gone(pid: int) -> bool:
    """True when ``pid`` has exited (a zombie waiting for its reaper counts as exited)."""
    try:
        with open(f"/proc/{pid}/status") as status:
            return any(line.startswith("State:") and "Z" in line.split()[1] for line in status)
    except FileNotFoundError:
        return True


def test_workers_of_a_hard_killed_server_release_their_jobs(tmp_path):
    data_dir = tmp_path / "data"
    server = ServerProcess(data_dir, workers=1, ERSIM_TOY_OUTPUT_SECONDS="0.02").start()
    with server.client() as http:
        job_id = http.post("/jobs", json={**MEDIUM, "seed": 40}).json()["id"]
        job = wait_for(
            lambda: (j := http.get(f"/jobs/{job_id}").json())["progress"]["fraction"] > 0 and j, 60, what="job running"
        )
    worker_pid = int(job["worker"].split(":")[1])
    server.stop(signal.SIGKILL)
    wait_for(lambda: process_gone(worker_pid), 30, what="orphaned worker exit")
    assert rows(data_dir, "SELECT status, attempts, lost_leases FROM jobs") == [("queued", 0, 0)]
    restarted = ServerProcess(data_dir, workers=1).start()
    try:
        with restarted.client() as http:
            done = wait_for(
                lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] == "completed" and j,
                60,
                what="completed after restart",
            )
        assert (done["attempts"], done["lost_leases"]) == (1, 0)
    finally:
        restarted.stop()
    assert_same_as_uninterrupted(data_dir / f"results/job-{job_id:08d}.h5", {**MEDIUM, "seed": 40}, tmp_path)
