"""Redis restarted under queued and running jobs: every record survives, every job ends.

The test runs its own ``redis-server`` on a free port with append-only persistence
(never the shared server on 6379). One worker and the API use it; four jobs are
submitted, and while the first runs (the others queued) Redis is stopped, left down for
2 s and started again on the same files. Workers ride the outage out (their store calls
retry; Celery reconnects), the API answers 503 meanwhile.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import httpx
import pytest
import redis

from tests.conftest import Processes, free_port, service_env
from tests.reliability.conftest import RUN, job_store_of, wait_all_end

pytestmark = pytest.mark.integration
N_JOBS = 4


class OwnRedis:
    """A redis-server of the test's own: loopback, its own port, append-only file in ``dir``."""

    def __init__(self, folder: Path) -> None:
        self.port, self.folder = free_port(), folder
        self.url = f"redis://127.0.0.1:{self.port}/0"
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        self.proc = subprocess.Popen(
            ["redis-server", "--port", str(self.port), "--bind", "127.0.0.1", "--appendonly",
             "yes", "--dir", str(self.folder), "--save", ""],
            stdout=open(self.folder / "redis.log", "ab"), stderr=subprocess.STDOUT)
        client = redis.Redis.from_url(self.url)

        def answers() -> bool:
            try:
                return bool(client.ping())
            except redis.RedisError:
                return False

        Processes.wait_for(answers, 20, "the test's redis-server")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()  # SIGTERM: Redis flushes the append-only file and exits
            self.proc.wait(20)


@pytest.fixture
def own_redis(tmp_path):
    server = OwnRedis(tmp_path)
    server.start()
    yield server
    server.stop()


def test_a_redis_restart_loses_no_job(own_redis, tmp_path, figures):
    procs = Processes(service_env(tmp_path / "data", own_redis.url), tmp_path)
    try:
        procs.worker()
        url = procs.api()
        procs.wait_until_ready(url)
        store = job_store_of(procs)
        urls = [url + httpx.post(f"{url}/v1/simulations", json=RUN, timeout=30)
                .headers["Location"] for _ in range(N_JOBS)]
        ids = [u.rsplit("/", 1)[1] for u in urls]

        def first_under_way() -> bool:
            record = store.get(ids[0]) or {}
            return record.get("status") == "running" and record.get("progress", 0) >= 0.1

        procs.wait_for(first_under_way, 60, "the first run under way", poll_s=0.05)
        before = {i: store.get(i)["status"] for i in ids}  # type: ignore[index]
        own_redis.stop()
        down = httpx.get(urls[0], timeout=10).status_code
        time.sleep(2)
        own_redis.start()
        present = sum(store.get(i) is not None for i in ids)
        started = time.monotonic()
        final = wait_all_end(procs, urls, 180)
    finally:
        procs.stop_all()
    statuses = [final[u]["status"] for u in urls]
    lost = sum(s != "succeeded" for s in statuses)
    figures("redis_restart", jobs=N_JOBS, queued_at_restart=sum(
        s == "queued" for s in before.values()), running_at_restart=sum(
        s == "running" for s in before.values()), records_after_restart=present,
        jobs_lost=lost, seconds_to_finish=round(time.monotonic() - started, 1),
        api_status_while_down=down)
    assert present == N_JOBS
    assert down == 503
    assert lost == 0, (statuses, procs.log())
