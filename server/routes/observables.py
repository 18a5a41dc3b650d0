"""``/observables``: the registry of observables (name, unit, symbol, description, groups), read-only."""

from __future__ import annotations

from fastapi import APIRouter

from server.schemas import ObservableRegistry, observable_registry

router = APIRouter(tags=["observables"])


@router.get(
    "/observables",
    response_model=ObservableRegistry,
    summary="Every observable of results files, summaries and responses: name, unit, symbol, description, groups",
)
def get_observables() -> ObservableRegistry:
    return observable_registry()
