"""Plot endpoints against a real ``ersim serve`` (toy runner writing real H5MD files): image formats and
sizes for finished and running jobs, frame selection, paper overlay, and 404/409/422 answers."""

from __future__ import annotations

import csv
import math
import struct
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor

import pytest

from ersim.paper import paper_points
from server.routes.plots import DPI, render
from tests.support import ROOT
from tests.support.service import ServerProcess, wait_for

pytestmark = pytest.mark.slow  # a real ersim serve process, its worker and its plots

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Natural sizes of the figures of ersim.analysis.plots (inches) at DPI pixels per inch.
SIZES = {"viscosity": (900, 600), "energy": (700, 350), "snapshot": (550, 550)}
SMALL = {"n_particles": 4, "mason": 0.1, "duration": 1.0, "output_interval": 0.1, "seed": 1}


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == PNG_SIGNATURE, data[:40]
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def submit(http, body, path="/jobs") -> dict:
    response = http.post(path, json=body)
    assert response.status_code == 202, response.text
    return response.json()


def finished(http, job_id) -> dict:
    return wait_for(
        lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] == "completed" and j,
        60,
        what=f"job {job_id} completed",
    )


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    """One server, one worker, toy outputs of 50 ms: finished jobs and sweeps first, then a long job
    that holds the worker (running) and one behind it (queued)."""
    server = ServerProcess(tmp_path_factory.mktemp("plots") / "data", workers=1, ERSIM_TOY_OUTPUT_SECONDS="0.05")
    server.start()
    http = server.client()
    done = submit(http, SMALL)
    base = {"n_particles": 25, "area_fraction": 0.4, "eps_ratio": 4.0, "duration": 0.5, "output_interval": 0.1}
    paper_sweep = submit(http, {"base": base, "mason": [0.1, 0.01], "near_field": "both"}, "/sweeps")
    other_sweep = submit(http, {"base": {**base, "area_fraction": 0.3}, "mason": [0.1, 0.01]}, "/sweeps")
    for job in [done] + paper_sweep["jobs"] + other_sweep["jobs"]:
        finished(http, job["id"])
    running = submit(http, {**SMALL, "duration": 300.0})  # 150 s: outlives the module; cancelled at the end
    wait_for(
        lambda: (
            (j := http.get(f"/jobs/{running['id']}").json())["status"] == "running"
            and j["progress"]["step"] is not None
        ),
        30,
        what="long job running with a checkpoint",
    )
    queued = submit(http, SMALL)
    yield {
        "http": http,
        "done": done["id"],
        "running": running["id"],
        "queued": queued["id"],
        "paper_sweep": paper_sweep["id"],
        "other_sweep": other_sweep["id"],
    }
    for job_id in (running["id"], queued["id"]):
        http.post(f"/jobs/{job_id}/cancel")
    http.close()
    server.stop()


@pytest.mark.parametrize("kind", sorted(SIZES))
def test_finished_job_plots_have_the_figure_size(service, kind):
    http, job = service["http"], service["done"]
    response = http.get(f"/jobs/{job}/plots/{kind}.png")
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    assert png_size(response.content) == SIZES[kind]
    width, height = SIZES[kind]
    scaled = http.get(f"/jobs/{job}/plots/{kind}.png", params={"width": 640})
    assert png_size(scaled.content) == (640, round(640 * height / width))
    svg = http.get(f"/jobs/{job}/plots/{kind}.svg")
    assert svg.status_code == 200 and svg.headers["content-type"].startswith("image/svg+xml")
    root = ET.fromstring(svg.content)
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    # SVG sizes are in points: 72 per inch.
    assert float(root.get("width").removesuffix("pt")) == pytest.approx(width / DPI * 72, abs=0.01)
    assert float(root.get("height").removesuffix("pt")) == pytest.approx(height / DPI * 72, abs=0.01)


@pytest.mark.parametrize("width", [200, 333, 1001, 3000])
def test_render_width_is_exact_in_pixels(width):
    from ersim.analysis.plots import plt

    def figure():
        fig, ax = plt.subplots(figsize=(7, 3))
        ax.plot([0, 1], [0, 1])
        return fig

    assert png_size(render(figure, "png", width)) == (width, round(width * 3 / 7))
    assert png_size(render(figure, "png", None)) == (700, 300)


def test_running_job_plots_are_fresh_images(service):
    http, job = service["http"], service["running"]
    for kind, size in SIZES.items():
        response = http.get(f"/jobs/{job}/plots/{kind}.png")
        assert response.status_code == 200, response.text
        assert png_size(response.content) == size
        assert response.headers["cache-control"] == "no-store"
    first = http.get(f"/jobs/{job}/plots/snapshot.png").content
    wait_for(
        lambda: http.get(f"/jobs/{job}/plots/snapshot.png").content != first,
        20,
        what="snapshot of a running job follows its newest frame",
    )
    assert http.get(f"/jobs/{job}").json()["status"] == "running"


def test_snapshot_time_picks_the_nearest_stored_frame(service):
    http, job = service["http"], service["done"]

    def snap(**params):
        response = http.get(f"/jobs/{job}/plots/snapshot.png", params=params)
        assert response.status_code == 200, response.text
        return response.content

    last, first = snap(), snap(time=0.0)
    assert first != last
    assert snap(time=0.04) == first  # frames every 0.1: 0.04 is nearest 0.0
    assert snap(time=0.96) == last and snap(time=1e6) == last
    assert snap(time=0.5) not in (first, last)


def test_concurrent_renders_are_identical(service):
    http, job = service["http"], service["done"]
    expected = http.get(f"/jobs/{job}/plots/viscosity.png").content
    with ThreadPoolExecutor(4) as pool:
        got = list(
            pool.map(
                lambda kind: http.get(f"/jobs/{job}/plots/{kind}.png").content,
                ["viscosity", "energy", "viscosity", "snapshot", "viscosity", "energy"],
            )
        )
    assert got[0] == got[2] == got[4] == expected
    assert png_size(got[1]) == SIZES["energy"] and png_size(got[3]) == SIZES["snapshot"]


@pytest.mark.parametrize(
    "path, status, words",
    [
        ("/jobs/999999/plots/viscosity.png", 404, "999999"),
        ("/jobs/0/plots/viscosity.png", 422, "job_id"),
        ("/jobs/abc/plots/viscosity.png", 422, "job_id"),
        ("/jobs/{done}/plots/pressure.png", 422, "kind"),
        ("/jobs/{done}/plots/viscosity.jpg", 422, "fmt"),
        ("/jobs/{done}/plots/snapshot.png?time=-1", 422, "time"),
        ("/jobs/{done}/plots/snapshot.png?time=soon", 422, "time"),
        ("/jobs/{done}/plots/snapshot.png?time=nan", 422, "time"),
        ("/jobs/{done}/plots/viscosity.png?time=1", 422, "snapshot only"),
        ("/jobs/{done}/plots/energy.png?width=10", 422, "width"),
        ("/jobs/{queued}/plots/viscosity.png", 409, "no results yet"),
        ("/sweeps/999999/plots/flow_curve.png", 404, "999999"),
        ("/sweeps/{other_sweep}/plots/flow.png", 422, "kind"),
        ("/sweeps/{other_sweep}/plots/flow_curve.png?near_field=true", 422, "near_field=true"),
    ],
)
def test_bad_ids_and_parameters_are_problems(service, path, status, words):
    response = service["http"].get(path.format(**service))
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    assert words in response.text


def test_flow_curve_overlays_the_paper_only_for_its_case(service):
    http = service["http"]

    def plot(sweep, kind="flow_curve", **params):
        response = http.get(f"/sweeps/{sweep}/plots/{kind}.png", params=params)
        assert response.status_code == 200, response.text
        return response.content

    paper = service["paper_sweep"]
    for near_field in ("false", "true"):
        with_paper = plot(paper, near_field=near_field)
        assert png_size(with_paper) == (1100, 450)
        assert with_paper != plot(paper, near_field=near_field, paper="false")
    assert plot(paper) == plot(paper, near_field="false")  # default: the jobs without near field
    assert plot(paper, "normal_stress") != plot(paper, "normal_stress", paper="false")
    assert png_size(plot(paper, "normal_stress")) == (600, 450)
    other = service["other_sweep"]
    assert plot(other) == plot(other, paper="false")  # phi_A = 0.3 is none of the paper's cases
    assert plot(other, width=550) != plot(other)


def _table2_rows():
    with open(ROOT / "ersim" / "data" / "table2_viscosities.csv") as handle:
        return list(csv.DictReader(line for line in handle if not line.startswith("#")))


def test_paper_points_are_the_rows_of_table2():
    base = {
        "n_particles": 25,
        "area_fraction": 0.4,
        "eps_ratio": 4.0,
        "cell_aspect": 1.0,
        "sheet_spacing": 16.0,
        "shear": True,
    }
    for n, cell, aspect, near_field in [
        (25, "square", 1.0, False),
        (25, "square", 1.0, True),
        (49, "square", 1.0, False),
        (50, "rect_2x1", 2.0, False),
    ]:
        rows = [
            r
            for r in _table2_rows()
            if int(r["n"]) == n
            and r["cell"] == cell
            and r["near_field"] == ("yes" if near_field else "no")
            and math.isfinite(float(r["Ma"]))
        ]
        points = paper_points({**base, "n_particles": n, "cell_aspect": aspect}, near_field)
        assert sorted(p["mason"] for p in points) == sorted(float(r["Ma"]) for r in rows)
        for row in rows:
            (point,) = [p for p in points if p["mason"] == float(row["Ma"])]
            for name, ci in (("eta_T", "ci_T"), ("eta_H", "ci_H"), ("eta_SP", "ci_SP"), ("eta_xF", "ci_xF")):
                assert point[name] == {"mean": float(row[name]), "ci95": float(row[ci])}
    (point,) = [p for p in paper_points(base, False, ("chi_T",)) if p["mason"] == 0.01]
    assert point["chi_T"]["mean"] < 0  # Table IV: the ER part makes the first normal stress difference negative
    for change in (
        {"area_fraction": 0.3},
        {"eps_ratio": 2.0},
        {"cell_aspect": 1.5},
        {"sheet_spacing": 8.0},
        {"shear": False},
        {"n_particles": 36},
        {"n_particles": 49, "cell_aspect": 2.0},
    ):
        assert paper_points({**base, **change}, False) is None, change
