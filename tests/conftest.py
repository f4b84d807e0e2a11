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
# Files whose tests hold no browser and time nothing tightly against the wall clock: the simulation alone, and
# three server tests whose bounds are generous (schemathesis' 20 s answers, a 2 s mean seek, SIGKILL durability).
# `make test` runs them on both cores (pytest-xdist, a file per worker) and everything else after them, one at a
# time, so the latency and frame-gap tests and the browser never share the machine with a second test.
PARALLEL_FILES = {
    "test_schemathesis.py", "test_recording.py", "test_recording_kill.py",
    "test_accel_feedback.py", "test_actuators.py", "test_allocation_inverse.py", "test_allocation_layout.py",
    "test_allocation_methods.py", "test_allocation_rudder.py", "test_control.py", "test_environment.py",
    "test_feedforward.py", "test_layout.py", "test_modes.py", "test_observer.py", "test_ramps_timeline.py",
    "test_reference.py", "test_references.py", "test_robustness.py", "test_rudder_step.py", "test_seaway.py",
    "test_self_contained.py", "test_sensors.py", "test_simulation.py", "test_supply_dp.py",
    "test_thruster_layout.py", "test_thrusters.py", "test_twin.py", "test_unified_kinematics.py",
    "test_unified_memory.py", "test_unified_plant.py", "test_unified_waves.py", "test_vessel.py",
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in PARALLEL_FILES:
            item.add_marker(pytest.mark.parallel)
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
