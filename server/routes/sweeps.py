"""``/sweeps``: one job per Mason number on a base config, and the flow curve eta_T(Ma) so far."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response
from pydantic import ValidationError

from ersim.analysis import rheology_summary
from ersim.config import SimulationConfig
from server import results
from server.errors import ApiError, unprocessable, validation_errors
from server.routes.jobs import MAX_ID, SettingsDep, StoreDep, problem_responses
from server.schemas import Estimate, FlowPoint, SweepCreate, SweepOut, finite_or_none, sweep_public
from server.store.models import JobStatus
from server.store.queue import JobNotFound

router = APIRouter(prefix="/sweeps", tags=["sweeps"])


def _cases(body: SweepCreate) -> list[SimulationConfig]:
    """Validated configs of every (mason, near_field) case; 422 naming each case that is invalid."""
    base = body.base.model_dump(mode="json")
    if body.near_field == "both":
        near_field_choices = [False, True]
    elif body.near_field is None:
        near_field_choices = [body.base.near_field]
    else:
        near_field_choices = [body.near_field]
    cases, errors = [], []
    for index, mason in enumerate(body.mason):
        for near_field in near_field_choices:
            try:
                cases.append(SimulationConfig.model_validate({**base, "mason": mason, "near_field": near_field}))
            except ValidationError as exc:
                for error in validation_errors(exc.errors(include_url=False, include_context=False)):
                    loc = (
                        ["body", "mason", index] if error["loc"] in (["mason"], []) else ["body", "base"] + error["loc"]
                    )
                    error = {**error, "loc": loc, "field": ".".join(map(str, loc))}
                    if error not in errors:
                        errors.append(error)
    if errors:
        raise unprocessable(errors)
    return cases


def _flow_curve(sweep, data_dir) -> list[FlowPoint]:
    points = []
    for job in sweep.jobs:
        estimate = None
        try:
            with results.reading(job, data_dir) as path:
                summary = rheology_summary(path)
        except ApiError:
            summary = None  # no file yet
        eta = None if summary is None else summary["values"].get("eta_T")
        if eta is not None:  # None: fewer than two samples so far, no estimate yet
            estimate = Estimate(mean=finite_or_none(eta["mean"]), ci95=finite_or_none(eta["ci95"]))
        points.append(
            FlowPoint(
                job_id=job.id,
                mason=job.config["mason"],
                near_field=job.config["near_field"],
                status=JobStatus(job.status),
                eta_T=estimate,
            )
        )
    return sorted(points, key=lambda p: (float(p.mason), p.near_field))


@router.post(
    "",
    status_code=202,
    response_model=SweepOut,
    responses=problem_responses(422),
    summary="Queue one job per Mason number (optionally with and without near-field electrostatics)",
)
def create_sweep(body: SweepCreate, response: Response, store: StoreDep, settings: SettingsDep):
    sweep = store.create_sweep(
        body.base.model_dump(mode="json"),
        _cases(body),
        name=body.name,
        priority=body.priority,
        max_attempts=settings.max_attempts,
    )
    response.headers["Location"] = f"/sweeps/{sweep.id}"
    return sweep_public(sweep, _flow_curve(sweep, settings.data_dir))


@router.get(
    "/{sweep_id}",
    response_model=SweepOut,
    responses=problem_responses(404),
    summary="The sweep's jobs and its flow curve (eta_T +- CI against Ma) so far",
)
def get_sweep(sweep_id: Annotated[int, Path(ge=1, le=MAX_ID)], store: StoreDep, settings: SettingsDep):
    try:
        sweep = store.get_sweep(sweep_id)
    except JobNotFound as exc:
        raise ApiError(404, str(exc)) from exc
    return sweep_public(sweep, _flow_curve(sweep, settings.data_dir))
