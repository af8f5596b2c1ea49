"""The dashboard on a service that requires API keys (Bearer), in headless chromium.

Without a key the page says so next to the key field; with the key saved the
catalogue loads, the key survives a reload (localStorage) and a mapping goes through.
"""

from __future__ import annotations

import pytest

pytestmark = [pytest.mark.browser, pytest.mark.integration]

KEY = "dashboard-test-key-7f3a"


@pytest.fixture
def keyed_service(make_processes):
    procs = make_processes("embedded", RIDESAFE_API_KEYS=KEY)
    procs.worker()
    url = procs.api()
    procs.wait_until_ready(url)  # else the page's readiness polls see 503s while it starts
    return url


def test_api_key_is_asked_for_saved_and_sent(browser, keyed_service):
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = context.new_page()
    errors: list[str] = []
    page.on("console", lambda m: m.type == "error" and errors.append(m.text))
    page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    try:
        page.goto(f"{keyed_service}/")
        page.wait_for_selector("#api-key.invalid", timeout=30_000)
        assert "needs an API key" in page.inner_text("#form-error")
        assert page.locator("#example-select option").count() == 1  # nothing loaded

        page.fill("#api-key", KEY)
        page.click("#api-key-save")
        page.wait_for_function(
            "document.querySelectorAll('#example-select option').length > 1", timeout=60_000)
        assert page.evaluate("localStorage.getItem('ridesafe.apiKey')") == KEY
        assert not page.is_visible("#form-error")

        page.reload()
        assert page.input_value("#api-key") == KEY
        page.wait_for_function(
            "document.querySelectorAll('#example-select option').length > 1", timeout=60_000)
        page.click(".tab[data-mode=mapping]")
        page.select_option("#example-select", "seed_mapping_pier3_5mm")
        page.click("#submit")
        page.wait_for_selector("#plot-mapping-deformation", timeout=90_000)
    finally:
        context.close()
    # the only errors are the refused calls made before the key was entered
    assert errors and all("status of 401" in e for e in errors), errors
