"""The batch client (ersim.client) and its CLI (ersim.cli.client) against a real server."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ersim import io
from ersim.cli.client import main
from ersim.client import ErsimClient, ErsimError

pytestmark = pytest.mark.slow  # a real ersim serve process, its workers and ersim-client subprocesses

SMALL = {"n_particles": 5, "duration": 2.0, "output_interval": 0.1}


@pytest.fixture(scope="module")
def client(api_server):
    with ErsimClient(api_server.url) as c:
        yield c


def test_client_submit_wait_and_read(client, tmp_path):
    job = client.submit({**SMALL, "seed": 201}, priority=2, name="client", idempotency_key="client-201")
    again = client.submit({**SMALL, "seed": 201}, priority=2, name="client", idempotency_key="client-201")
    assert again["id"] == job["id"]
    seen = []
    done = client.wait(job["id"], poll_interval=0.1, timeout=60, on_progress=seen.append)
    assert done["status"] == "completed" and seen[-1]["status"] == "completed"
    assert [s["progress"]["fraction"] for s in seen] == sorted(s["progress"]["fraction"] for s in seen)
    rheology = client.rheology(done["id"], transient=0.5)
    assert rheology["window"]["start"] == 0.5 and rheology["values"]["eta_T"]["mean"] > 1.0
    structure = client.structure(done["id"], transient=1.0, contact_gap=0.5)
    assert structure["window"]["start"] == 1.0 and structure["contact_gap"] == 0.5
    assert 0.0 <= structure["values"]["spanning"] <= 1.0
    series = client.observables(done["id"], ["energy"], start=1.0)
    assert list(series) == ["energy"] and series["energy"]["time"][0] == pytest.approx(1.0)
    assert len(client.trajectory(done["id"], stride=10)["frames"]) == 3
    path = client.download(done["id"], tmp_path / "run.h5")
    assert io.read_config(path)["seed"] == 201
    assert any(j["id"] == done["id"] for j in client.iter_jobs("completed", page_size=2))


def test_client_errors_carry_the_servers_detail(client):
    with pytest.raises(ErsimError) as missing:
        client.job(424242)
    assert missing.value.status == 404 and missing.value.detail == "job 424242 does not exist"
    with pytest.raises(ErsimError) as invalid:
        client.submit({"n_particles": 0})
    assert invalid.value.status == 422 and "body.config.n_particles" in invalid.value.detail
    slow = client.submit({**SMALL, "duration": 100.0, "seed": 3})
    with pytest.raises(TimeoutError, match=f"job {slow['id']} still"):
        client.wait(slow["id"], poll_interval=0.1, timeout=0.3)
    client.cancel(slow["id"])
    assert client.wait(slow["id"], poll_interval=0.1, timeout=30)["status"] == "cancelled"


def test_cli_submit_wait_fetch_rheology_sweep(api_server, tmp_path, capsys):
    url = ["--url", api_server.url]
    config = tmp_path / "config.json"
    config.write_text(json.dumps({**SMALL, "seed": 301}))
    assert main(url + ["submit", str(config)]) == 0
    job = json.loads(capsys.readouterr().out)
    assert main(url + ["wait", str(job["id"]), "--interval", "0.1"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["status"] == "completed" and f"job {job['id']}: completed" in captured.err
    assert main(url + ["fetch", str(job["id"]), "-o", str(tmp_path / "run.h5")]) == 0
    assert io.read_config(tmp_path / "run.h5")["seed"] == 301
    capsys.readouterr()
    assert main(url + ["rheology", str(job["id"])]) == 0
    assert set(json.loads(capsys.readouterr().out)["values"]) >= {"eta_T", "chi_T", "energy"}
    assert main(url + ["structure", str(job["id"]), "--contact-gap", "0.3"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["contact_gap"] == 0.3 and {"coordination", "spanning", "network"} <= set(printed["values"])
    assert main(url + ["sweep", "--mason", "1e-1,1e-2", "--base", str(config), "--near-field", "off", "--wait"]) == 0
    curve = json.loads(capsys.readouterr().out)
    assert [p["mason"] for p in curve] == [0.01, 0.1] and all(p["eta_T"]["mean"] > 1.0 for p in curve)
    assert main(url + ["status", "999999"]) == 3
    assert "job 999999 does not exist" in capsys.readouterr().err
    assert main(["--url", "http://127.0.0.1:9", "health"]) == 3


def test_client_does_not_import_the_service():
    code = (
        "import sys, ersim.client, ersim.cli.client; "
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('server', 'worker', 'fastapi', 'sqlalchemy')); "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
