"""``/jobs/{id}/plots/*`` and ``/sweeps/{id}/plots/*``: the paper's figures of a job or a sweep as PNG or SVG.

Figures come from :mod:`ersim.analysis.plots` (time traces, paper Figs. 7-9; energy, Fig. 14; snapshot,
Figs. 4 and 10-13; flow curve with Bingham fit, Figs. 5-6; normal stress, Fig. 15), drawn from the same
results files and through the same job lookup and error mapping (:func:`server.results.reading`) as the JSON
endpoints of :mod:`server.routes.jobs`; the paper's values come from :mod:`ersim.paper`.
"""

from __future__ import annotations

import io
import threading
from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query, Response
from pydantic import BeforeValidator

from ersim.analysis import rheology_summary
from ersim.observables import FLOW_CURVE_NAMES, NORMAL_STRESS_FIGURE_NAMES
from ersim.paper import paper_points
from server import results
from server.errors import ApiError, unprocessable
from server.routes.jobs import MAX_ID, JobId, SettingsDep, StoreDep, decimal_digits, load_job, problem_responses
from server.store.models import Sweep
from server.store.queue import JobNotFound

jobs_router = APIRouter(prefix="/jobs", tags=["plots"])
sweeps_router = APIRouter(prefix="/sweeps", tags=["plots"])

MEDIA_TYPES = {"png": "image/png", "svg": "image/svg+xml"}
#: Pixels per inch of PNG output: a figure of w x h inches is 100 w x 100 h pixels.
DPI = 100
#: Paper values overlaid on a sweep's figures: Table II viscosities, Table IV normal stresses.
PAPER_NAMES = {"flow_curve": FLOW_CURVE_NAMES, "normal_stress": NORMAL_STRESS_FIGURE_NAMES}

Format = Literal["png", "svg"]
WidthQuery = Annotated[
    int | None,
    Query(ge=200, le=3000, description="image width [px] (SVG: [pt] x 0.72); height keeps the figure's aspect"),
]
IMAGE_RESPONSES = {200: {"content": {"image/png": {}, "image/svg+xml": {}}, "description": "the figure"}}

# pyplot's figure registry and mathtext are not thread-safe; endpoints run in a thread pool.
_render_lock = threading.Lock()


def render(build, fmt: str, width: int | None) -> bytes:
    """Call ``build()`` for a matplotlib Figure and return it encoded as ``fmt`` at ``width`` pixels.

    The height follows the figure's own aspect ratio; None keeps the figure's natural size at DPI.
    """
    import matplotlib.pyplot as plt

    with _render_lock:
        fig = build()
        try:
            if width is not None:
                inches_w, inches_h = fig.get_size_inches()
                height = round(width * inches_h / inches_w)
                # Agg truncates the pixel size: a quarter pixel keeps width/DPI * DPI from rounding down.
                fig.set_size_inches((width + 0.25) / DPI, (height + 0.25) / DPI)
            buffer = io.BytesIO()
            fig.savefig(buffer, format=fmt, dpi=DPI)
        finally:
            plt.close(fig)
    return buffer.getvalue()


def _image(data: bytes, fmt: str, finished: bool) -> Response:
    # A running job's figure changes with every checkpoint: never reuse it without asking.
    cache = "private, max-age=60" if finished else "no-store"
    return Response(data, media_type=MEDIA_TYPES[fmt], headers={"Cache-Control": cache})


@jobs_router.get(
    "/{job_id}/plots/{kind}.{fmt}",
    response_class=Response,
    responses={**IMAGE_RESPONSES, **problem_responses(404, 409, 410, 422, 503)},
    summary="A figure of the job: viscosity traces (paper Figs. 7-9), energy (Fig. 14) or a snapshot "
    "(Figs. 4, 10-13) at the stored frame nearest ?time= (default: the last)",
)
@results.time_bounded
def job_plot(
    job_id: JobId,
    kind: Literal["viscosity", "energy", "snapshot"],
    fmt: Format,
    store: StoreDep,
    settings: SettingsDep,
    time: Annotated[float | None, Query(ge=0.0, le=1e12, description="snapshot only: simulated time")] = None,
    width: WidthQuery = None,
):
    from ersim.analysis import plots

    if time is not None and kind != "snapshot":
        raise unprocessable(
            [
                {
                    "field": "query.time",
                    "loc": ["query", "time"],
                    "msg": f"time applies to the snapshot only, not to {kind}",
                    "type": "value_error",
                }
            ]
        )
    job = load_job(store, job_id)
    build = {
        "viscosity": plots.viscosity_traces,
        "energy": plots.energy_trace,
        "snapshot": lambda path: plots.snapshot(path, time),
    }[kind]
    with results.reading(job, settings.data_dir) as path:
        data = render(lambda: build(path), fmt, width)
    return _image(data, fmt, finished=job.finished_at is not None)


def _load_sweep(store, sweep_id: int) -> Sweep:
    try:
        return store.get_sweep(sweep_id)
    except JobNotFound as exc:
        raise ApiError(404, str(exc)) from exc


def sweep_points(sweep: Sweep, data_dir, near_field: bool) -> list[dict]:
    """{"mason", name: {"mean", "ci95"}, ...} of each finite-Ma job of the sweep with samples so far."""
    points = []
    for job in sweep.jobs:
        if job.config["near_field"] != near_field or job.config["mason"] == "inf":
            continue
        try:
            with results.reading(job, data_dir) as path:
                summary = rheology_summary(path)
        except ApiError:
            continue  # no file or no samples yet: no point so far
        points.append({"mason": float(job.config["mason"]), **summary["values"]})
    return points


@sweeps_router.get(
    "/{sweep_id}/plots/{kind}.{fmt}",
    response_class=Response,
    responses={**IMAGE_RESPONSES, **problem_responses(404, 422, 503)},
    summary="The sweep's flow curve (viscosities vs Ma with 95% CI and tau = eta_T Ma with the Bingham fit, "
    "paper Figs. 5-6) or normal stresses (Fig. 15), with Table II overlaid for the paper's cases",
)
@results.time_bounded
def sweep_plot(
    sweep_id: Annotated[int, BeforeValidator(decimal_digits), Path(ge=1, le=MAX_ID, description="sweep id")],
    kind: Literal["flow_curve", "normal_stress"],
    fmt: Format,
    store: StoreDep,
    settings: SettingsDep,
    near_field: Annotated[
        bool | None,
        Query(description="which jobs of a near_field=both sweep (default: false where the sweep has such jobs)"),
    ] = None,
    paper: Annotated[bool, Query(description="overlay the paper's Table II when the sweep matches its case")] = True,
    width: WidthQuery = None,
):
    from ersim.analysis import plots

    sweep = _load_sweep(store, sweep_id)
    settings_in_sweep = {bool(job.config["near_field"]) for job in sweep.jobs}
    if near_field is None:
        near_field = min(settings_in_sweep)
    elif near_field not in settings_in_sweep:
        raise unprocessable(
            [
                {
                    "field": "query.near_field",
                    "loc": ["query", "near_field"],
                    "msg": f"sweep {sweep.id} has no jobs with near_field={str(near_field).lower()}",
                    "type": "value_error",
                }
            ]
        )
    points = sweep_points(sweep, settings.data_dir, near_field)
    overlay = paper_points(sweep.base_config, near_field, PAPER_NAMES[kind]) if paper else None
    draw = plots.flow_curve if kind == "flow_curve" else plots.normal_stress_curve
    data = render(lambda: draw(points, overlay), fmt, width)
    return _image(data, fmt, finished=all(job.finished_at is not None for job in sweep.jobs))
