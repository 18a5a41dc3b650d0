"""The FastAPI application: routers, problem+json errors, optional API key, OpenAPI components."""

from __future__ import annotations

import secrets

from fastapi import FastAPI, Request
from fastapi.openapi.utils import get_openapi

from ersim import __version__
from ersim.config import SimulationConfig
from server import errors
from server.guard import RequestGuard
from server.routes import dashboard, health, jobs, observables, plots, sweeps
from server.schemas import JobCreate, SweepCreate
from server.settings import Settings
from server.store import JobStore, make_engine

DESCRIPTION = """Queue Stokesian-dynamics simulations of a sheared electrorheological monolayer
(Bonnecaze & Brady 1992), poll them, and read back rheology, time series, frames and the HDF5 file.
Errors are `application/problem+json`. When the server has an API key, send it as `X-API-Key`."""

#: Paths served without the API key (liveness probes); ``app.state.public_paths`` may add more.
OPEN_PATHS = frozenset({"/healthz"})


def create_app(settings: Settings | None = None, store: JobStore | None = None) -> FastAPI:
    """Build the app for ``settings`` (default: from the environment) on an already migrated database."""
    settings = settings or Settings()
    app = FastAPI(title="ersim", version=__version__, description=DESCRIPTION)
    app.state.settings = settings
    app.state.store = store or JobStore(make_engine(settings.resolved_database_url))
    app.state.public_paths = set(OPEN_PATHS)
    errors.install(app)
    for module in (jobs, sweeps, health, observables):
        app.include_router(module.router)
    app.include_router(plots.jobs_router)
    app.include_router(plots.sweeps_router)
    dashboard.mount(app)
    app.state.public_paths |= dashboard.PUBLIC_PATHS

    if settings.api_key:
        expected = settings.api_key.encode()

        @app.middleware("http")
        async def _require_api_key(request: Request, call_next):
            given = request.headers.get("x-api-key", "").encode()
            if request.url.path not in app.state.public_paths and not secrets.compare_digest(given, expected):
                return errors.problem(401, "missing or wrong X-API-Key header", headers={"WWW-Authenticate": "ApiKey"})
            return await call_next(request)

    app.add_middleware(RequestGuard, settings=settings)  # added last, so it runs first (before the API key)

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            for model in (SimulationConfig, JobCreate, SweepCreate):
                model_schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
                components.update(model_schema.pop("$defs", {}))
                components[model.__name__] = model_schema
            if settings.api_key:
                schema["components"]["securitySchemes"] = {
                    "ApiKey": {"type": "apiKey", "in": "header", "name": "X-API-Key"}
                }
                schema["security"] = [{"ApiKey": []}]
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi
    return app
