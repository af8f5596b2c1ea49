"""The dashboard in real headless chromium against the real service (API + worker).

Load it, run an example with a short run, watch the job's progress bar move, see
the result plots hold data, with nothing on the console; a bad value in the form
shows the API's 422 message next to its input. Screenshots of each view are saved
under artifacts/screenshots/ for a reviewer.
"""

from __future__ import annotations

import pytest

pytestmark = [
    pytest.mark.browser,
    pytest.mark.integration,
    # one service (API + worker) on the embedded default, shared by this module's tests
    pytest.mark.parametrize("service", ["embedded"], indirect=True),
]

EXAMPLE = "seed_fig13_pier6_20mm_350kmh"  # pier 6 settles 20 mm; asks for S-transform too
RUN_DISTANCE_M = "12"  # assumption: a short run past pier 6 keeps the test quick


def test_example_runs_with_live_progress_and_plots(dashboard):
    page = dashboard.page
    dashboard.open("?poll_ms=100")
    dashboard.shot("01-form")

    page.select_option("#example-select", EXAMPLE)
    assert page.input_value("[data-field='settlement.amplitude_mm']") == "20"
    assert page.input_value("[data-field='settlement.pier']") == "6"
    page.fill("[data-field='run.distance_m']", RUN_DISTANCE_M)
    page.click("#submit")

    status, samples = dashboard.follow_progress()
    error = page.locator("#job-list li.job .error").all_inner_texts()
    assert status == "succeeded", f"job {status}: {error}"
    assert samples == sorted(samples), f"progress went backwards: {samples}"
    assert any(0 < v < 100 for v in samples), f"no intermediate progress: {sorted(set(samples))}"
    assert samples[-1] == 100

    page.wait_for_selector("#verdict", timeout=30_000)
    assert page.locator("#index-table tbody tr").count() >= 2
    assert page.locator("#per-wheel-table tbody tr").count() == 4
    forces = dashboard.plot_points("plot-wheel_rail_force_kN")
    assert len(forces) >= 4 and min(forces[:4]) > 10, forces  # four wheels, each a series
    assert min(dashboard.plot_points("plot-carbody_acc_ms2")) > 10
    hover = page.evaluate(
        "document.getElementById('plot-wheel_rail_force_kN').data[0].hovertemplate")
    assert "kN" in hover and " m" in hover  # hover labels carry units
    spectrogram = dashboard.plot_points("plot-s-transform")
    assert spectrogram and spectrogram[0] > 1, "S-transform asked for but not drawn"
    dashboard.shot("02-simulation-result")

    page.select_option("#axis-select", "t")
    assert "time" in page.evaluate(
        "document.getElementById('plot-carbody_acc_ms2').layout.xaxis.title.text")

    with page.expect_download() as info:
        page.click("#dl-csv")
    header = open(info.value.path()).readline()
    assert header.startswith("t_s,x_front_m,") and "wheel_rail_force_kN_4" in header

    page.click(".tab[data-mode=mapping]")
    page.select_option("#example-select", "seed_mapping_pier3_5mm")
    page.click("#submit")
    page.wait_for_selector("#plot-mapping-deformation", timeout=90_000)
    assert min(dashboard.plot_points("plot-mapping-deformation")[:4]) > 10
    assert dashboard.plot_points("plot-mapping-fastener_force_N")[0] > 10
    line_forces = page.evaluate("""[...document.querySelectorAll('#result .plot')]
        .filter(e => e.id.endsWith('_N_m')).map(e => e.data[0].y.length)""")
    assert all(n > 10 for n in line_forces)  # interlayer line forces, when the solver gives them
    dashboard.shot("03-mapping-result")

    assert dashboard.errors == []


def test_bad_values_show_the_api_field_errors(dashboard):
    page = dashboard.page
    dashboard.open()
    page.fill("[data-field='speed_kmh']", "-5")
    page.fill("[data-field='line.bridge.spans']", "0")
    page.select_option("[data-field='settlement.kind']", "pier")
    page.fill("[data-field='settlement.pier']", "6")  # amplitude left empty: required for a pier
    page.click(".vehicle-params summary")
    mass = "[data-field='vehicle.params.carbody_mass_kg']"
    page.select_option("#f-vehicle-preset", "CRH380A")
    assert float(page.get_attribute(mass, "placeholder")) > 1e4  # the preset's value, kg
    page.fill(mass, "-1")
    page.click("#submit")

    def error_next_to(path: str) -> str:
        note = page.locator(f"label:has([data-field='{path}']) .field-error")
        note.wait_for(timeout=10_000)
        return note.inner_text()

    assert "greater than or equal to 1" in error_next_to("speed_kmh")
    assert "greater than or equal to 1" in error_next_to("line.bridge.spans")
    assert "required" in error_next_to("settlement.amplitude_mm")
    assert "greater than or equal to 0" in error_next_to("vehicle.params.carbody_mass_kg")
    assert page.get_attribute("[data-field='speed_kmh']", "aria-invalid") == "true"
    assert page.locator("#job-list li.job").count() == 0  # nothing was submitted
    dashboard.shot("04-field-errors")

    page.fill("[data-field='speed_kmh']", "300")  # editing the field clears its error
    assert page.locator("label:has([data-field='speed_kmh']) .field-error").count() == 0

    page.click(".tab[data-mode=threshold]")
    page.fill("[data-search-field='speeds_kmh']", "300, -1")
    page.click("#submit")
    assert "greater than or equal to 1" in error_next_to_search(page, "speeds_kmh")

    unexpected = [e for e in dashboard.errors if "status of 422" not in e]
    assert unexpected == []


def error_next_to_search(page, path: str) -> str:
    note = page.locator(f"label:has([data-search-field='{path}']) .field-error")
    note.wait_for(timeout=10_000)
    return note.inner_text()


def test_a_running_job_can_be_cancelled(dashboard):
    page = dashboard.page
    dashboard.open("?poll_ms=100")
    page.select_option("#example-select", EXAMPLE)  # the full 256 m run: long enough to cancel
    page.click("#submit")
    job = page.locator("#job-list li.job").first
    page.wait_for_selector("#job-list li.job[data-status=running]", timeout=60_000)
    job.locator("button.cancel").click()
    page.wait_for_selector("#job-list li.job[data-status=cancelled]", timeout=10_000)
    assert job.locator("button").count() == 0  # no result to open, nothing left to cancel
    page.wait_for_timeout(500)  # a later poll must not bring the job back
    assert job.get_attribute("data-status") == "cancelled"
    assert dashboard.errors == []


def test_page_helpers(dashboard):
    """The dashboard's pure helpers, imported as the page imports them."""
    dashboard.open()
    out = dashboard.page.evaluate("""async () => {
      const f = await import('/js/form.js');
      const c = await import('/js/csv.js');
      const r = await import('/js/results.js');
      const p = await import('/js/plots.js');
      const flat = Array.from({length: 20}, () => [1, 1]);
      const low = Array.from({length: 20}, (_, i) => (i < 2 ? [5, 5] : [0, 0]));
      const f20 = Array.from({length: 20}, (_, i) => i + 1);
      return {
        tagged: f.matchPath(['settlement', 'pier', 'amplitude_mm'],
                            ['settlement.kind', 'settlement.pier', 'settlement.amplitude_mm']),
        indexed: f.matchPath(['speeds_kmh', 1], ['speeds_kmh', 'tolerance_mm']),
        unknown: f.matchPath(['solver', 'max_dofs'], ['solver.dt_s', 'speed_kmh']),
        segs: f.locSegments(['body', 'line', 'bridge', 'spans']),
        csv: c.seriesCsv({t_s: [0, 0.5], force_kN: [[1, 2], [3, 4]], other: [9]}, 't_s'),
        value: r.indexValue({carbody_acc_min_ms2: -0.3, carbody_acc_max_ms2: 0.4},
                            'carbody_acc_ms2'),
        rate: r.indexValue({wheel_load_reduction_rate_max: 0.2}, 'wheel_load_reduction_rate'),
        bandLow: r.energyBand(f20, low),
        bandFlat: r.energyBand(f20, flat),
        units: ['x_front_m', 'carbody_acc_ms2', 'rail_mm', 'fastener_force_N', 'f_hz',
                'primary_stiffness_N_m', 'primary_damping_Ns_m', 'carbody_pitch_inertia_kgm2']
                 .map(p.unitOf),
        label: p.labelOf('primary_stiffness_N_m'),
        marks: r.lineMarks({line: {bridge: {spans: 5, span_length_m: 32},
                                   transition: {length_m: 20}}})
                .annotations.map(a => [a.x, a.text]),
      };
    }""")
    assert out["tagged"] == "settlement.amplitude_mm"  # the union tag "pier" is skipped
    assert out["indexed"] == "speeds_kmh"
    assert out["unknown"] is None
    assert out["segs"] == ["line", "bridge", "spans"]
    assert out["csv"] == "t_s,force_kN_1,force_kN_2\n0,1,3\n0.5,2,4\n"
    assert out["value"] == ["carbody_acc_max_ms2", 0.4]
    assert out["rate"] == ["wheel_load_reduction_rate_max", 0.2]
    assert out["bandLow"] == 8  # energy below 2 Hz; at least 8 rows stay in view
    assert out["bandFlat"] is None  # spread over the band: show all
    assert out["units"] == ["m", "m/s²", "mm", "N", "Hz", "N/m", "N·s/m", "kg·m²"]
    assert out["label"] == "primary stiffness"
    assert out["marks"] == [[0, "P1"], [32, "P2"], [64, "P3"], [96, "P4"], [128, "P5"],
                            [160, "abutment"], [180, "transition end"]]
