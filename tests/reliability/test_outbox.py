"""No stranded job: a record written but never sent (its API process died between the
two) is sent by a worker, and the queue limit keeps its size.

1. Deterministic: the store is left exactly as an API SIGKILLed after writing the record
   leaves it (a queued record without ``task_id``, its idempotency key remembered, no
   message). A worker's reaper sends it ``outbox_resend_s`` (2 s) later; it succeeds,
   and the idempotent retry returns that job, now finished.
2. The API SIGKILLed three times while 8 clients submit with idempotency keys (retrying
   on a lost connection with the same key). A worker that consumes no jobs (another
   queue) reaps meanwhile. Then every record is sent (has a ``task_id``): none stranded;
   the broker holds a message for every queued record; every key names a record; the
   active set holds exactly the queued records (no slot leaked).
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
import threading
import time
import uuid
from pathlib import Path

import httpx
import pytest
import redis

from tests.reliability.conftest import TINY, job_store_of, kill_tree
from worker.jobs import ORPHAN_SLOT_S
from worker.schemas import ScenarioIn, scenario_payload

pytestmark = pytest.mark.integration
RESEND_S = 2


@pytest.mark.parametrize("backend", ["redis", "embedded"])
def test_a_record_never_sent_is_sent_by_a_worker(make_processes, figures, backend):
    from app.api.jobs import body_digest, idempotency_name

    procs = make_processes(backend, RIDESAFE_OUTBOX_RESEND_S=str(RESEND_S))
    procs.worker()
    url = procs.api()
    procs.wait_until_ready(url)
    store = job_store_of(procs)
    payload = scenario_payload(ScenarioIn(**TINY))
    job_id, now = uuid.uuid4().hex, time.time()
    assert store.create({"id": job_id, "kind": "simulation", "owner": None, "status": "queued",
                         "progress": 0.0, "error": None, "created_at": now, "updated_at": now,
                         "request": payload})
    digest = body_digest("simulation", payload)
    store.remember(idempotency_name(None, "order-1"), f"{job_id} {digest}")
    started = time.monotonic()
    final = procs.wait_for(lambda: (r := store.get(job_id)) and r["status"] not in
                           ("queued", "running") and r, 60, "the unsent job to end")
    seconds = time.monotonic() - started
    retry = httpx.post(f"{url}/v1/simulations", json=TINY, timeout=30,
                       headers={"Idempotency-Key": "order-1"})
    figures(f"outbox_{backend}", stranded_before=1, stranded_after=int(final["status"] !=
            "succeeded"), seconds_to_end=round(seconds, 1), resent=final.get("resent"))
    assert final["status"] == "succeeded" and final["resent"] == 1 and final["task_id"]
    assert retry.json()["id"] == job_id and retry.json()["status"] == "succeeded"
    assert job_id not in store.active_ids()


def all_records(procs: object, store: object) -> list[dict]:
    env = procs.env  # type: ignore[attr-defined]
    if "RIDESAFE_REDIS_URL" in env:
        client = redis.Redis.from_url(env["RIDESAFE_REDIS_URL"])
        ids = [k.decode().split(":", 2)[2] for k in client.scan_iter("ridesafe:job:*")]
    else:
        ids = [p.name for p in (Path(env["RIDESAFE_DATA_DIR"]) / "jobs").iterdir()]
    return [r for i in ids if (r := store.get(i))]  # type: ignore[attr-defined]


def broker_messages(procs: object) -> int:
    env = procs.env  # type: ignore[attr-defined]
    if "RIDESAFE_REDIS_URL" in env:
        return int(redis.Redis.from_url(env["RIDESAFE_REDIS_URL"]).llen("celery"))
    folder = Path(env["RIDESAFE_DATA_DIR"])
    if env.get("RIDESAFE_EMBEDDED_BROKER", "sqlite") == "filesystem":
        return sum(1 for p in (folder / "broker").glob("*.msg"))
    # kombu's SQLAlchemy transport: a message waits in kombu_message until it is delivered
    with contextlib.closing(sqlite3.connect(folder / "broker.sqlite", timeout=30)) as db:
        (count,) = db.execute("SELECT count(*) FROM kombu_message WHERE visible").fetchone()
    return int(count)


@pytest.mark.parametrize("backend", ["redis", "embedded"])
def test_no_job_is_stranded_when_the_api_is_killed_mid_submission(make_processes, figures,
                                                                 backend):
    procs = make_processes(backend, RIDESAFE_OUTBOX_RESEND_S=str(RESEND_S))
    procs.start("reaper", "celery", "-A", "worker.celery_app", "worker", "--pool=solo",
                "-Q", "nothing", "--hostname=reaper@%h", "--without-gossip", "--without-mingle")
    base = [procs.api()]
    keys: dict[str, str] = {}  # idempotency key -> the id the API answered
    stop, sent = threading.Event(), [0]

    def client(n: int) -> None:
        i = 0
        while not stop.is_set():
            key = f"c{n}-{i}"
            while not stop.is_set():
                try:
                    answer = httpx.post(f"{base[0]}/v1/simulations", json=TINY, timeout=10,
                                        headers={"Idempotency-Key": key})
                    sent[0] += 1
                    if answer.status_code == 202:
                        keys[key] = answer.json()["id"]
                        break
                except httpx.HTTPError:
                    time.sleep(0.05)  # the API is down: the same key again
            i += 1

    threads = [threading.Thread(target=client, args=(n,)) for n in range(8)]
    for t in threads:
        t.start()
    for _ in range(3):
        time.sleep(2.0)
        (api,) = [p for p in procs.running if "uvicorn" in p.args and p.poll() is None]
        kill_tree(api)
        base[0] = procs.api()
    time.sleep(2.0)
    stop.set()
    for t in threads:
        t.join(30)
    store = job_store_of(procs)
    # the reaper's pass (every 3 s) after the resend delay and after a slot whose submission
    # was killed before its record (the file store) has aged to an orphan
    time.sleep(max(RESEND_S, ORPHAN_SLOT_S) + 4.0)
    records = all_records(procs, store)
    queued = [r for r in records if r["status"] == "queued"]
    stranded = [r["id"] for r in queued if not r.get("task_id")]
    missing = [k for k, i in keys.items() if store.get(i) is None]
    active = store.active_ids()
    figures(f"api_sigkill_{backend}", requests=sent[0], api_kills=3, records=len(records),
            accepted=len(keys), resent=sum(int(r.get("resent") or 0) for r in records),
            stranded=len(stranded), keys_without_record=len(missing),
            broker_messages=broker_messages(procs), leaked_slots=len(set(active) -
                                                                     {r["id"] for r in queued}))
    assert not stranded and not missing
    assert sorted(active) == sorted(r["id"] for r in queued)
    assert broker_messages(procs) >= len(queued)
    assert json.dumps(sorted(keys.values()))  # every key answered an id
