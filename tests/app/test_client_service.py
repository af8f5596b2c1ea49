"""The Python client against the real service: API and worker processes on the embedded default.

submit -> wait (with progress) -> arrays with the shapes and units of SPEC 3.2; a bad
request is a ValidationError naming the field; an unknown job is NotFound.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.client import NotFound, RideSafeClient, ValidationError

pytestmark = [
    pytest.mark.integration,
    # the service fixture of tests/conftest.py, on the embedded default only
    pytest.mark.parametrize("service", ["embedded"], indirect=True),
]

# A short run so the test stays quick: the seed's pier-6 case cut to a few metres past the
# settled pier (assumption: enough to exercise every output, not a converged study).
SMALL_RUN = {
    "speed_kmh": 350,
    "settlement": {"kind": "pier", "pier": 6, "amplitude_mm": 15},
    "run": {"distance_m": 12.0},
    "outputs": {"time_histories": True, "decimate": 10},
}


@pytest.fixture
def rs(service):
    with RideSafeClient(service.url, timeout=30, max_retries=2, backoff_s=0.1) as client:
        yield client


def test_submit_wait_arrays(rs):
    job = rs.submit_simulation(SMALL_RUN)
    seen: list[float] = []
    final = rs.wait(job, progress=seen.append, poll_s=0.1, timeout_s=240)
    assert final["status"] == "succeeded" and final["progress"] == pytest.approx(1.0)
    assert seen and seen[-1] == pytest.approx(1.0)
    assert all(b >= a for a, b in zip(seen, seen[1:], strict=False)), "progress went backwards"

    result = rs.result(job)
    a = rs.result_arrays(job)
    n_t = a["t_s"].shape[0]
    n_w = len(result["per_wheel"])
    assert n_w == 4  # one car: 4 wheelsets on the modelled rail
    assert n_t > 10
    assert a["x_front_m"].shape == (n_t,)
    assert a["wheel_rail_force_kN"].shape == (n_w, n_t)
    assert a["carbody_acc_ms2"].shape == (n_t,)
    assert np.all(np.diff(a["t_s"]) > 0)
    # units: the front wheel advances at the train speed (m from s at km/h / 3.6)
    v_ms = np.polyfit(a["t_s"], a["x_front_m"], 1)[0]
    assert abs(v_ms) == pytest.approx(350 / 3.6, rel=1e-3)
    # units: forces in kN around the static wheel load (tens of kN, not N or MN)
    static_kN = result["summary"]["static_wheel_load_kN"]
    assert 30 < static_kN < 120
    mean_force = a["wheel_rail_force_kN"].mean()
    assert mean_force == pytest.approx(static_kN, rel=0.15)

    without = rs.result(job, include_time_histories=False)
    assert "time_histories" not in without and without["summary"] == result["summary"]


def test_bad_field_and_unknown_job(rs):
    with pytest.raises(ValidationError) as info:
        rs.submit_simulation({"speed_kmh": -5})
    assert info.value.field == "speed_kmh"
    with pytest.raises(NotFound):
        rs.status("0123456789abcdef0123456789abcdef")
