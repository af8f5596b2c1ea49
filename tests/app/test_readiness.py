"""/readyz follows worker liveness; ``ridesafe serve`` brings up the API and a worker."""

from __future__ import annotations

import time

import httpx
import pytest

pytestmark = pytest.mark.integration


def readyz(url):
    answer = httpx.get(f"{url}/readyz", timeout=5)
    return answer.status_code, answer.json()


def wait_status(url, code, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        status, body = readyz(url)
        if status == code:
            return body
        time.sleep(0.1)
    pytest.fail(f"/readyz did not turn {code} within {timeout_s} s")


@pytest.mark.parametrize("backend", ["redis", "embedded"])
def test_readyz_is_503_without_a_worker_and_200_once_one_is_alive(make_processes, backend):
    procs = make_processes(backend)
    url = procs.api()
    status, body = readyz(url)
    assert status == 503 and body == {"status": "not ready", "broker": True, "workers": 0,
                                      "backend": backend}
    worker = procs.worker()
    body = wait_status(url, 200, 60)
    assert body["workers"] == 1 and body["status"] == "ready"
    procs.stop(worker)  # a clean shutdown withdraws its heartbeat at once
    wait_status(url, 503, 5)


def test_readyz_reports_an_unreachable_broker(make_processes):
    procs = make_processes("embedded", RIDESAFE_REDIS_URL="redis://127.0.0.1:1/0")
    status, body = readyz(procs.api())
    assert status == 503 and body["broker"] is False


def test_serve_runs_the_api_and_a_worker_on_the_embedded_default(make_processes, tmp_path):
    procs = make_processes("embedded")
    url = procs.api("app.cli", "serve")
    body = wait_status(url, 200, 60)
    assert body["backend"] == "embedded" and body["workers"] == 1
    assert httpx.get(f"{url}/docs", timeout=5).status_code == 200
    serve = procs.running[-1]
    procs.stop(serve, timeout_s=30)
    assert serve.returncode is not None
    assert not list((tmp_path / "embedded0" / "data" / "workers").iterdir())
