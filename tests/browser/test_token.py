"""The dashboard on a server that needs a token: `?token=` in the page URL is all it takes."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
from playwright.sync_api import Browser

from tests.browser.browser_support import Server, demo_server, wait_until

pytestmark = pytest.mark.browser
TOKEN = "browser-test-token"


@pytest.fixture(scope="module")
def token_server() -> Iterator[Server]:
    """A demo server without the 3D scene that needs TOKEN on every changing request."""
    with demo_server("--no-viser", "--token", TOKEN, token=TOKEN) as running:
        yield running


def test_token_from_the_page_url_is_used_for_websocket_and_posts(
    browser: Browser, token_server: Server
) -> None:
    anonymous = httpx.post(token_server.base_url + "/api/emergency", json={"active": True})
    assert anonymous.status_code in (401, 403)
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    try:
        page = context.new_page()
        page.goto(f"{token_server.base_url}/?token={TOKEN}")
        page.locator('[data-testid="driver-status"][data-seat="yours"]').wait_for()
        # In Config mode the page holds the seat but says why it cannot drive yet.
        assert "Config mode" in page.get_by_test_id("driver-status").inner_text()
        assert page.evaluate("sessionStorage.getItem('p3dx-token')") == TOKEN
        page.get_by_test_id("estop").click()
        wait_until(lambda: token_server.state()["emergency"]["active"], what="e-stop with token")
        page.get_by_test_id("estop-release").click()
        wait_until(lambda: not token_server.state()["emergency"]["active"], what="release")
    finally:
        context.close()
