"""The FastAPI application: wiring only (routers, error handlers, dashboard)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import redis
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from app.api.routes import catalogue, health, mappings, simulations, threshold_searches

WEB = Path(__file__).parent / "web"


def field_path(loc: tuple[Any, ...] | list[Any]) -> str:
    """``("body", "line", "bridge", "spans")`` -> ``"line.bridge.spans"``; indices as ``[i]``."""
    parts = list(loc[1:] if loc and loc[0] in ("body", "query", "path") else loc)
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "body"


def describe(error: dict[str, Any]) -> dict[str, Any]:
    """One validation error as {field, msg, type, loc}; the field is a dotted path."""
    loc = list(error.get("loc", ()))
    extra = (error.get("ctx") or {}).get("field")
    if isinstance(extra, str):
        loc.append(extra)
    return {"field": field_path(loc), "msg": error.get("msg", ""),
            "type": error.get("type", ""), "loc": loc}


async def validation_error(_: Request, exc: Exception) -> JSONResponse:
    """422 naming each bad field and the reason (never the 500 of an unhandled error)."""
    errors = [describe(e) for e in exc.errors()]  # type: ignore[attr-defined]
    message = "; ".join(f"{e['field']}: {e['msg']}" for e in errors)
    return JSONResponse({"message": message, "detail": errors}, status_code=422)


async def store_unavailable(_: Request, exc: Exception) -> JSONResponse:
    """503 when Redis (job store or broker) does not answer: the request may be retried."""
    return JSONResponse({"detail": f"the job store is not reachable: {exc}"}, status_code=503,
                        headers={"Retry-After": "5"})


def create_app() -> FastAPI:
    app = FastAPI(title="RideSafe", version="0.1.0",
                  description="Riding safety of a high-speed train on a bridge-subgrade "
                              "transition zone under foundation settlement.")
    app.add_exception_handler(RequestValidationError, validation_error)
    app.add_exception_handler(redis.RedisError, store_unavailable)
    for module in (simulations, threshold_searches, mappings, catalogue):
        app.include_router(module.router, prefix="/v1")
    app.include_router(health.router)
    if (WEB / "index.html").exists():
        app.mount("/", StaticFiles(directory=WEB, html=True), name="dashboard")
    return app


app = create_app()
