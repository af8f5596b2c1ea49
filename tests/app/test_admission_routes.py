"""Admission through the app: every 202 carries the request's estimate, a request over
the service's cost limits is a 422 naming the field and quoting the estimate, a body that
names a key twice is a 422 naming the key's path (issue 17 findings 1 and 2)."""

from __future__ import annotations

import json

import pytest

from tests.worker.test_admission import BAD_SCENARIOS, BAD_SEARCHES
from worker.estimate import estimate_scenario, estimate_search
from worker.schemas import ScenarioIn, ThresholdSearchIn

PIER = {"speed_kmh": 300, "settlement": {"kind": "pier", "pier": 6, "amplitude_mm": 10}}
SEARCH = {"speeds_kmh": [250, 350], "transition_lengths_m": [20],
          "settlements": [{"kind": "pier", "pier": 6}]}
HUGE_SEARCH = {"speeds_kmh": [200.0 + i for i in range(50)],
               "transition_lengths_m": [10.0 + i for i in range(50)],
               "settlements": [{"kind": "bending"}] * 20, "n_realizations": 1000,
               "base": {"irregularity": {"kind": "psd", "spectrum": "china_hsr"},
                        "run": {"distance_m": 10_000}, "line": {"subgrade_length_m": 200}}}


def test_a_simulation_is_accepted_with_its_estimate(client):
    answer = client.post("/v1/simulations", json=PIER)
    assert answer.status_code == 202
    expected = estimate_scenario(ScenarioIn.model_validate(PIER)).to_json()
    assert answer.json()["estimate"] == expected
    assert set(expected) == {"dofs", "steps", "runs", "recorded_bytes"}
    assert expected["runs"] == 1 and expected["dofs"] > 8000


def test_a_search_is_accepted_with_its_estimate_and_a_retry_repeats_it(client):
    first = client.post("/v1/threshold-searches", json=SEARCH, headers={"Idempotency-Key": "k"})
    again = client.post("/v1/threshold-searches", json=SEARCH, headers={"Idempotency-Key": "k"})
    assert first.status_code == again.status_code == 202
    expected = estimate_search(ThresholdSearchIn.model_validate(SEARCH)).to_json()
    assert first.json()["estimate"] == again.json()["estimate"] == expected
    assert first.json()["id"] == again.json()["id"]


@pytest.fixture
def tight(settings):
    settings.max_dofs, settings.max_steps, settings.max_runs = 9_000, 30_000, 100
    settings.max_recorded_bytes = 20 * 2**20
    return settings


@pytest.mark.parametrize(("body", "field"), [
    ({"run": {"start_m": -200.0, "distance_m": 50}}, "solver.max_dofs"),  # 200 m of extension
    ({"speed_kmh": 250}, "solver.dt_s"),  # 36 864 steps
    ({"outputs": {"rail_space_time": True}}, "outputs.decimate"),  # 24 MiB
])
def test_a_simulation_over_the_service_limits_is_a_422_quoting_the_estimate(
        client, tight, queue, store, body, field):
    answer = client.post("/v1/simulations", json=body)
    assert answer.status_code == 422, answer.text
    (error,) = answer.json()["detail"]
    assert error["field"] == field and "over the service's limit" in error["msg"]
    assert error["estimate"] == estimate_scenario(ScenarioIn.model_validate(body)).to_json()
    assert "estimate:" in answer.json()["message"]
    assert queue.sent == [] and store.active_ids() == []


def test_a_search_over_the_run_limit_names_its_longest_axis(client, settings, queue):
    settings.max_runs = 100  # 4 lengths x 2 speeds x 38 runs at most: 304
    body = {**SEARCH, "transition_lengths_m": [20, 25, 30, 35]}
    answer = client.post("/v1/threshold-searches", json=body)
    assert answer.status_code == 422
    assert [e["field"] for e in answer.json()["detail"]] == ["transition_lengths_m"]
    assert queue.sent == []


def test_the_huge_search_of_finding_1_is_a_422_at_the_default_limits(client, queue):
    answer = client.post("/v1/threshold-searches", json=HUGE_SEARCH)
    assert answer.status_code == 422
    fields = [e["field"] for e in answer.json()["detail"]]
    assert "n_realizations" in fields and "base.run.distance_m" in fields
    assert queue.sent == []


@pytest.mark.parametrize(("body", "field"), BAD_SCENARIOS, ids=[f for _, f in BAD_SCENARIOS])
def test_what_the_solver_refuses_is_a_422_before_anything_is_queued(client, queue, body, field):
    answer = client.post("/v1/simulations", json=body)
    assert answer.status_code == 422, answer.text
    assert field in [e["field"] for e in answer.json()["detail"]]
    assert queue.sent == []


@pytest.mark.parametrize(("body", "field"), BAD_SEARCHES, ids=[f for _, f in BAD_SEARCHES])
def test_a_search_its_runs_would_fail_is_a_422(client, queue, body, field):
    answer = client.post("/v1/threshold-searches", json=body)
    assert answer.status_code == 422, answer.text
    assert field in [e["field"] for e in answer.json()["detail"]]
    assert queue.sent == []


@pytest.mark.parametrize(("path", "raw", "field"), [
    ("/v1/simulations", '{"speed_kmh": 300, "speed_kmh": 350}', "speed_kmh"),
    ("/v1/simulations", '{"line": {"track": {"fastener_spacing_m": 0.6, '
     '"fastener_spacing_m": 0.7}}}', "line.track.fastener_spacing_m"),
    ("/v1/threshold-searches", '{"settlements": [{"kind": "bending"}, '
     '{"kind": "pier", "pier": 6, "kind": "bending"}]}', "settlements[1].kind"),
    ("/v1/mappings", '{"settlement": {"kind": "pier", "kind": "none"}}', "settlement.kind"),
])
def test_a_key_given_twice_is_a_422_naming_its_path(client, queue, path, raw, field):
    answer = client.post(path, content=raw, headers={"Content-Type": "application/json"})
    assert answer.status_code == 422, answer.text
    assert [e["field"] for e in answer.json()["detail"]] == [field]
    assert field in answer.json()["message"] and queue.sent == []


def test_a_body_without_repeated_keys_passes_unchanged(client, queue):
    raw = json.dumps({**PIER, "line": {"track": {"fastener_spacing_m": 0.6}}})
    answer = client.post("/v1/simulations", content=raw,
                         headers={"Content-Type": "application/json"})
    assert answer.status_code == 202
    assert queue.sent[0][1][1]["line"]["track"] == {"fastener_spacing_m": 0.6}


def test_a_wall_penalty_past_its_maximum_is_a_422_naming_it(client, queue):
    answer = client.post("/v1/simulations",
                         json={"line": {"track": {"wall_penalty_factor": 5000.0}}})
    assert answer.status_code == 422, answer.text
    detail = answer.json()["detail"]
    assert [e["field"] for e in detail] == ["line.track.wall_penalty_factor"]
    assert "at most 1000" in answer.json()["message"] and queue.sent == []
