"""Errors as RFC 9457 problem details (``application/problem+json``)."""

from __future__ import annotations

import logging
from http import HTTPStatus

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from sqlalchemy.exc import DBAPIError
from starlette.exceptions import HTTPException as StarletteHTTPException

from server.store.db import is_transient, storage_failure
from server.store.queue import StoreReplaced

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


def storage_error(exc: BaseException, what: str = "the job store") -> ApiError | None:
    """The answer to a storage failure (``what`` names the storage): 507 for a full disk, 503 for a read-only,
    emptied or replaced store and (with Retry-After) for a database that is unavailable for a moment;
    None for other errors."""
    failure = storage_failure(exc)
    if failure == "full":
        return ApiError(507, f"{what} is out of disk space; free space on its filesystem, then retry")
    if failure is not None:
        return ApiError(503, f"{what} is {failure}; an operator must repair the storage")
    if isinstance(exc, StoreReplaced):
        return ApiError(503, f"{what} is not usable: {exc}")
    if isinstance(exc, DBAPIError) and is_transient(exc):
        return ApiError(
            503, f"{what} is unavailable right now ({type(exc.orig).__name__}); retry", headers={"Retry-After": "2"}
        )
    return None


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

    @app.exception_handler(DBAPIError)
    @app.exception_handler(StoreReplaced)
    @app.exception_handler(OSError)
    async def _storage(request: Request, exc: Exception):
        error = storage_error(exc)
        if error is None:
            return await _unexpected(request, exc)
        log.error("%s %s: %s (%s)", request.method, request.url.path, error.detail, exc)
        return problem(error.status, error.detail, headers=error.headers)

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception):
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return problem(500, f"internal error: {type(exc).__name__}")
