"""Wall time of a threshold search's sensitivity study (docs/model.md, "Uncertain inputs").

Usage::

    python bench/bench_sensitivity.py                  # the seed's study: pier 6, 350 km/h,
                                                       # 20 m, tornado + 64-sample band
    python bench/bench_sensitivity.py --quick          # the same study on a short, coarse line
    python bench/bench_sensitivity.py --processes 2 --method tornado --record
    python bench/bench_sensitivity.py --seed-study [--processes 1|2|both]

The full study is examples/threshold_search_sensitivity_pier6_350kmh_{tornado,sampled}.json
run in this process or on ``--processes`` worker processes (units side by side, as
:func:`solver.threshold.run_threshold_search`); it is about 26 + 65 full-line searches, so
run it on an idle machine (``nice``). ``--quick`` swaps in a 2-span line, a 30 m subgrade, a
60 m run and a coarse mesh (pier 2, tolerance 2 mm, 8 samples): minutes, for a check that the
study runs. ``--record`` writes the timings to bench/RESULTS_sensitivity.md.

``--seed-study`` runs the seed's study (both methods) THROUGH THE SERVICE: ``ridesafe serve
--workers N`` (the API and a Celery worker of N pool processes, the embedded broker in a
fresh data folder) is started for each process count, the tornado and then the sampled
request are submitted and polled to the end, and the wall time from submission to the
result, the searches, runs, tornado, band and governing criteria are written to
bench/sensitivity_study.json, to a marked block of bench/RESULTS.md and to the marked block
of docs/validation.md ("Sensitivity of the pier-6 threshold"), with the machine's load
average sampled while it ran. ``--processes both`` runs 2 processes first, then 1, and
gives the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solver.threshold import run_threshold_search  # noqa: E402

EXAMPLES = ROOT / "examples"
OUT = Path(__file__).with_name("RESULTS_sensitivity.md")
STUDY_JSON = Path(__file__).with_name("sensitivity_study.json")
SAVINGS_JSON = Path(__file__).with_name("sensitivity_savings.json")
SMOKE_JSON = Path(__file__).with_name("sensitivity_smoke.json")  # --seed-study --quick
RESULTS = Path(__file__).with_name("RESULTS.md")
VALIDATION = ROOT / "docs" / "validation.md"
BEGIN, END = "<!-- sensitivity-study:begin -->", "<!-- sensitivity-study:end -->"
HEADING = "## Sensitivity of the pier-6 threshold"
POLL_S = 5.0
# Why the seed study's --inputs are these eight (stated before the run):
INPUTS_WHY = ("Why these: the inputs the catalogue must hold by the study's request "
              "(fastener and CA-mortar stiffness, the soil moduli of the layered subgrade and "
              "of the transition fill, the soil's damping, the slice's 3D correction, the "
              "girder's EI, the bearings, the abutment-fill treatment, the primary and "
              "secondary suspension; the irregularity draw does not apply, the default profile "
              "is not random), and the primary damping (the car body is filtered by the "
              "suspension). Left out, for the study's cost on this machine: the track layers' "
              "damping, the girder's damping, the secondary damping, the wall friction "
              "coefficient and the separated springs (the hanging track cannot be integrated "
              "at the default step on this line: docs/model.md, Separated springs).")
QUICK_BASE = {  # the service tests' short line (tests/app/test_service.py), run over 60 m
    "line": {"bridge": {"spans": 2, "span_length_m": 32}, "transition": {"length_m": 20},
             "subgrade_length_m": 30},
    "run": {"distance_m": 60},
    "solver": {"dt_s": 5e-4, "soil_element_size_m": 2.0, "girder_element_length_m": 4.0},
}


def request(method: str, quick: bool) -> dict[str, Any]:
    body = json.loads((EXAMPLES / f"threshold_search_sensitivity_pier6_350kmh_{method}.json")
                      .read_text())
    if quick:
        body = {**body, "base": QUICK_BASE, "settlements": [{"kind": "pier", "pier": 2}],
                "tolerance_mm": 2.0}
        if method == "sampled":
            body["sensitivity"] = {**body["sensitivity"], "samples": 8}
    return body


def measure(method: str, quick: bool, processes: int) -> dict[str, Any]:
    started = time.perf_counter()
    out = run_threshold_search(request(method, quick), processes=processes)
    wall = time.perf_counter() - started
    (row,) = out["rows"]
    sens = row["sensitivity"]
    summary: dict[str, Any] = {
        "method": method, "quick": quick, "processes": processes, "wall_s": round(wall, 1),
        "searches": out["units_planned"], "runs": out["runs"],
        "threshold_mm": row["threshold_mm"], "governing": row["governing"]}
    if method == "tornado":
        summary["tornado"] = [(t["parameter"], t["threshold_low_mm"], t["threshold_high_mm"])
                              for t in sens["tornado"]]
    else:
        summary["band_mm"] = sens["band_mm"]
    return summary


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Service:
    """``ridesafe serve --workers processes`` as a plain process group of its own, on a
    free port, with the embedded broker in a fresh data folder (no shared state)."""

    def __init__(self, processes: int, folder: str) -> None:
        self.port = free_port()
        env = {**os.environ, "PYTHONPATH": str(ROOT), "RIDESAFE_DATA_DIR": folder,
               "OPENBLAS_NUM_THREADS": "1"}
        for name in ("RIDESAFE_REDIS_URL", "RIDESAFE_API_KEYS"):
            env.pop(name, None)
        self.log = open(Path(folder) / "serve.log", "wb")  # noqa: SIM115 (closed in stop)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "serve", "--port", str(self.port),
             "--workers", str(processes)], cwd=ROOT, env=env, stdout=self.log,
            stderr=subprocess.STDOUT, start_new_session=True)
        self.url = f"http://127.0.0.1:{self.port}"

    def ready(self, client: Any, timeout_s: float = 180.0) -> None:
        started = time.monotonic()
        while time.monotonic() - started < timeout_s:
            if self.proc.poll() is not None:
                raise RuntimeError(f"ridesafe serve exited with {self.proc.returncode}")
            try:
                client.ready()
                return
            except Exception:  # not up yet (connection refused, 503 until a worker beats)
                time.sleep(1.0)
        raise RuntimeError(f"the service was not ready after {timeout_s:g} s")

    def stop(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)
        except ProcessLookupError:
            pass
        self.log.close()


def sample_load(loads: list[float], stop: threading.Event, every_s: float = 10.0) -> None:
    """Append the 1-minute load average every ``every_s`` until ``stop``."""
    while not stop.wait(every_s):
        loads.append(os.getloadavg()[0])


def study_summary(method: str, out: dict[str, Any]) -> dict[str, Any]:
    """What the study's record keeps of a threshold-search result."""
    (row,) = out["rows"]
    sens = row["sensitivity"]
    summary: dict[str, Any] = {
        "searches": out["units_planned"], "searches_done": out["units_done"],
        "runs": out.get("evaluations"), "nominal_done": bool(row["complete"]),
        "threshold_mm": row["threshold_mm"], "governing": row["governing"],
        "thresholds_by_index": row.get("thresholds_by_index"),
        "nominal_points": [[p["amplitude_mm"], p["safe"]] for p in
                           sorted(row.get("evaluated", []), key=lambda p: p["order"])],
        "complete": sens["complete"], "censored": sens["censored"]}
    if method == "tornado":
        summary["tornado"] = sens["tornado"]
    else:
        summary["band_mm"] = sens["band_mm"]
        summary["samples"] = sens["samples"]
    return summary


def smoke_request(method: str) -> dict[str, Any]:
    """--seed-study --quick: the quick line, two inputs, four samples (a check of the path)."""
    body = request(method, quick=True)
    body["sensitivity"] = {**body["sensitivity"], "parameters": ["secondary_stiffness",
                                                                 "primary_damping"]}
    if method == "sampled":
        body["sensitivity"]["samples"] = 4
    return body


def study_on_service(processes: int, quick: bool = False,
                     methods: tuple[str, ...] = ("tornado", "sampled"),
                     done: Any = None, inputs: list[str] | None = None) -> dict[str, Any]:
    """The seed's study (tornado, then sampled) through a fresh service on ``processes``
    (``quick``: :func:`smoke_request`'s); ``done(record)`` after each method; ``inputs``:
    the catalogue inputs varied (default: every one that applies)."""
    from app.client import RideSafeClient

    record: dict[str, Any] = {"processes": processes, "methods": {}}
    with tempfile.TemporaryDirectory() as folder:
        service = Service(processes, folder)
        try:
            with RideSafeClient(service.url, timeout=60.0) as client:
                service.ready(client)
                for method in methods:
                    loads: list[float] = []
                    started = time.perf_counter()
                    body = smoke_request(method) if quick else request(method, quick=False)
                    if inputs:
                        body["sensitivity"] = {**body["sensitivity"], "parameters": inputs}
                    job = client.submit_threshold_search(body)

                    def seen(fraction: float, method: str = method, t0: float = started,
                             loads: list[float] = loads) -> None:
                        loads.append(os.getloadavg()[0])
                        print(f"  {processes} proc {method}: {100 * fraction:5.1f} % after "
                              f"{time.perf_counter() - t0:7.1f} s, load {loads[-1]:.1f}",
                              flush=True)

                    stop = threading.Event()
                    sampler = threading.Thread(target=sample_load, args=(loads, stop),
                                               daemon=True)
                    sampler.start()
                    try:
                        client.wait(job, progress=seen, poll_s=POLL_S)
                    finally:
                        stop.set()
                    wall = time.perf_counter() - started
                    loads.append(os.getloadavg()[0])
                    out = client.result(job, kind="threshold")
                    record["methods"][method] = {
                        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
                        "inputs": inputs or "all that apply",
                        "wall_s": round(wall, 1),
                        "load_1min_mean": round(sum(loads) / len(loads), 2),
                        "load_1min_max": round(max(loads), 2), **study_summary(method, out)}
                    print(json.dumps({"processes": processes, "method": method,
                                      "wall_s": round(wall, 1)}), flush=True)
                    if done is not None:
                        done(record)
        finally:
            service.stop()
    return record


def _mm(value: float | None, bound: float) -> str:
    return f"> {bound:g}" if value is None else f"{value:.2f}"


def _value(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def study_block(study: dict[str, Any]) -> str:
    """The Markdown of the study (docs/validation.md and bench/RESULTS.md)."""
    runs = sorted(study["runs"], key=lambda r: -r["processes"])
    bound = float(json.loads((EXAMPLES / "threshold_search_sensitivity_pier6_350kmh_tornado"
                                          ".json").read_text())["max_amplitude_mm"])

    def first(method: str) -> dict[str, Any] | None:
        return next((r["methods"][method] for r in runs if method in r["methods"]), None)

    torn, samp = first("tornado"), first("sampled")
    chosen = next((m["inputs"] for r in runs for m in r["methods"].values()
                   if isinstance(m.get("inputs"), list)), None)
    varied = ("every catalogue input that applies (the irregularity draw does not: the "
              "default profile is not random)") if chosen is None else (
        f"{len(chosen)} catalogue inputs (`--inputs`), chosen before the run: " + ", ".join(
            f"`{n}`" for n in chosen) + ". " + INPUTS_WHY)
    lines = [
        f"Measured by `python bench/bench_sensitivity.py --seed-study --processes N"
        f"{'' if chosen is None else ' --inputs ...'}` through "
        "the service (`ridesafe serve --workers N`: the API and one Celery worker of N pool "
        "processes, the embedded broker; every variation a unit of work). The request: "
        "examples/threshold_search_sensitivity_pier6_350kmh_{tornado,sampled}.json (pier 6, "
        "350 km/h, 20 m transition, the default line and CRH380A, tolerance 0.5 mm, bound "
        f"{bound:g} mm). The tornado varies {varied} Each input is set to its low and to its "
        "high end (docs/model.md, uncertain inputs); the band is a Latin hypercube of 64 "
        "samples over the same inputs (seed 0). A threshold not reached below the bound counts "
        "at it in the swings and percentiles."]
    ref = torn or samp
    if ref is not None and ref.get("nominal_done", True):
        lines += ["", f"Threshold of the nominal model: **{_mm(ref['threshold_mm'], bound)} mm**, "
                  f"governed by `{ref['governing']}`; each criterion's own threshold: "
                  + ", ".join(f"`{k}` {_mm(v, bound)} mm"
                              for k, v in (ref.get("thresholds_by_index") or {}).items()) + "."]
    if ref is not None and ref.get("nominal_points"):
        pts = ref["nominal_points"]
        lines += ["", f"The nominal search ran {len(pts)} points, in order (mm, safe or not): "
                  + ", ".join(f"{a:.2f} {'safe' if ok else 'unsafe'}" for a, ok in pts)
                  + ". Each pair after the anchors (0 mm, the bound) is a forecast crossing "
                  "± tolerance/2; a pair that misses costs a round of two runs."]
    for name, m in (("tornado", torn), ("band", samp)):
        pts = (m or {}).get("nominal_points") or []
        if m is not None and pts and m.get("runs") and m.get("searches_done"):
            variants = m["searches_done"] - 1
            if variants > 0:
                lines += ["", f"The {name}'s {variants} variant searches ran "
                          f"{m['runs'] - len(pts)} points ({(m['runs'] - len(pts)) / variants:.1f}"
                          " a search, the nominal's " + str(len(pts)) + "), each started at the "
                          "middle of the nominal's final bracket: 0 mm and the pair around it, "
                          "then forecasts from runs near the crossing (docs/model.md, two "
                          "stages)."]
    if torn is not None:
        lines += ["", f"Tornado ({len(torn['tornado'])} inputs, sorted by swing):", "",
                  "| input | low | high | threshold at low mm | at high mm | swing mm | "
                  "governing at low / high |", "|---|---|---|---|---|---|---|"]
        for t in torn["tornado"]:
            swing = "" if t["swing_mm"] is None else f"{t['swing_mm']:.2f}"
            ends = [_mm(t[f"threshold_{e}_mm"], bound) if t.get(f"governing_{e}") is not None
                    or t[f"threshold_{e}_mm"] is not None else "not run" for e in ("low", "high")]
            lines.append(f"| `{t['parameter']}` | {_value(t['low_value'])} | "
                         f"{_value(t['high_value'])} | {ends[0]} | {ends[1]} | {swing} | "
                         f"{t.get('governing_low')} / {t.get('governing_high')} |")
    if torn is not None:
        lines += ["", "A swing under the tolerance (0.5 mm) is not resolved: a variant that moves "
                  "the crossing by less reports the safe end of a pair around the nominal's "
                  "crossing, which may be below the nominal's own reported threshold (the safe "
                  "end of its bracket) by up to the tolerance; its swing reads 0."]
    if samp is not None and samp["band_mm"]:
        band = samp["band_mm"]
        lines += ["", f"Band over the {len(samp['samples'])} samples: p5 **{band['p5']:.2f}**, "
                  f"p50 **{band['p50']:.2f}**, p95 **{band['p95']:.2f}** mm "
                  f"({samp['censored']} with no threshold below {bound:g} mm). Governing "
                  "limit over the samples: " + ", ".join(
                      f"`{k}` {n}" for k, n in Counter(
                          x.get("governing") for x in samp["samples"]).most_common()) + "."]
    lines += ["", "| processes | study | measured | searches | runs | wall s | "
              "load avg (1 min) mean / max |", "|---|---|---|---|---|---|---|"]
    for rec in runs:
        for method, m in rec["methods"].items():
            searches = m["searches"] if not m.get("partial") else f"{m['partial']}"
            lines.append(f"| {rec['processes']} | {method} | {m['date']} | {searches} | "
                         f"{m['runs']} | {m['wall_s']} ({m['wall_s'] / 60:.1f} min) | "
                         f"{m['load_1min_mean']} / {m['load_1min_max']} |")
        if len(rec["methods"]) > 1:
            total = sum(m["wall_s"] for m in rec["methods"].values())
            lines.append(f"| {rec['processes']} | **both** | | "
                         f"{sum(m['searches'] for m in rec['methods'].values())} | "
                         f"{sum(m['runs'] or 0 for m in rec['methods'].values())} | "
                         f"**{total:.1f}** ({total / 60:.1f} min) | |")
    by = {r["processes"]: r["methods"] for r in runs}
    if 1 in by and 2 in by:
        for method in ("tornado", "sampled"):
            if method in by[1] and method in by[2]:
                lines += ["", f"Wall time on 1 process / on 2 ({method}): "
                          f"**{by[1][method]['wall_s'] / by[2][method]['wall_s']:.2f}x**."]
    for rec in runs:
        for method, m in rec["methods"].items():
            if m.get("partial"):
                done_n = m.get("searches_done", 0)
                rate = (f" At that rate its {m['searches']} searches would take about "
                        f"{m['searches'] * m['wall_s'] / done_n / 60:.0f} min on "
                        f"{rec['processes']} processes at this load.") if done_n else ""
                lines += ["", f"**Not complete** ({method}, {rec['processes']} processes): "
                          f"{m['partial']} when it was read (`--from-store`); a search not yet "
                          f"stored shows as not run.{rate}"]
    two = by.get(2, {})
    if "tornado" in two and "sampled" not in two and two["tornado"].get("searches_done", 1):
        per = two["tornado"]["wall_s"] / max(1, two["tornado"].get(
            "searches_done", two["tornado"]["searches"]))
        lines += ["", f"The 64-sample band was not run: at the tornado's rate on 2 processes "
                  f"({per:.0f} s a search at load {two['tornado']['load_1min_mean']}), its 65 "
                  f"searches would take about {65 * per / 60:.0f} min on this machine."]
    if SMOKE_JSON.exists():
        sm = {r["processes"]: r["methods"] for r in json.loads(SMOKE_JSON.read_text())["runs"]}
        if 1 in sm and 2 in sm:
            walls = {n: sum(m["wall_s"] for m in sm[n].values()) for n in (1, 2)}
            lines += ["", "1 against 2 processes through the service, side by side in one "
                      "bench run, on the small study of `--seed-study --quick --processes both` "
                      "(the quick line, two inputs, four samples: "
                      f"{sum(m['searches'] for m in sm[2].values())} searches): "
                      f"{walls[1]:.1f} s on 1 process, {walls[2]:.1f} s on 2, "
                      f"**{walls[1] / walls[2]:.2f}x** "
                      f"(load {sm[2]['tornado']['load_1min_mean']} / "
                      f"{sm[1]['tornado']['load_1min_mean']} during the 2- / 1-process runs)."]
    if SAVINGS_JSON.exists():
        sv = json.loads(SAVINGS_JSON.read_text())
        fewer = sv["every_limit"]["runs"] / sv["first_crossing"]["runs"]
        lines += ["", "A variant's search ends at its first crossing (the study needs its "
                  "threshold, not each limit's own): measured side by side by `--savings` "
                  f"({sv.get('date', '')}) on the quick line's tornado over three inputs "
                  f"({sv['searches']} searches, one process): {sv['every_limit']['runs']} runs "
                  f"refining every limit, {sv['first_crossing']['runs']} with the variants' "
                  f"first crossing only (**{fewer:.2f}x** fewer runs), the same threshold and "
                  "governing limit for every search: "
                  f"{sv['same_thresholds']}. Wall {sv['every_limit']['wall_s']} s against "
                  f"{sv['first_crossing']['wall_s']} s at load {sv['load'][0]}; the load "
                  "changed between the two halves, so the run count is the measure."]
    loads = [float(m["load_1min_mean"]) for r in runs for m in r["methods"].values()
             if isinstance(m.get("load_1min_mean"), (int, float))]
    quiet = bool(loads) and max(loads) <= 1.2 * (os.cpu_count() or 2)
    lines += ["", f"Target: 15 min on 2 worker processes. The machine has {os.cpu_count()} "
              "cores shared with other work; " + (
                  "it was otherwise idle while these ran (load average above: about the "
                  "worker processes' own)." if quiet else
                  "it was loaded while some of these ran (load average above; 2 is the two "
                  "cores busy): those wall times are a loaded machine's, and a ratio of two "
                  "runs at different loads is not a clean speed-up.")
              + " Runs: the points the searches evaluated (simulations)."]
    return "\n".join(lines)


def put_block(path: Path, block: str, heading: str | None,
              markers: tuple[str, str] = (BEGIN, END)) -> None:
    """Write ``block`` between the markers of ``path`` (appended, under ``heading``, when
    the markers are absent); nothing else of the file changes."""
    begin, end = markers
    text = path.read_text() if path.exists() else ""
    marked = f"{begin}\n{block}\n{end}"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        text = head + marked + rest.split(end, 1)[1]
    else:
        lead = "" if text.endswith("\n\n") or not text else ("\n" if text.endswith("\n")
                                                             else "\n\n")
        text += lead + (f"{heading}\n\n" if heading else "") + marked + "\n"
    path.write_text(text)


def write_blocks(study: dict[str, Any]) -> None:
    block = study_block(study)
    put_block(VALIDATION, block, HEADING)
    put_block(RESULTS, block, "## Sensitivity study of the seed's pier-6 threshold (issue 16)")
    print(block, flush=True)


def seed_study(which: str, quick: bool = False,
               methods: tuple[str, ...] = ("tornado", "sampled"),
               inputs: list[str] | None = None) -> None:
    """The study on each process count, written after each method (``quick``: the smoke
    study, printed, not written). What an earlier run measured on another process count
    or method stays in bench/sensitivity_study.json and the blocks."""
    counts = {"1": [1], "2": [2], "both": [2, 1]}[which]
    old = {}
    if not quick and STUDY_JSON.exists():
        old = {r["processes"]: r for r in json.loads(STUDY_JSON.read_text())["runs"]}

    def write(record: dict[str, Any]) -> None:
        if quick:
            return
        kept = old.get(record["processes"], {"methods": {}})["methods"]
        old[record["processes"]] = {**record, "methods": {**kept, **record["methods"]}}
        study = {"runs": sorted(old.values(), key=lambda r: -r["processes"])}
        STUDY_JSON.write_text(json.dumps(study, indent=1) + "\n")
        write_blocks(study)

    smoke = []
    for n in counts:
        print(f"seed study on {n} worker process(es) through the service", flush=True)
        record = study_on_service(n, quick, methods, write, inputs)
        if quick:
            smoke.append({"processes": n, "methods": {
                m: {k: r[k] for k in ("date", "wall_s", "load_1min_mean", "searches", "runs")}
                for m, r in record["methods"].items()}})
            print(json.dumps(smoke[-1]))
    if quick:
        SMOKE_JSON.write_text(json.dumps({"runs": smoke}, indent=1) + "\n")


def from_store(folder: Path, processes: int, inputs: list[str] | None,
               note: str = "") -> None:
    """Record what a study still running (or stopped) has stored: every search stored in the
    service's data folder ``folder`` is combined (:func:`solver.threshold.combine` takes
    any subset) and written as a partial record, its wall time up to the newest stored
    search. Read only: the folder is not changed."""
    from solver.threshold import combine

    for job in sorted((folder / "jobs").iterdir()):
        spec = json.loads((job / "request.json").read_text())
        record = json.loads((job / "record.json").read_text())
        files = sorted((job / "units").glob("*.json"))
        method = "tornado" if spec["sensitivity"]["method"] == "one_at_a_time" else "sampled"
        out = combine(spec, [json.loads(f.read_text()) for f in files])
        newest = max((f.stat().st_mtime for f in files), default=record["created_at"])
        wall = newest - float(record["created_at"])
        rec = {"processes": processes, "methods": {method: {
            "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"), "inputs": inputs or
            "all that apply", "partial": f"{len(files)} of {out['units_planned']} searches "
                                         f"stored after {wall:.0f} s"
                                         + (f" ({note})" if note else ""),
            "wall_s": round(wall, 1), "load_1min_mean": f"{os.getloadavg()[0]:.1f} when read",
            "load_1min_max": None, **study_summary(method, out)}}}
        old = json.loads(STUDY_JSON.read_text()) if STUDY_JSON.exists() else {"runs": []}
        runs = [r for r in old["runs"] if r["processes"] != processes] + [rec]
        study = {"runs": runs}
        STUDY_JSON.write_text(json.dumps(study, indent=1) + "\n")
        write_blocks(study)


def savings() -> dict[str, Any]:
    """Side by side, in this process: the quick line's tornado over three inputs with the
    variants' searches as planned (first crossing only) and with each limit's own refined
    as the request's (the plan before), the same units otherwise."""
    from solver.threshold import plan_units, run_unit

    body = request("tornado", quick=True)
    body["sensitivity"] = {**body["sensitivity"], "parameters": [
        "secondary_stiffness", "primary_stiffness", "primary_damping"]}
    planned = plan_units(body)
    before = [{**u, "searches": [{**s, "search": {k: v for k, v in s["search"].items()
                                                   if k != "criteria"}}
                                 for s in u["searches"]]} for u in planned]
    out: dict[str, Any] = {"searches": sum(len(u["searches"]) for u in planned)}
    results = {}
    for name, units in (("every_limit", before), ("first_crossing", planned)):
        started = time.perf_counter()
        done = [run_unit(u) for u in units]
        out[name] = {"wall_s": round(time.perf_counter() - started, 1),
                     "runs": sum(r["runs"] for r in done)}
        results[name] = {r["index"]: (r["threshold_mm"], r["governing"])
                         for res in done for r in res["results"]}
    out["same_thresholds"] = results["every_limit"] == results["first_crossing"]
    out["ratio"] = round(out["every_limit"]["wall_s"] / out["first_crossing"]["wall_s"], 2)
    out["load"] = [round(x, 1) for x in os.getloadavg()]
    return out


def _exit_on_sigterm(signum: int, frame: Any) -> None:
    """SIGTERM as an exit, so the ``finally`` that stops the service's process group runs
    (a killed bench left ``ridesafe serve`` running, which restarts its worker)."""
    raise SystemExit(128 + signum)


def main() -> None:
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--processes", default="1",
                        help="worker processes: a number; with --seed-study 1, 2 or both")
    parser.add_argument("--seed-study", action="store_true",
                        help="the seed's full study through the service (module docstring)")
    parser.add_argument("--method", choices=("tornado", "sampled", "both"), default="both")
    parser.add_argument("--record", action="store_true")
    parser.add_argument("--inputs", default=None,
                        help="--seed-study: the inputs varied, comma-separated (default: all)")
    parser.add_argument("--from-store", type=Path, default=None,
                        help="record a study cut short from its service data folder")
    parser.add_argument("--note", default="", help="--from-store: a note on the run")
    parser.add_argument("--rewrite", action="store_true",
                        help="rewrite the marked blocks from bench/sensitivity_study.json")
    parser.add_argument("--savings", action="store_true",
                        help="variants' first-crossing searches vs every limit's, side by side")
    args = parser.parse_args()
    methods = ("tornado", "sampled") if args.method == "both" else (args.method,)
    if args.savings:
        out = {"date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"), **savings()}
        SAVINGS_JSON.write_text(json.dumps(out) + "\n")
        print(json.dumps(out))
        return
    if args.from_store is not None:
        from_store(args.from_store, int(args.processes),
                   args.inputs.split(",") if args.inputs else None, args.note)
        return
    if args.rewrite:
        write_blocks(json.loads(STUDY_JSON.read_text()))
        return
    if args.seed_study:
        if args.processes not in ("1", "2", "both"):
            parser.error("--seed-study takes --processes 1, 2 or both")
        seed_study(args.processes, args.quick, methods,
                   args.inputs.split(",") if args.inputs else None)
        return
    args.processes = int(args.processes)
    results = [measure(m, args.quick, args.processes) for m in methods]
    for r in results:
        print(json.dumps(r))
    if args.record:
        when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
        load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
        lines = [f"# Threshold sensitivity ({when})", "",
                 f"Machine load average (1, 5, 15 min) at the end: {load}; a quick study is "
                 "the short coarse line of --quick, not the seed's.", "",
                 "| study | quick | processes | searches | runs | wall s | threshold mm |",
                 "|---|---|---|---|---|---|---|"]
        lines += [f"| {r['method']} | {r['quick']} | {r['processes']} | {r['searches']} | "
                  f"{r['runs']} | {r['wall_s']} | {r['threshold_mm']} |" for r in results]
        OUT.write_text("\n".join(lines) + "\n\n```\n" + "\n".join(map(json.dumps, results))
                       + "\n```\n")


if __name__ == "__main__":
    main()
