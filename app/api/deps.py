"""FastAPI dependencies, as ``Annotated`` aliases: settings, job store, queue, owner."""

from __future__ import annotations

import hashlib
import hmac
from functools import lru_cache
from typing import Annotated

from fastapi import Depends, HTTPException, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.core.config import Settings, get_settings
from app.jobs import JobStore, store_from_settings
from app.queue import CeleryQueue, TaskQueue

SettingsDep = Annotated[Settings, Depends(get_settings)]


@lru_cache
def get_store() -> JobStore:
    return store_from_settings(get_settings())


@lru_cache
def get_queue() -> TaskQueue:
    from worker.celery_app import celery_app

    return CeleryQueue(celery_app)


StoreDep = Annotated[JobStore, Depends(get_store)]
QueueDep = Annotated[TaskQueue, Depends(get_queue)]
_bearer = HTTPBearer(auto_error=False, description="API key, when the service requires one")


def key_owner(key: str) -> str:
    """The owner tag stored on jobs: a digest, so records never hold the key."""
    return hashlib.sha256(key.encode()).hexdigest()[:24]


def match_key(presented: str, keys: list[str]) -> bool:
    """Constant-time comparison against every configured key (no early exit)."""
    found = False
    for key in keys:
        found |= hmac.compare_digest(presented.encode(), key.encode())
    return found


def get_owner(settings: SettingsDep,
              credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
              ) -> str | None:
    """None when no keys are configured; else the caller's owner tag, or 401."""
    keys = settings.api_key_list
    if not keys:
        return None
    if credentials is None or not match_key(credentials.credentials, keys):
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "a valid API key is required",
                            headers={"WWW-Authenticate": "Bearer"})
    return key_owner(credentials.credentials)


OwnerDep = Annotated[str | None, Depends(get_owner)]
