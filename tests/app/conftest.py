"""Route-test fixtures: the real app and a real file job store, with a fake queue."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.api.deps import get_queue, get_store
from app.core.config import Settings, get_settings
from app.jobs import FileJobStore
from app.main import app
from app.queue import QueueTimeout


class FakeQueue:
    """Records what was sent; answers synchronous calls from ``answers`` (else times out)."""

    def __init__(self) -> None:
        self.sent: list[tuple[str, list[Any]]] = []
        self.answers: dict[str, Any] = {}
        self.reachable = True

    def send(self, name: str, args: list[Any]) -> str:
        self.sent.append((name, args))
        return f"task-{len(self.sent)}"

    def call(self, name: str, args: list[Any], timeout_s: float) -> Any:
        self.sent.append((name, args))
        if name not in self.answers:
            raise QueueTimeout(name)
        return self.answers[name]

    def broker_reachable(self) -> bool:
        return self.reachable


@pytest.fixture
def settings(tmp_path: Any) -> Settings:
    return Settings(data_dir=tmp_path / "data", examples_dir=tmp_path / "examples",
                    mapping_timeout_s=1.0)


@pytest.fixture
def store(settings: Settings) -> FileJobStore:
    return FileJobStore(settings.data_dir, settings.result_expires_s)


@pytest.fixture
def queue() -> FakeQueue:
    return FakeQueue()


@pytest.fixture
def client(settings: Settings, store: FileJobStore, queue: FakeQueue) -> Iterator[TestClient]:
    app.dependency_overrides[get_settings] = lambda: settings
    app.dependency_overrides[get_store] = lambda: store
    app.dependency_overrides[get_queue] = lambda: queue
    try:
        yield TestClient(app)
    finally:
        app.dependency_overrides.clear()
