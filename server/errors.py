"""Errors as RFC 9457 problem details (``application/problem+json``)."""

from __future__ import annotations

import logging
from http import HTTPStatus

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException

PROBLEM_JSON = "application/problem+json"

log = logging.getLogger("ersim.server")


class ApiError(Exception):
    """An error answered with a problem document."""

    def __init__(self, status: int, detail: str, *, errors: list[dict] | None = None, headers: dict | None = None):
        super().__init__(detail)
        self.status, self.detail, self.errors, self.headers = status, detail, errors, headers


def problem(status: int, detail: str, errors: list[dict] | None = None, headers: dict | None = None) -> JSONResponse:
    body = {"type": "about:blank", "title": HTTPStatus(status).phrase, "status": status, "detail": detail}
    if errors is not None:
        body["errors"] = errors
    return JSONResponse(body, status_code=status, media_type=PROBLEM_JSON, headers=headers)


def _field(loc) -> str:
    return ".".join(str(part) for part in loc) or "body"


def validation_errors(errors, prefix: tuple = ()) -> list[dict]:
    """pydantic errors as ``{"field", "loc", "msg", "type"}`` with JSON-safe contents."""
    out = []
    for error in errors:
        loc = [*prefix, *error["loc"]]
        out.append({"field": _field(loc), "loc": loc, "msg": error["msg"], "type": error["type"]})
    return out


def unprocessable(errors: list[dict]) -> ApiError:
    """422 whose detail names every bad field."""
    detail = "; ".join(f"{error['field']}: {error['msg']}" for error in errors)
    return ApiError(422, f"invalid request: {detail}", errors=errors)


def install(app: FastAPI) -> None:
    """Register the problem+json handlers on ``app``."""

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError):
        return problem(exc.status, exc.detail, exc.errors, exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _request_validation(request: Request, exc: RequestValidationError):
        error = unprocessable(validation_errors(exc.errors()))
        return problem(error.status, error.detail, error.errors)

    @app.exception_handler(ValidationError)
    async def _model_validation(request: Request, exc: ValidationError):
        error = unprocessable(validation_errors(exc.errors(include_url=False), ("body",)))
        return problem(error.status, error.detail, error.errors)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        return problem(exc.status_code, str(exc.detail), headers=getattr(exc, "headers", None))

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception):
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return problem(500, f"internal error: {type(exc).__name__}")
