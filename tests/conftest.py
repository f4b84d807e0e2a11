"""Fixtures shared by the test files that run the real server or a browser.

    SERVER_ARGS = ["--workers", "1", "--no-viser"]      # in a test module: how its server starts

    def test_x(srv, http): ...       # srv: one server for the module (server.testing.ServerProcess)
    def test_y(page, srv): ...       # page: a fresh small page of one headless Chromium; a page error fails
"""
from __future__ import annotations

import os
import tempfile

import httpx
import pytest
from browser import VIEW, launch

from server.testing import ServerProcess

DEFAULT_SERVER_ARGS = ["--workers", "1", "--no-viser"]
# The recording database of an app made in this process goes to a temporary directory, never ./data
# (a server subprocess gets one of its own: server/testing.py).
os.environ.setdefault("DP_DATA_DIR", tempfile.mkdtemp(prefix="dp-test-data-"))


@pytest.fixture(scope="module")
def srv(request):
    """The server for this test module, started with its SERVER_ARGS (1 worker, no 3D view by default)."""
    with ServerProcess(getattr(request.module, "SERVER_ARGS", DEFAULT_SERVER_ARGS)) as s:
        yield s


@pytest.fixture
def http(srv):
    with httpx.Client(base_url=srv.url, timeout=20.0) as c:
        yield c


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = launch(p)
        yield b
        b.close()


@pytest.fixture
def page(browser):
    ctx = browser.new_context(viewport=VIEW, accept_downloads=True)
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.set_default_timeout(15000)
    yield pg
    ctx.close()
    assert not errors, f"page errors: {errors}"
