"""What-if sliders: preview runs whose verdict follows the sliders, and a full run on demand.

In headless chromium against the real service (embedded): on a coarse short line (pier 2
of two spans settled), moving a slider submits a preview (``solver.fidelity = "preview"``,
no time histories) with the slider's value; the verdict shown is the newest one's, with
its fidelity; a preview superseded while it runs is cancelled; "Run full" puts the values
into the form and submits a full run to the job list.
"""

from __future__ import annotations

import json

import pytest

from tests.browser.test_dashboard_verdict import SCENARIO as VERDICT_SCENARIO

pytestmark = [
    pytest.mark.browser,
    pytest.mark.integration,
    pytest.mark.parametrize("service", ["embedded"], indirect=True),
]

# the verdict test's coarse short line (runs of seconds), its run over the settled pier
SCENARIO = {**VERDICT_SCENARIO, "run": {"distance_m": 30.0, "start_m": 20.0},
            "speed_kmh": 352}  # off the slider's 5 km/h grid: kept as it is


def _slide(page, key: str, value: float) -> None:
    page.evaluate("""([k, v]) => { const el = document.querySelector(`input[data-whatif="${k}"]`);
                                   el.value = v; el.dispatchEvent(new Event('input')); }""",
                  [key, value])


def _posted(requests: list, method: str = "POST") -> list[dict]:
    return [json.loads(r.post_data) if method == "POST" else r.url for r in requests
            if r.method == method and "/v1/simulations" in r.url]


def test_sliders_drive_preview_verdicts_and_a_full_run(dashboard):
    page = dashboard.page
    requests: list = []
    page.on("request", requests.append)
    dashboard.open("?poll_ms=100")
    dashboard.load_request("simulation", SCENARIO)
    # the sliders take the form's values, off their grid as they are (transition: the
    # service's default)
    assert page.input_value("input[data-whatif='amplitude_mm']") == "20"
    assert page.input_value("input[data-whatif='speed_kmh']") == "352"
    assert page.inner_text("output[data-whatif='speed_kmh']") == "352 km/h"
    assert page.inner_text("output[data-whatif='length_m']") == "20 m"

    _slide(page, "amplitude_mm", 5)
    page.wait_for_selector(
        "#whatif-verdict[data-state='safe'], #whatif-verdict[data-state='unsafe']",
        timeout=120_000)
    body = _posted(requests)[-1]
    assert body["solver"]["fidelity"] == "preview"
    assert body["settlement"]["amplitude_mm"] == 5
    assert body["outputs"]["time_histories"] is False
    # the sliders not moved leave the form's values: the rest of the form as it is
    assert body["speed_kmh"] == 352 and "transition" not in body["line"]
    assert body["line"]["bridge"]["spans"] == 2
    job = page.get_attribute("#whatif-verdict", "data-job")
    result = page.evaluate("id => fetch(`/v1/simulations/${id}/result`).then(r => r.json())", job)
    assert result["meta"]["discretisation"]["fidelity"] == "preview"
    head = page.inner_text("#whatif-verdict .head")
    assert head.startswith("safe" if result["summary"]["safe"] else "not safe")
    assert "preview in" in head
    rate = result["summary"]["wheel_load_reduction_rate_max"]
    assert f"{rate:.3g}" in page.inner_text(
        "#whatif-verdict li[data-index='wheel_load_reduction_rate_max']")
    assert page.locator("#job-list li.job").count() == 0  # previews stay out of the job list
    assert any(w["code"] == "preview_fidelity" for w in result["warnings"])

    # an edit of the form: the sliders follow it and the verdict shown is no longer its own
    page.fill("[data-field='settlement.amplitude_mm']", "7")
    assert page.get_attribute("#whatif-verdict", "data-state") == "stale"
    assert page.input_value("input[data-whatif='amplitude_mm']") == "7"

    # two moves in a row: only the newest counts; a superseded running preview is cancelled
    before = len(_posted(requests))
    _slide(page, "speed_kmh", 300)
    page.wait_for_timeout(600)  # past the debounce: the 300 km/h preview is submitted
    _slide(page, "speed_kmh", 250)
    # at once, whether the 300 km/h preview still runs or has just finished: its verdict is
    # not the sliders' any more (shown as computing until the 250 km/h one answers)
    assert page.get_attribute("#whatif-verdict", "data-state") == "running"
    assert page.get_attribute("#whatif-verdict", "data-job") == ""
    page.wait_for_function(
        "job => { const b = document.querySelector('#whatif-verdict');"
        " return b.dataset.job && b.dataset.job !== job && b.dataset.state !== 'running'; }",
        arg=job, timeout=120_000)
    posted = _posted(requests)[before:]
    assert [b["speed_kmh"] for b in posted] == [300, 250]
    last = page.get_attribute("#whatif-verdict", "data-job")
    shown = page.evaluate("id => fetch(`/v1/simulations/${id}/result`).then(r => r.json())", last)
    assert shown["scenario"]["speed_kmh"] == 250
    first = [r for r in requests if r.method == "POST" and "/v1/simulations" in r.url][before]
    first_id = first.response().json()["id"]
    status = page.evaluate("id => fetch(`/v1/simulations/${id}`).then(r => r.json())", first_id)
    deleted = [u for u in _posted(requests, "DELETE") if u.endswith(first_id)]
    # still running when superseded: cancelled (or it finished as the cancel arrived);
    # not cancelled: it had finished. Never left computing.
    assert status["status"] in (("cancelled", "succeeded") if deleted else ("succeeded",))
    dashboard.shot("17-whatif-preview")

    # "Run full": the values into the form, a full run in the job list
    page.click("#whatif-full")
    page.wait_for_function("document.querySelectorAll('#job-list li.job').length === 1")
    full = _posted(requests)[-1]
    assert full["speed_kmh"] == 250 and full["settlement"]["amplitude_mm"] == 7
    assert full.get("solver", {}).get("fidelity", "full") == "full"
    assert page.input_value("[data-field='speed_kmh']") == "250"
    status, _ = dashboard.follow_progress()
    assert status == "succeeded", page.locator("#job-list .error").all_inner_texts()
    assert dashboard.errors == []
