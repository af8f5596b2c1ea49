"""Job records and results, in Redis or on disk.

A job record is a flat JSON object written when the job is submitted (so an
unknown id is a 404, not a pending task), then advanced by the worker::

    {"id", "kind", "owner", "status", "progress", "error", "created_at",
     "updated_at", "runs_planned", "request"}

``status`` moves queued -> running -> succeeded | failed, or to cancelled
from queued/running; :meth:`JobStore.transition` makes each move atomic and
conditional, so a worker never overwrites a cancellation. A threshold
search's runs store their results one by one (:meth:`JobStore.add_unit`), which
is what the API shows as partial rows while the search runs.

Everything expires ``ttl_s`` seconds after its last write. Worker liveness
(heartbeats) lives here too, so ``/readyz`` needs no broker broadcast.
"""

from __future__ import annotations

import fcntl
import json
import os
import time
from abc import ABC, abstractmethod
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import redis

ACTIVE = frozenset({"queued", "running"})
FINAL = frozenset({"succeeded", "failed", "cancelled"})
Record = dict[str, Any]


class JobStore(ABC):
    """Where job records, results, run results and worker heartbeats live."""

    def __init__(self, ttl_s: int) -> None:
        self.ttl_s = ttl_s

    @abstractmethod
    def create(self, record: Record) -> None: ...

    @abstractmethod
    def get(self, job_id: str) -> Record | None: ...

    @abstractmethod
    def transition(self, job_id: str, allowed: frozenset[str] | None, **fields: Any) -> bool:
        """Merge ``fields`` into the record if its status is in ``allowed`` (None: any)."""

    @abstractmethod
    def set_result(self, job_id: str, result: Record) -> None: ...

    @abstractmethod
    def get_result(self, job_id: str) -> Record | None: ...

    @abstractmethod
    def add_unit(self, job_id: str, index: int, result: Record) -> int:
        """Store run ``index``'s result (idempotent); return how many runs are stored."""

    @abstractmethod
    def units(self, job_id: str) -> dict[int, Record]: ...

    @abstractmethod
    def claim(self, job_id: str, what: str) -> bool:
        """True for exactly one caller per (job, what): who combines the runs."""

    @abstractmethod
    def beat(self, worker: str) -> None: ...

    @abstractmethod
    def forget_worker(self, worker: str) -> None: ...

    @abstractmethod
    def live_workers(self, max_age_s: float) -> list[str]: ...

    @abstractmethod
    def ping(self) -> bool:
        """Is the store (and so the broker beside it) reachable?"""


class RedisJobStore(JobStore):
    """Records as JSON strings under ``ridesafe:job:<id>``; runs as a hash."""

    prefix = "ridesafe"

    def __init__(self, url: str, ttl_s: int) -> None:
        super().__init__(ttl_s)
        self.redis = redis.Redis.from_url(url, socket_timeout=5, socket_connect_timeout=2)

    def _key(self, job_id: str, part: str = "job") -> str:
        return f"{self.prefix}:{part}:{job_id}"

    def create(self, record: Record) -> None:
        self.redis.set(self._key(record["id"]), json.dumps(record), ex=self.ttl_s)

    def get(self, job_id: str) -> Record | None:
        raw = self.redis.get(self._key(job_id))
        return None if raw is None else json.loads(raw)

    def transition(self, job_id: str, allowed: frozenset[str] | None, **fields: Any) -> bool:
        key = self._key(job_id)
        with self.redis.pipeline() as pipe:
            while True:
                try:
                    pipe.watch(key)  # type: ignore[no-untyped-call]
                    raw = pipe.get(key)
                    record = None if raw is None else json.loads(raw)
                    if record is None or (allowed is not None and record["status"] not in allowed):
                        return False
                    record.update(fields, updated_at=time.time())
                    pipe.multi()
                    pipe.set(key, json.dumps(record), ex=self.ttl_s)
                    pipe.execute()
                    return True
                except redis.WatchError:
                    continue

    def set_result(self, job_id: str, result: Record) -> None:
        self.redis.set(self._key(job_id, "result"), json.dumps(result), ex=self.ttl_s)

    def get_result(self, job_id: str) -> Record | None:
        raw = self.redis.get(self._key(job_id, "result"))
        return None if raw is None else json.loads(raw)

    def add_unit(self, job_id: str, index: int, result: Record) -> int:
        key = self._key(job_id, "units")
        pipe = self.redis.pipeline()
        pipe.hset(key, str(index), json.dumps(result))
        pipe.expire(key, self.ttl_s)
        pipe.hlen(key)
        return int(pipe.execute()[-1])

    def units(self, job_id: str) -> dict[int, Record]:
        raw = self.redis.hgetall(self._key(job_id, "units"))
        return {int(k): json.loads(v) for k, v in raw.items()}

    def claim(self, job_id: str, what: str) -> bool:
        return bool(self.redis.set(self._key(job_id, f"claim:{what}"), 1, nx=True, ex=self.ttl_s))

    def beat(self, worker: str) -> None:
        self.redis.set(self._key(worker, "worker"), time.time(), ex=60)

    def forget_worker(self, worker: str) -> None:
        self.redis.delete(self._key(worker, "worker"))

    def live_workers(self, max_age_s: float) -> list[str]:
        now, names = time.time(), []
        for key in self.redis.scan_iter(match=self._key("*", "worker")):
            seen = self.redis.get(key)
            if seen is not None and now - float(seen) <= max_age_s:
                names.append(key.decode().split(":", 2)[2])
        return names

    def ping(self) -> bool:
        try:
            return bool(self.redis.ping())
        except redis.RedisError:
            return False


class FileJobStore(JobStore):
    """Records as files under ``root/jobs/<id>/``, updated under an fcntl lock."""

    def __init__(self, root: Path, ttl_s: int) -> None:
        super().__init__(ttl_s)
        self.root = Path(root)
        (self.root / "jobs").mkdir(parents=True, exist_ok=True)
        (self.root / "workers").mkdir(parents=True, exist_ok=True)

    def _dir(self, job_id: str) -> Path:
        if not job_id or "/" in job_id or job_id.startswith("."):
            raise ValueError(f"bad job id {job_id!r}")
        return self.root / "jobs" / job_id

    @staticmethod
    def _write(path: Path, data: Any) -> None:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(data))
        os.replace(tmp, path)

    def _read(self, path: Path) -> Record | None:
        try:
            if time.time() - path.stat().st_mtime > self.ttl_s:
                return None
            data: Record = json.loads(path.read_text())
            return data
        except FileNotFoundError:
            return None

    @contextmanager
    def _locked(self, job_id: str) -> Iterator[Path]:
        folder = self._dir(job_id)
        with open(folder / ".lock", "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                yield folder
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)

    def create(self, record: Record) -> None:
        self._purge_expired()
        folder = self._dir(record["id"])
        (folder / "units").mkdir(parents=True, exist_ok=True)
        self._write(folder / "record.json", record)

    def get(self, job_id: str) -> Record | None:
        return self._read(self._dir(job_id) / "record.json")

    def transition(self, job_id: str, allowed: frozenset[str] | None, **fields: Any) -> bool:
        if self.get(job_id) is None:
            return False
        with self._locked(job_id) as folder:
            record = self._read(folder / "record.json")
            if record is None or (allowed is not None and record["status"] not in allowed):
                return False
            record.update(fields, updated_at=time.time())
            self._write(folder / "record.json", record)
            return True

    def set_result(self, job_id: str, result: Record) -> None:
        self._write(self._dir(job_id) / "result.json", result)

    def get_result(self, job_id: str) -> Record | None:
        return self._read(self._dir(job_id) / "result.json")

    def add_unit(self, job_id: str, index: int, result: Record) -> int:
        units = self._dir(job_id) / "units"
        self._write(units / f"{index}.json", result)
        return sum(1 for p in units.glob("*.json"))

    def units(self, job_id: str) -> dict[int, Record]:
        units = self._dir(job_id) / "units"
        return {int(p.stem): json.loads(p.read_text()) for p in units.glob("*.json")}

    def claim(self, job_id: str, what: str) -> bool:
        try:
            os.close(os.open(self._dir(job_id) / f".claim-{what}", os.O_CREAT | os.O_EXCL))
            return True
        except FileExistsError:
            return False

    def beat(self, worker: str) -> None:
        self._write(self.root / "workers" / worker, time.time())

    def forget_worker(self, worker: str) -> None:
        (self.root / "workers" / worker).unlink(missing_ok=True)

    def live_workers(self, max_age_s: float) -> list[str]:
        now = time.time()
        return [p.name for p in (self.root / "workers").iterdir()
                if not p.name.startswith(".") and now - p.stat().st_mtime <= max_age_s]

    def ping(self) -> bool:
        return os.access(self.root / "jobs", os.W_OK)

    def _purge_expired(self) -> None:
        now = time.time()
        for folder in (self.root / "jobs").iterdir():
            record = folder / "record.json"
            if record.exists() and now - record.stat().st_mtime > self.ttl_s:
                for path in sorted(folder.rglob("*"), reverse=True):
                    path.rmdir() if path.is_dir() else path.unlink()
                folder.rmdir()


def store_from_settings(settings: Any) -> JobStore:
    """The store for the configured deployment (Redis, else files under data_dir)."""
    if settings.redis_url:
        return RedisJobStore(settings.redis_url, settings.result_expires_s)
    return FileJobStore(settings.data_dir, settings.result_expires_s)
