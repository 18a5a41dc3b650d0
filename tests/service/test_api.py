"""REST end to end against a real ``ersim serve`` (uvicorn, SQLite file, 2 worker processes, HDF5 files)."""

from __future__ import annotations

import sqlite3
import time
from concurrent.futures import ThreadPoolExecutor

import h5py
import numpy as np
import pytest
from service_support import ServerProcess, wait_for

from ersim.analysis import rheology_summary

io = pytest.importorskip("ersim.io")
toy_runner = pytest.importorskip("toy_runner")

SMALL = {"n_particles": 5, "duration": 2.0, "output_interval": 0.1, "seed": 3}
LONG = {"n_particles": 5, "duration": 100.0, "output_interval": 0.1}  # 1000 outputs, ~20 s with the delay


@pytest.fixture(scope="module")
def server(api_server):
    return api_server


@pytest.fixture(scope="module")
def http(server):
    with server.client() as client:
        yield client


def wait_status(http, job_id: int, statuses: set[str], timeout: float = 60.0) -> dict:
    def check():
        job = http.get(f"/jobs/{job_id}").json()
        return job if job["status"] in statuses else None

    return wait_for(check, timeout, what=f"job {job_id} in {statuses}")


def reference_file(tmp_path, config: dict):
    from ersim.config import SimulationConfig

    path = tmp_path / "reference.h5"
    toy_runner.run_toy(SimulationConfig(**config), path)
    return path


def test_submit_run_poll_and_read_every_result(http, tmp_path):
    response = http.post("/jobs", json=SMALL)
    assert response.status_code == 202
    job = response.json()
    assert response.headers["location"] == f"/jobs/{job['id']}" and job["status"] == "queued"
    done = wait_status(http, job["id"], {"completed", "failed"})
    assert done["status"] == "completed", done["error"]
    assert done["attempts"] == 1 and done["progress"]["fraction"] == 1.0
    assert done["started_at"] >= done["created_at"] and done["finished_at"] >= done["started_at"]
    assert done["run_seconds"] > 0
    reference = reference_file(tmp_path, SMALL)

    rheology = http.get(f"/jobs/{job['id']}/rheology").json()
    expected = rheology_summary(reference)
    assert rheology["provisional"] is False
    assert set(rheology["values"]) == {
        "eta_T",
        "eta_H",
        "eta_SP",
        "eta_xF",
        "eta_ER",
        "chi_T",
        "chi_H",
        "chi_ER",
        "chi_SP",
        "chi_xF",
        "energy",
    }
    for name, item in expected["values"].items():
        assert rheology["values"][name]["mean"] == pytest.approx(item["mean"], rel=1e-12)
        assert rheology["values"][name]["ci95"] == pytest.approx(item["ci95"], rel=1e-12)
    assert rheology["window"]["n_samples"] == expected["window"]["n_samples"] > 0

    series = http.get(
        f"/jobs/{job['id']}/observables", params={"names": "eta_T,energy", "start": 0.5, "stop": 1.5, "stride": 2}
    ).json()["series"]
    assert set(series) == {"eta_T", "energy"}
    want = io.read_observables(reference, names=["eta_T", "energy"], start=0.5, stop=1.5, stride=2)
    for name in ("eta_T", "energy"):
        assert series[name]["time"] == pytest.approx(list(want[name]["time"]), abs=1e-12)
        assert series[name]["value"] == pytest.approx(list(want[name]["value"]), rel=1e-14)
    assert series["eta_T"]["time"][0] == pytest.approx(0.5) and len(series["eta_T"]["time"]) == 5

    trajectory = http.get(f"/jobs/{job['id']}/trajectory", params={"start": 1.0, "stride": 3}).json()
    frames = trajectory["frames"]
    want = io.read_trajectory(reference, start=1.0, stride=3)
    assert [f["time"] for f in frames] == pytest.approx(list(want["time"]))
    np.testing.assert_allclose(np.array([f["positions"] for f in frames]), want["positions"], rtol=1e-15)
    np.testing.assert_allclose(np.array([f["box"] for f in frames]), want["box"], rtol=1e-15)
    assert trajectory["subsampled"] is False

    structure = http.get(f"/jobs/{job['id']}/structure", params={"transient": 0.5, "contact_gap": 1.0}).json()
    from ersim.analysis import structure_averages
    from ersim.rheology.microstructure import STRUCTURE_NAMES

    want = structure_averages(reference, transient=0.5, contact_gap=1.0)
    assert structure["provisional"] is False and structure["contact_gap"] == 1.0
    assert structure["window"] == {"start": 0.5, "n_frames": want["frames"]} and want["frames"] == 16
    assert list(structure["values"]) == list(STRUCTURE_NAMES)
    for name in STRUCTURE_NAMES:
        expected = want[name]
        assert structure["values"][name] == (None if np.isnan(expected) else pytest.approx(expected, rel=1e-12))
    assert structure["values"]["largest_cluster"] >= 1.0  # every frame has a largest cluster

    limited = http.get(f"/jobs/{job['id']}/trajectory", params={"max_frames": 5}).json()
    assert limited["subsampled"] and [f["time"] for f in limited["frames"]] == pytest.approx([0, 0.5, 1, 1.5, 2])

    download = http.get(f"/jobs/{job['id']}/result.h5")
    assert download.status_code == 200 and download.headers["content-type"] == "application/x-hdf5"
    path = tmp_path / "downloaded.h5"
    path.write_bytes(download.content)
    with h5py.File(path, "r") as f:
        assert "h5md" in f and "observables/eta_T/value" in f
    assert (
        io.read_observables(path)["eta_T"]["value"].tolist()
        == io.read_observables(reference)["eta_T"]["value"].tolist()
    )


def test_envelope_priority_name_and_idempotency(http):
    body = {"config": {**SMALL, "seed": 11}, "priority": 3, "name": "envelope"}
    first = http.post("/jobs", json=body, headers={"Idempotency-Key": "run-11"})
    assert first.status_code == 202
    job = first.json()
    assert (job["priority"], job["name"], job["config"]["seed"]) == (3, "envelope", 11)
    again = http.post("/jobs", json=body, headers={"Idempotency-Key": "run-11"})
    assert again.status_code == 200 and again.json()["id"] == job["id"]
    clash = http.post("/jobs", json={**SMALL, "seed": 12}, headers={"Idempotency-Key": "run-11"})
    assert clash.status_code == 409 and "different config" in clash.json()["detail"]
    wait_status(http, job["id"], {"completed"})


def test_concurrent_posts_with_one_idempotency_key_make_one_job(server):
    body = {**SMALL, "seed": 77}

    def post(_):
        with server.client() as client:
            return client.post("/jobs", json=body, headers={"Idempotency-Key": "concurrent-77"})

    with ThreadPoolExecutor(8) as pool:
        answers = list(pool.map(post, range(8)))
    assert sorted(a.status_code for a in answers) == [200] * 7 + [202]
    assert len({a.json()["id"] for a in answers}) == 1


def test_cancel_queued_and_running_and_provisional_rheology(http):
    running = [http.post("/jobs", json={**LONG, "seed": s}).json()["id"] for s in (1, 2)]
    for job_id in running:
        wait_for(lambda: http.get(f"/jobs/{job_id}").json()["progress"]["fraction"] > 0, 30, what="first checkpoint")
    queued = http.post("/jobs", json={**LONG, "seed": 3}).json()["id"]
    response = http.post(f"/jobs/{queued}/cancel")
    assert response.status_code == 202 and response.json()["status"] == "cancelled"

    wait_for(
        lambda: (http.get(f"/jobs/{running[0]}").json()["progress"]["time"] or 0) >= 1.5,
        30,
        what="past the default transient",
    )  # min(1, 10% of the duration)
    lengths = []
    for _ in range(3):
        series = http.get(f"/jobs/{running[0]}/observables", params={"names": "energy"}).json()["series"]
        lengths.append(len(series["energy"]["time"]))
        time.sleep(0.3)
    assert lengths[0] < lengths[1] < lengths[2]  # the file is read while it grows
    provisional = http.get(f"/jobs/{running[0]}/rheology").json()
    assert provisional["provisional"] is True and provisional["status"] == "running"
    assert provisional["window"]["n_samples"] >= 2 and "eta_T" in provisional["values"]
    assert http.get(f"/jobs/{running[0]}/result.h5").status_code == 409

    for job_id in running:
        answer = http.post(f"/jobs/{job_id}/cancel").json()
        assert answer["status"] == "running" and answer["cancel_requested"] is True
    for job_id in running:
        job = wait_status(http, job_id, {"cancelled", "completed"}, timeout=30)
        assert job["status"] == "cancelled" and job["progress"]["fraction"] < 1.0
    again = http.post(f"/jobs/{queued}/cancel")
    assert again.status_code == 409 and "already cancelled" in again.json()["detail"]
    assert http.get(f"/jobs/{queued}").json()["started_at"] is None  # never ran


def test_list_filters_by_status_and_paginates(http):
    ids = [http.post("/jobs", json={**SMALL, "seed": 100 + i}).json()["id"] for i in range(5)]
    for job_id in ids:
        wait_status(http, job_id, {"completed"})
    seen, cursor = [], None
    while True:
        page = http.get("/jobs", params={"status": "completed", "limit": 2, **({"cursor": cursor} if cursor else {})})
        body = page.json()
        seen += [job["id"] for job in body["items"]]
        assert all(job["status"] == "completed" for job in body["items"])
        cursor = body["next_cursor"]
        if cursor is None:
            break
    assert seen == sorted(seen, reverse=True) and set(ids) <= set(seen) and len(seen) == len(set(seen))
    statuses = {job["status"] for job in http.get("/jobs", params=[("status", "cancelled")]).json()["items"]}
    assert statuses <= {"cancelled"}


def test_sweep_creates_cases_and_reports_the_flow_curve(http):
    body = {"base": {**SMALL, "seed": 7}, "mason": [1.0, 0.1], "near_field": "both", "name": "flow"}
    response = http.post("/sweeps", json=body)
    assert response.status_code == 202
    sweep = response.json()
    assert [(j["config"]["mason"], j["config"]["near_field"]) for j in sweep["jobs"]] == [
        (1.0, False),
        (1.0, True),
        (0.1, False),
        (0.1, True),
    ]
    for job in sweep["jobs"]:
        wait_status(http, job["id"], {"completed"})
    curve = http.get(f"/sweeps/{sweep['id']}").json()["flow_curve"]
    assert [(p["mason"], p["near_field"]) for p in curve] == [(0.1, False), (0.1, True), (1.0, False), (1.0, True)]
    for point in curve:
        rheology = http.get(f"/jobs/{point['job_id']}/rheology").json()["values"]["eta_T"]
        assert point["eta_T"] == rheology and point["status"] == "completed"


def table_dump(data_dir) -> list:
    with sqlite3.connect(data_dir / "ersim.db") as conn:
        return [conn.execute(f"SELECT * FROM {table} ORDER BY 1").fetchall() for table in ("jobs", "sweeps")]


BAD_REQUESTS = [
    ("post", "/jobs", {"json": {**SMALL, "n_particles": -1}}, 422, "n_particles"),
    ("post", "/jobs", {"json": {**SMALL, "area_fraction": 0.95}}, 422, "close packing"),
    ("post", "/jobs", {"json": {**SMALL, "mason": -1}}, 422, "mason must be > 0"),
    ("post", "/jobs", {"json": {**SMALL, "viscosity": 2}}, 422, "body.viscosity: Extra inputs are not permitted"),
    (
        "post",
        "/jobs",
        {"content": b'{"n_particles": 5,', "headers": {"content-type": "application/json"}},
        400,
        "not valid JSON",
    ),
    ("post", "/jobs", {"json": [1, 2]}, 422, "expected a JSON object"),
    ("post", "/jobs", {"json": {"config": {**SMALL, "seed": -5}, "priority": 10**6}}, 422, "body.config.seed"),
    ("get", "/jobs/1/observables", {"params": {"stride": 10**9}}, 422, "query.stride"),
    ("get", "/jobs/1/trajectory", {"params": {"stride": 0}}, 422, "query.stride"),
    ("get", "/jobs/1/observables", {"params": {"names": "eta_T,viscosity"}}, 422, "unknown observable"),
    ("get", "/jobs/1/observables", {"params": {"start": 2, "stop": 1}}, 422, "before start"),
    ("get", "/jobs/987654", {}, 404, "job 987654 does not exist"),
    ("get", "/jobs/987654/rheology", {}, 404, "does not exist"),
    ("get", "/jobs/987654/structure", {}, 404, "does not exist"),
    ("get", "/jobs/1/structure", {"params": {"contact_gap": 0}}, 422, "query.contact_gap"),
    ("get", "/jobs/1/structure", {"params": {"contact_gap": 2}}, 422, "query.contact_gap"),
    ("post", "/jobs/987654/cancel", {}, 404, "does not exist"),
    ("get", "/jobs/not-a-number", {}, 422, "path.job_id"),
    ("get", "/jobs/99999999999999999999999", {}, 422, "path.job_id"),
    ("get", "/jobs", {"params": {"cursor": str(2**70)}}, 422, "query.cursor"),
    ("get", "/sweeps/987654", {}, 404, "sweep 987654 does not exist"),
    ("post", "/sweeps", {"json": {"base": SMALL, "mason": [0.1, -2.0]}}, 422, "body.mason.1"),
    ("get", "/jobs", {"params": {"cursor": "abc"}}, 422, "query.cursor"),
    ("get", "/jobs", {"params": {"status": "sleeping"}}, 422, "query.status"),
]


def test_bad_input_gets_a_useful_4xx_and_leaves_the_database_unchanged(http, server):
    first = http.post("/jobs", json=SMALL).json()["id"]
    wait_status(http, first, {"completed"})
    before = table_dump(server.data_dir)
    for method, path, kwargs, status, message in BAD_REQUESTS:
        path = path.replace("/jobs/1/", f"/jobs/{first}/")
        response = getattr(http, method)(path, **kwargs)
        assert response.status_code == status, (path, kwargs, response.text)
        assert response.headers["content-type"] == "application/problem+json"
        body = response.json()
        assert body["status"] == status and message in body["detail"], (path, body)
    assert table_dump(server.data_dir) == before


def test_every_bad_field_is_named(http):
    body = http.post("/jobs", json={"n_particles": -1, "area_fraction": 0.95, "mason": -1, "colour": "red"}).json()
    assert {e["field"] for e in body["errors"]} == {
        "body.n_particles",
        "body.area_fraction",
        "body.mason",
        "body.colour",
    }


def test_healthz_reports_database_and_workers(http):
    body = http.get("/healthz").json()
    assert body == {"status": "ok", "database": "ok", "workers": {"alive": 2, "expected": 2}}


def test_workers_lists_the_live_workers_with_host_and_heartbeat(http, server):
    import datetime as dt
    import socket

    body = http.get("/workers").json()
    assert len(body["workers"]) == 2 and body["alive_within_seconds"] == pytest.approx(1.5)
    now = dt.datetime.now(dt.timezone.utc)
    for worker in body["workers"]:
        assert worker["host"] == socket.gethostname() and worker["id"].startswith(f"{worker['host']}:{worker['pid']}:")
        assert worker["results_dir"] == str((server.data_dir / "results").resolve())
        assert abs((now - dt.datetime.fromisoformat(worker["last_heartbeat"])).total_seconds()) < 1.5


def test_api_key_is_required_when_set_and_queued_jobs_have_no_results(tmp_path):
    secured = ServerProcess(tmp_path / "data", workers=0, ERSIM_API_KEY="s3cret").start()
    try:
        with secured.client() as client:
            missing = client.get("/jobs")
            assert missing.status_code == 401 and "X-API-Key" in missing.json()["detail"]
            assert client.post("/jobs", json=SMALL, headers={"X-API-Key": "wrong"}).status_code == 401
            assert client.get("/jobs", headers={"X-API-Key": "s3cret"}).status_code == 200
            created = client.post("/jobs", json=SMALL, headers={"X-API-Key": "s3cret"})
            assert created.status_code == 202
            job_id = created.json()["id"]
            for resource in ("rheology", "observables", "trajectory", "result.h5"):  # no worker: still queued
                early = client.get(f"/jobs/{job_id}/{resource}", headers={"X-API-Key": "s3cret"})
                assert early.status_code == 409 and "no results yet (status queued)" in early.json()["detail"]
            assert client.get("/healthz").json()["workers"] == {"alive": 0, "expected": 0}
            assert client.get("/openapi.json").status_code == 401
        with sqlite3.connect(secured.data_dir / "ersim.db") as conn:
            assert conn.execute("SELECT count(*) FROM jobs").fetchone() == (1,)
    finally:
        secured.stop()
