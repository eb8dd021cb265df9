"""The 3D scene's embedding: "Scene off" unloads it and is remembered by this browser; a hidden
tab takes the scene out of the layout (nothing to draw) and brings it back when shown."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from playwright.sync_api import Browser, Page

from tests.browser.browser_support import Server, wait_until
from tests.browser.conftest import INIT_SCRIPT


@pytest.fixture
def page(browser: Browser, server: Server) -> Iterator[Page]:
    """A fresh browser profile (empty localStorage) on the dashboard."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    context.add_init_script(INIT_SCRIPT)
    opened = context.new_page()
    errors: list[str] = []
    opened.on("pageerror", lambda error: errors.append(str(error)))
    opened.goto(server.base_url + "/")
    yield opened
    context.close()
    assert errors == [], f"uncaught errors in the page: {errors}"


def frame_state(page: Page) -> dict[str, object]:
    return dict(page.get_by_test_id("viser-frame").evaluate(
        "f => ({src: f.getAttribute('src') || '', hidden: f.hidden, state: f.dataset.state,"
        " display: getComputedStyle(f).display})"))


def test_scene_off_is_remembered_and_a_hidden_tab_stops_the_scene(page: Page,
                                                                   server: Server) -> None:
    viser_port = server.http.get("/api/info").json()["viser_url"].rsplit(":", 1)[1]
    wait_until(lambda: viser_port in str(frame_state(page)["src"]), 20, "the scene embedded")
    toggle = page.get_by_test_id("scene-toggle")
    assert toggle.inner_text() == "Scene off"
    assert frame_state(page)["state"] == "on"

    page.evaluate("window.__setHidden(true)")
    wait_until(lambda: frame_state(page)["display"] == "none", 10, "the scene out of the layout")
    assert frame_state(page)["state"] == "paused" and viser_port in str(frame_state(page)["src"])
    page.evaluate("window.__setHidden(false)")
    wait_until(lambda: frame_state(page)["display"] != "none", 10, "the scene back")

    assert toggle.is_visible()
    toggle.dispatch_event("click")  # its handler, without Playwright's wait for still frames
    wait_until(lambda: frame_state(page)["src"] == "about:blank", 10, "the scene unloaded")
    assert page.get_by_test_id("scene-off-note").is_visible()
    assert toggle.inner_text() == "Scene on"

    page.reload()
    wait_until(lambda: page.get_by_test_id("scene-toggle").is_visible(), 20, "the page back")
    assert frame_state(page)["src"] == "about:blank", "off is remembered by this browser"
    assert frame_state(page)["state"] == "off"
    page.get_by_test_id("scene-toggle").dispatch_event("click")
    wait_until(lambda: viser_port in str(frame_state(page)["src"]), 10, "the scene on again")
    assert not page.get_by_test_id("scene-off-note").is_visible()


def test_without_a_gpu_the_scene_is_drawn_at_half_resolution(page: Page, server: Server) -> None:
    """Headless Chromium here draws WebGL in software (SwiftShader): the page asks viser for
    half resolution, and viser's canvas has half as many pixels each way as it shows."""
    renderer = page.evaluate("""() => {
        const gl = document.createElement("canvas").getContext("webgl");
        if (!gl) return null;
        const info = gl.getExtension("WEBGL_debug_renderer_info");
        return String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    }""")
    if renderer is None:
        pytest.fail("this Chromium has no WebGL at all (no software fallback): the scene "
                    "cannot draw here, so there is nothing to draw at half resolution")
    assert "swiftshader" in renderer.lower(), f"expected software WebGL here, got {renderer!r}"
    wait_until(lambda: "fixedDpr=0.5" in str(frame_state(page)["src"]), 20, "the light scene")
    assert page.get_by_test_id("viser-frame").get_attribute("data-light") == "true"
    assert "half resolution" in str(page.get_by_test_id("scene-toggle").get_attribute("title"))
    frame = page.get_by_test_id("viser-frame").element_handle().content_frame()
    assert frame is not None

    def sizes() -> list[list[int]]:
        return list(frame.evaluate("[...document.querySelectorAll('canvas')]"
                                   ".map(c => [c.width, c.clientWidth])"))

    # viser sizes its canvas once laid out (a new canvas is 300 px wide): wait for the scene's
    wait_until(lambda: any(shown > 400 and abs(width - shown / 2) <= 1
                           for width, shown in sizes()), 60,
               "viser's canvas at half the pixels it shows")
