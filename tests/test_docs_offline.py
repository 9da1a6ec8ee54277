"""The API docs work with no network: headless Chromium opens /docs and /redoc served by uvicorn,
every request that leaves 127.0.0.1 is refused, and the pages list the operations."""

from __future__ import annotations

import shutil
from urllib.parse import urlparse

import pytest

from service.app import create_app
from service.settings import Settings
from service.storage import migrate

from .service_helpers import served

pytestmark = [pytest.mark.browser]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('db') / 'gaitplan.db'}"
    migrate(url)
    app = create_app(Settings(DATABASE_URL=url), enqueue=lambda _: None)
    with served(app) as base:
        yield base, app


def _browse(base: str, path: str, ready: str) -> tuple[list[str], list[str], object]:
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    assert chromium, "Chromium is not installed (.ci/run installs Debian's chromium)"
    outside: list[str] = []
    errors: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        page = browser.new_page()

        def only_local(route) -> None:
            host = urlparse(route.request.url).hostname
            if route.request.url.startswith(("data:", "blob:")) or host == "127.0.0.1":
                route.continue_()
            else:
                outside.append(route.request.url)
                route.abort()

        page.route("**/*", only_local)
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        assert page.goto(f"{base}{path}").status == 200
        page.wait_for_selector(ready, timeout=30_000, state="attached")
        texts = [e.get_attribute("data-section-id") or e.inner_text() for e in page.locator(ready).all()]
        browser.close()
    return outside, errors, texts


def test_swagger_ui_lists_the_operations_offline(server):
    base, app = server
    outside, errors, blocks = _browse(base, "/docs", ".opblock-summary-path")
    ops = {path for path, item in app.openapi()["paths"].items() for _ in item}
    assert outside == [], outside
    assert not [e for e in errors if "Content Security Policy" in e], errors
    shown = {b.strip().replace("\u200b", "") for b in blocks}
    assert ops == shown, ops ^ shown
    assert len(blocks) >= sum(len(item) for item in app.openapi()["paths"].values())


def test_redoc_lists_the_operations_offline(server):
    base, app = server
    outside, errors, sections = _browse(base, "/redoc", "[data-section-id*='operation/']")
    assert outside == [], outside
    # ReDoc's footer links its logo from its CDN: the policy blocks that image, and only that.
    assert not [e for e in errors if "Content Security Policy" in e and "logo-mini.svg" not in e], errors
    ids = {op["operationId"] for item in app.openapi()["paths"].values() for op in item.values()}
    assert ids <= {s.rsplit("operation/", 1)[-1] for s in sections}
