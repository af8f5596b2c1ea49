"""``ridesafe submit --wait`` / ``status`` / ``result`` / ``cancel`` against the service,
in a pseudo-terminal where a person would see them: the progress bar (job id, state,
ETA), line-based output when piped, and the hints on connection refused and on 401."""

from __future__ import annotations

import io
import json
import os
import re
import select
import subprocess
import sys
import time

import pytest

from app.cli import JobProgress, clock
from tests.conftest import free_port

SMALL = {"speed_kmh": 300,
         "line": {"bridge": {"spans": 2}, "subgrade_length_m": 30},
         "settlement": {"kind": "pier", "pier": 3, "amplitude_mm": 5},
         "run": {"distance_m": 120},
         # 1e-4 s: about 1.2 s of compute, so the CLI's 0.5 s polls see it running (at 5e-4 s
         # it took 0.4 s and went from queued to succeeded between two polls)
         "solver": {"dt_s": 1e-4, "soil_element_size_m": 2.0, "girder_element_length_m": 4.0},
         "outputs": {"decimate": 5}}
CLI = [sys.executable, "-m", "app.cli"]


def in_pty(args: list[str], env: dict[str, str], timeout_s: float = 180) -> tuple[int, str]:
    """Run ``args`` with stdin, stdout and stderr on a pseudo-terminal: (exit code, output)."""
    master, slave = os.openpty()
    proc = subprocess.Popen(args, stdin=slave, stdout=slave, stderr=slave, env=env,
                            close_fds=True)
    os.close(slave)
    out, deadline = b"", time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    chunk = os.read(master, 65536)
                except OSError:  # EIO: the child closed the terminal
                    break
                if not chunk:
                    break
                out += chunk
            elif proc.poll() is not None:
                break
        else:
            proc.kill()
            pytest.fail(f"{args} still running after {timeout_s} s: {out[-500:]!r}")
    finally:
        os.close(master)
    return proc.wait(10), out.decode(errors="replace")


class Screen(io.StringIO):
    def isatty(self) -> bool:
        return True


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_the_bar_names_the_job_state_and_eta_on_a_terminal():
    screen, now = Screen(), Clock()
    bar = JobProgress("0123456789abcdef" * 2, screen, now=now)
    bar({"status": "queued", "progress": 0.0})
    bar({"status": "running", "progress": 0.1})
    now.t += 20.0
    bar({"status": "running", "progress": 0.5})  # 0.4 in 20 s: 0.5 left, 25 s
    now.t += 25.0
    bar({"status": "succeeded", "progress": 1.0})
    frames = screen.getvalue().split("\r")[1:]
    assert frames[0].startswith("job 01234567  queued    [------------------------]   0.0%")
    assert frames[2] == "job 01234567  running   [############------------]  50.0%  ETA 0:25\x1b[K"
    assert frames[3].startswith("job 01234567  succeeded [########################] 100.0%")
    assert screen.getvalue().endswith("\n") and "ETA" not in frames[3]


def test_piped_output_is_plain_lines_at_state_changes_and_quarters():
    pipe, now = io.StringIO(), Clock()
    bar = JobProgress("abc", pipe, now=now)
    for p in (0.0, 0.05, 0.1, 0.2, 0.3, 0.45, 0.55, 0.8):
        bar({"status": "running", "progress": p})
        now.t += 10.0
    bar({"status": "succeeded", "progress": 1.0})
    lines = pipe.getvalue().splitlines()
    assert "\r" not in pipe.getvalue() and "\x1b" not in pipe.getvalue()
    assert [line.split(",")[0] for line in lines] == [
        "job abc running 0%", "job abc running 30%", "job abc running 55%",
        "job abc running 80%", "job abc succeeded 100%"]
    assert lines[1] == "job abc running 30%, ETA 1:33"  # 0.3 in 40 s: 0.7 left in 93 s


def test_clock():
    assert [clock(s) for s in (0, 59.6, 61, 3725)] == ["0:00", "1:00", "1:01", "1:02:05"]


@pytest.mark.integration
def test_connection_refused_says_to_start_the_service_or_check_the_url(tmp_path):
    url = f"http://127.0.0.1:{free_port()}"
    request = tmp_path / "s.json"
    request.write_text(json.dumps(SMALL))
    for args in (["submit", str(request), "--wait"], ["status", "0" * 32]):
        code, out = in_pty([*CLI, *args, "--url", url], dict(os.environ), timeout_s=60)
        assert code == 1, out
        assert "connection refused" in out and "ridesafe serve" in out and "--url" in out, out
        assert url in out and "Errno" not in out


@pytest.mark.integration
def test_a_401_says_how_to_give_the_api_key(make_processes):
    procs = make_processes("embedded", RIDESAFE_API_KEYS="k-right")
    url = procs.api()
    env = {k: v for k, v in procs.env.items() if k != "RIDESAFE_API_KEY"}
    code, out = in_pty([*CLI, "status", "0" * 32, "--url", url], env, timeout_s=60)
    assert code == 1 and "--api-key" in out and "RIDESAFE_API_KEY" in out and "401" in out, out
    code, out = in_pty([*CLI, "status", "0" * 32, "--url", url],
                       {**env, "RIDESAFE_API_KEY": "k-right"}, timeout_s=60)
    assert code == 1 and "404" in out and "--api-key" not in out, out  # the key works


@pytest.mark.integration
def test_submit_wait_draws_the_bar_then_status_result_cancel(make_processes, tmp_path):
    procs = make_processes("embedded")
    procs.worker()
    url = procs.api()
    procs.wait_until_ready(url)
    request = tmp_path / "s.json"
    request.write_text(json.dumps(SMALL))
    out_json = tmp_path / "out.json"
    code, screen = in_pty([*CLI, "submit", str(request), "--wait", "--url", url,
                           "-o", str(out_json)], procs.env)
    assert code == 0, screen
    frames = [f for f in screen.split("\r") if f.startswith("job ")]
    job = re.match(r"job ([0-9a-f]{8}) ", frames[0]).group(1)
    running = [f for f in frames if " running " in f]
    assert running, frames
    # the ETA needs progress between two polls while running (a fast job on a loaded machine
    # may show one running frame only; test_the_bar_names_the_job_state_and_eta_on_a_terminal
    # checks the figure with a clock of its own): every later frame that moved has one
    first = float(re.search(r"([0-9.]+)%", running[0]).group(1))
    moved = [f for f in running[1:] if float(re.search(r"([0-9.]+)%", f).group(1)) > first]
    assert all("ETA " in f for f in moved), frames
    assert "succeeded [########################] 100.0%" in frames[-1]
    result = json.loads(out_json.read_text())
    assert result["summary"]["governing"]

    # piped: plain lines, no bar
    piped = subprocess.run([*CLI, "submit", str(request), "--wait", "--url", url],
                           env=procs.env, capture_output=True, text=True, timeout=180)
    assert piped.returncode == 0, piped.stderr
    assert "\r" not in piped.stderr and "[#" not in piped.stderr
    lines = piped.stderr.splitlines()
    assert lines[-1].endswith("succeeded 100%") and lines[0].startswith("job ")
    assert piped.stdout.startswith("verdict: ")
    full_id = lines[-1].split()[1]
    assert re.fullmatch(r"[0-9a-f]{32}", full_id)

    def cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([*CLI, *args, "--url", url], env=procs.env, capture_output=True,
                              text=True, timeout=60)

    status = cli("status", full_id)
    assert status.returncode == 0 and status.stdout.split()[:4] == [
        full_id, "simulation", "succeeded", "100%"]
    fetched = tmp_path / "again.json"
    assert cli("result", full_id, "-o", str(fetched)).returncode == 0
    assert json.loads(fetched.read_text())["summary"] == json.loads(
        subprocess.run([*CLI, "result", full_id, "--url", url, "-o", "/dev/stdout"],
                       env=procs.env, capture_output=True, text=True, timeout=60).stdout
    )["summary"]
    summary = cli("result", full_id)
    assert summary.stdout.startswith("verdict: ")
    # a queued job is cancelled (a second submission, not waited for)
    queued = cli("submit", str(request))
    job_id = queued.stdout.strip()
    cancelled = cli("cancel", job_id)
    assert cancelled.returncode == 0 and cancelled.stdout.split()[2] in ("cancelled",
                                                                         "succeeded")
    # the report of the finished job, as a PDF and as HTML
    pdf, page = tmp_path / "report.pdf", tmp_path / "report.html"
    assert cli("report", full_id, "-o", str(pdf)).returncode == 0
    assert pdf.read_bytes().startswith(b"%PDF")
    assert cli("report", full_id, "-o", str(page)).returncode == 0
    assert 'id="verdict">' in page.read_text() and "<svg" in page.read_text()
    unknown = cli("status", "f" * 32)
    assert unknown.returncode == 1 and "404" in unknown.stderr
    assert job != full_id[:8]  # two submissions, two jobs
