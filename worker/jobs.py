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

Reliability: the ids of queued/running jobs form an *active set*, which bounds
the queue (:meth:`JobStore.create` with a ``limit``) and lets a worker find
the running jobs whose claiming worker (``record["worker"]``) stopped beating
(:func:`worker.tasks.reap`). A result is written once
(:meth:`JobStore.set_result`), so a redelivered job never replaces it, and
:meth:`JobStore.remember` maps an idempotency key to one job id.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
import time
from abc import ABC, abstractmethod
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import redis
from redis.backoff import ExponentialBackoff
from redis.retry import Retry

ACTIVE = frozenset({"queued", "running"})
FULL = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})  # disk, quota, file-size limit
FINAL = frozenset({"succeeded", "failed", "cancelled"})
ORPHAN_SLOT_S = 10.0  # assumption: a submission writes its record within 10 s of its slot
Record = dict[str, Any]


def _text(value: bytes | str) -> str:
    return value.decode() if isinstance(value, bytes) else value


def advance(record: Record | None, allowed: frozenset[str] | None, expect: Record | None,
            fields: Record) -> Record | None:
    """The record with ``fields`` merged, or None if it may not move (see ``transition``)."""
    if record is None or (allowed is not None and record["status"] not in allowed):
        return None
    if any(record.get(k) != v for k, v in (expect or {}).items()):
        return None
    return {**record, **fields, "updated_at": time.time()}


class StorageFull(OSError):
    """A write of the file job store did not fit: its disk (or quota, or file-size limit)
    is full. The API answers 507 with the message; a job whose result does not fit ends
    ``failed`` with ``error.code`` ``storage_full``."""

    code = "storage_full"


class JobStore(ABC):
    """Where job records, results, run results and worker heartbeats live."""

    def __init__(self, ttl_s: int) -> None:
        self.ttl_s = ttl_s

    @abstractmethod
    def create(self, record: Record, limit: int = 0) -> bool:
        """Write a queued record and add it to the active set; False (nothing written)
        if ``limit`` > 0 active jobs are already there. Its ``request`` is kept apart
        (:meth:`request`): records are read and rewritten on every progress report and
        reaper pass, and a request may be tens of MB."""

    @abstractmethod
    def request(self, job_id: str) -> Any:
        """The request the job was created with (None if unknown or expired)."""

    @abstractmethod
    def active_ids(self) -> list[str]:
        """Ids of the jobs not yet final (queued or running)."""

    @abstractmethod
    def is_active(self, job_id: str) -> bool:
        """Whether the job is still queued or running: one cheap read (no record), asked
        several times a second by a worker waiting on the job's compute."""

    @abstractmethod
    def remember(self, name: str, value: str | None) -> str | None:
        """Store ``value`` under ``name`` unless one is there (None: only read); return the
        stored value."""

    def release_orphan_slots(self) -> int:
        """Free the active slots of submissions that died after taking their slot and before
        writing their record; how many. Nothing to do where the two are written at once."""
        return 0

    @abstractmethod
    def last_beat(self, worker: str) -> float | None:
        """When ``worker`` last beat (epoch seconds), None if never or long ago."""

    @abstractmethod
    def get(self, job_id: str) -> Record | None: ...

    @abstractmethod
    def transition(self, job_id: str, allowed: frozenset[str] | None,
                   expect: Record | None = None, **fields: Any) -> bool:
        """Merge ``fields`` into the record if its status is in ``allowed`` (None: any) and
        every ``expect`` field has the value given (compare-and-set); a final status
        leaves the active set."""

    @abstractmethod
    def set_result(self, job_id: str, result: Record) -> bool:
        """Store the job's result unless one is stored already; True if this call did."""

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


# One atomic step: drop expired slots, check the limit, take a slot and write the record, so a
# process killed mid-submission leaves either nothing or a whole queued record behind.
CREATE_SCRIPT = """
redis.call('ZREMRANGEBYSCORE', KEYS[1], '-inf', ARGV[1])
local limit = tonumber(ARGV[3])
if limit > 0 and redis.call('ZCARD', KEYS[1]) >= limit then return 0 end
redis.call('ZADD', KEYS[1], ARGV[2], ARGV[4])
redis.call('SET', KEYS[2], ARGV[5], 'EX', ARGV[6])
redis.call('SET', KEYS[3], ARGV[7], 'EX', ARGV[6])
return 1
"""


class RedisJobStore(JobStore):
    """Records as JSON strings under ``ridesafe:job:<id>``; runs as a hash."""

    prefix = "ridesafe"

    def __init__(self, url: str, ttl_s: int, retry_s: float = 0.0) -> None:
        """``retry_s`` > 0: ride out a Redis restart, retrying a lost connection for about
        that long (workers); 0: fail at once so the API answers 503."""
        super().__init__(ttl_s)
        retry = {}
        if retry_s > 0:
            retry = {"retry": Retry(ExponentialBackoff(cap=1.0, base=0.05), int(retry_s) + 5),
                     "retry_on_error": [redis.ConnectionError, redis.TimeoutError]}
        self.redis = redis.Redis.from_url(url, socket_timeout=5, socket_connect_timeout=2,
                                          **retry)
        # queued/running ids, each scored with its record's expiry: a slot ends with its job
        self.active_key = f"{self.prefix}:active-jobs"
        self._create = self.redis.register_script(CREATE_SCRIPT)

    def _key(self, job_id: str, part: str = "job") -> str:
        return f"{self.prefix}:{part}:{job_id}"

    def create(self, record: Record, limit: int = 0) -> bool:
        record = dict(record)
        request = json.dumps(record.pop("request", None))
        job_id = record["id"]
        keys = [self.active_key, self._key(job_id), self._key(job_id, "request")]
        return bool(self._create(keys=keys, args=[time.time(), time.time() + self.ttl_s, limit,
                                                  job_id, json.dumps(record), self.ttl_s, request]))

    def request(self, job_id: str) -> Any:
        raw = self.redis.get(self._key(job_id, "request"))
        if raw is None:  # a record written before requests were kept apart holds its own
            return (self.get(job_id) or {}).get("request")
        return json.loads(raw)

    def active_ids(self) -> list[str]:
        members = self.redis.zrangebyscore(self.active_key, time.time(), "+inf")
        return sorted(_text(m) for m in members)  # type: ignore[union-attr]

    def is_active(self, job_id: str) -> bool:
        expires = self.redis.zscore(self.active_key, job_id)
        return expires is not None and float(expires) > time.time()  # type: ignore[arg-type]

    def remember(self, name: str, value: str | None) -> str | None:
        key = self._key(name, "idem")
        if value is not None and self.redis.set(key, value, nx=True, ex=self.ttl_s):
            return value
        stored = self.redis.get(key)
        return None if stored is None else _text(stored)  # type: ignore[arg-type]

    def last_beat(self, worker: str) -> float | None:
        seen = self.redis.get(self._key(worker, "worker"))
        return None if seen is None else float(seen)

    def get(self, job_id: str) -> Record | None:
        raw = self.redis.get(self._key(job_id))
        return None if raw is None else json.loads(raw)

    def transition(self, job_id: str, allowed: frozenset[str] | None,
                   expect: Record | None = None, **fields: Any) -> bool:
        key = self._key(job_id)
        with self.redis.pipeline() as pipe:
            while True:
                try:
                    pipe.watch(key)  # type: ignore[no-untyped-call]
                    raw = pipe.get(key)
                    record = advance(None if raw is None else json.loads(raw), allowed, expect,
                                     fields)
                    if record is None:
                        pipe.unwatch()  # type: ignore[no-untyped-call]
                        return False
                    pipe.multi()
                    pipe.set(key, json.dumps(record), ex=self.ttl_s)
                    pipe.expire(self._key(job_id, "request"), self.ttl_s)
                    if record["status"] in FINAL:
                        pipe.zrem(self.active_key, job_id)
                    else:
                        pipe.zadd(self.active_key, {job_id: time.time() + self.ttl_s}, xx=True)
                    pipe.execute()
                    return True
                except redis.WatchError:
                    continue

    def set_result(self, job_id: str, result: Record) -> bool:
        key = self._key(job_id, "result")
        return bool(self.redis.set(key, json.dumps(result), nx=True, ex=self.ttl_s))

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
    """Records as files under ``root/jobs/<id>/``, updated under an fcntl lock.

    A full disk: a write that does not fit raises :class:`StorageFull` and leaves no partial
    file. ``create`` refuses a new job while less than ``min_free_bytes`` are free. The
    store holds back ``reserve_bytes`` in a ballast file (``root/.reserve``) that it deletes
    when a record's own update does not fit, so that a job whose result did not fit can
    still be recorded ``failed`` instead of staying ``running``; the ballast is laid again
    once the space is back.
    """

    def __init__(self, root: Path, ttl_s: int, min_free_bytes: int = 0,
                 reserve_bytes: int = 0) -> None:
        super().__init__(ttl_s)
        self.root = Path(root)
        self.min_free_bytes, self.reserve_bytes = min_free_bytes, reserve_bytes
        (self.root / "jobs").mkdir(parents=True, exist_ok=True)
        (self.root / "workers").mkdir(parents=True, exist_ok=True)
        (self.root / "active").mkdir(parents=True, exist_ok=True)
        (self.root / "keys").mkdir(parents=True, exist_ok=True)
        self.reserve = self.root / ".reserve"
        self._lay_reserve()

    @contextmanager
    def _space(self, what: Path) -> Iterator[None]:
        """Turn a full disk's OSError into StorageFull naming the file and the folder."""
        try:
            yield
        except StorageFull:
            raise
        except OSError as exc:
            if exc.errno not in FULL:
                raise
            raise StorageFull(exc.errno, f"no space to write {what.name} under {self.root}: "
                                         f"{exc.strerror}") from exc

    def _lay_reserve(self) -> None:
        """Write the ballast file if it is missing and there is room for it (and then some)."""
        if self.reserve_bytes <= 0 or self.reserve.exists():
            return
        try:
            if shutil.disk_usage(self.root).free < self.reserve_bytes + self.min_free_bytes:
                return
            tmp = self.reserve.with_name(f".reserve.{os.getpid()}.tmp")
            try:
                with open(tmp, "wb") as f:
                    os.posix_fallocate(f.fileno(), 0, self.reserve_bytes)  # blocks, not a hole
                os.replace(tmp, self.reserve)
            finally:
                tmp.unlink(missing_ok=True)
        except OSError:  # no room: the next create() refuses the job anyway
            pass

    def _release_reserve(self) -> bool:
        try:
            self.reserve.unlink()
            return True
        except FileNotFoundError:
            return False

    def _check_free(self) -> None:
        if self.min_free_bytes <= 0:
            return
        free = shutil.disk_usage(self.root).free
        if free < self.min_free_bytes:
            raise StorageFull(errno.ENOSPC, f"only {free / 2**20:.1f} MiB free under {self.root}"
                                            f" (at least {self.min_free_bytes / 2**20:.0f} MiB "
                                            "needed, RIDESAFE_MIN_FREE_BYTES); no new jobs")

    def _fail_full(self, job_id: str, exc: StorageFull) -> None:
        """Record the job failed because its output did not fit (the ballast makes room)."""
        self.transition(job_id, ACTIVE, status="failed",
                        error={"code": StorageFull.code, "message": str(exc.strerror),
                               "field": None})

    @staticmethod
    def _safe(name: str) -> str:
        if not name or "/" in name or name.startswith(".") or "\0" in name:
            raise ValueError(f"bad name {name!r}")
        return name

    def _dir(self, job_id: str) -> Path:
        return self.root / "jobs" / self._safe(job_id)

    def _create_once(self, path: Path, text: str) -> bool:
        """Write ``text`` to a new file; False if the file exists (atomic via a hard link)."""
        tmp = path.with_name(f".{path.name}.{os.getpid()}.{time.monotonic_ns()}.tmp")
        try:
            with self._space(path):
                tmp.write_text(text)
                os.link(tmp, path)
            return True
        except FileExistsError:
            return False
        finally:
            tmp.unlink(missing_ok=True)

    def _write(self, path: Path, data: Any) -> None:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.{time.monotonic_ns()}.tmp")
        try:
            with self._space(path):
                tmp.write_text(json.dumps(data))
                os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)

    def _write_small(self, path: Path, data: Any) -> None:
        """A record's or heartbeat's update: on a full disk, once more after the ballast is
        deleted."""
        try:
            self._write(path, data)
        except StorageFull:
            if not self._release_reserve():
                raise
            self._write(path, data)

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

    def create(self, record: Record, limit: int = 0) -> bool:
        self._purge_expired()
        self._check_free()
        self._lay_reserve()
        marker = self.root / "active" / self._safe(record["id"])
        with self._space(marker):
            marker.touch()
        try:
            if limit > 0 and len(self.active_ids()) > limit:  # reserve, then check: never over
                marker.unlink()
                return False
            folder = self._dir(record["id"])
            with self._space(folder):
                (folder / "units").mkdir(parents=True, exist_ok=True)
            record = dict(record)
            self._write(folder / "request.json", record.pop("request", None))
            self._write(folder / "record.json", record)
        except BaseException:
            marker.unlink(missing_ok=True)  # no active entry without its record
            raise
        return True

    def request(self, job_id: str) -> Any:
        if self.get(job_id) is None:
            return None
        try:
            return json.loads((self._dir(job_id) / "request.json").read_text())
        except FileNotFoundError:  # a record written before requests were kept apart
            return (self.get(job_id) or {}).get("request")

    def active_ids(self) -> list[str]:
        return sorted(p.name for p in (self.root / "active").iterdir()
                      if not p.name.startswith("."))

    def is_active(self, job_id: str) -> bool:
        return (self.root / "active" / self._safe(job_id)).exists()

    def remember(self, name: str, value: str | None) -> str | None:
        path = self.root / "keys" / self._safe(name)
        if value is not None:
            self._create_once(path, value)
        try:
            return path.read_text()
        except FileNotFoundError:
            return None

    def last_beat(self, worker: str) -> float | None:
        try:
            return float((self.root / "workers" / self._safe(worker)).read_text())
        except (FileNotFoundError, ValueError):
            return None

    def get(self, job_id: str) -> Record | None:
        return self._read(self._dir(job_id) / "record.json")

    def transition(self, job_id: str, allowed: frozenset[str] | None,
                   expect: Record | None = None, **fields: Any) -> bool:
        if self.get(job_id) is None:
            return False
        with self._locked(job_id) as folder:
            record = advance(self._read(folder / "record.json"), allowed, expect, fields)
            if record is None:
                return False
            self._write_small(folder / "record.json", record)
            if record["status"] in FINAL:
                (self.root / "active" / job_id).unlink(missing_ok=True)
            return True

    def set_result(self, job_id: str, result: Record) -> bool:
        try:
            return self._create_once(self._dir(job_id) / "result.json", json.dumps(result))
        except StorageFull as exc:
            self._fail_full(job_id, exc)
            raise

    def get_result(self, job_id: str) -> Record | None:
        return self._read(self._dir(job_id) / "result.json")

    def add_unit(self, job_id: str, index: int, result: Record) -> int:
        units = self._dir(job_id) / "units"
        try:
            self._write(units / f"{index}.json", result)
        except StorageFull as exc:
            self._fail_full(job_id, exc)
            raise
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
        self._write_small(self.root / "workers" / worker, time.time())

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
                (self.root / "active" / folder.name).unlink(missing_ok=True)
        self.release_orphan_slots()

    def release_orphan_slots(self) -> int:
        """The slot file is made before the record (so a full queue is never overrun): a
        process killed between the two leaves a slot with no record, freed here once it is
        ORPHAN_SLOT_S old (at every submission and every reaper pass)."""
        now, freed = time.time(), 0
        for marker in (self.root / "active").iterdir():
            try:
                orphan = not (self.root / "jobs" / marker.name / "record.json").exists() and \
                    now - marker.stat().st_mtime > ORPHAN_SLOT_S
            except FileNotFoundError:
                continue
            if orphan and not marker.name.startswith("."):
                marker.unlink(missing_ok=True)
                freed += 1
        return freed


def store_from_settings(settings: Any, retry_s: float = 0.0) -> JobStore:
    """The store for the configured deployment (Redis, else files under data_dir)."""
    if settings.redis_url:
        return RedisJobStore(settings.redis_url, settings.result_expires_s, retry_s)
    return FileJobStore(settings.data_dir, settings.result_expires_s,
                        min_free_bytes=getattr(settings, "min_free_bytes", 0),
                        reserve_bytes=getattr(settings, "storage_reserve_bytes", 0))
