"""The instructor station in headless Debian Chromium against the real server, with the trainee's console
in a second browser context: a fault injected on the instructor page shows as an alarm on the trainee's
page, and the trainee's acknowledgement shows on the instructor's; a current ramp from the instructor page
moves the trainee's current arrow step by step; two trainees on two sessions each see their own vessel in
the 3D view.

    python tests/test_instructor_browser.py docs/img      # writes instructor.png
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import httpx
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from browser import VIEW, launch, wait_until  # noqa: E402

from server.testing import ServerProcess  # noqa: E402

pytestmark = pytest.mark.browser
pytest.importorskip("playwright.sync_api")

TOKEN = "instructor-token-for-browser-tests"
SERVER_ARGS = ["--workers", "1", "--scenario", "calm", "--instructor-token", TOKEN]   # with the 3D view


@pytest.fixture
def two(browser):
    """Two browser contexts (two people): the instructor's page and a trainee's."""
    ctxs = [browser.new_context(viewport=VIEW) for _ in range(2)]
    pages = [c.new_page() for c in ctxs]
    errors: list[str] = []
    for p in pages:
        p.on("pageerror", lambda e: errors.append(str(e)))
        p.set_default_timeout(15000)
    yield pages
    for c in ctxs:
        c.close()
    assert not errors, f"page errors: {errors}"


def open_instructor(page, srv, sid: str) -> None:
    page.goto(f"{srv.url}/instructor.html?token={TOKEN}")
    page.wait_for_function(f"window.dpInstructor && dpInstructor.watches.has('{sid}') && "
                           f"dpInstructor.watches.get('{sid}').state", timeout=20000)
    page.click(f"#sessions tr[data-session='{sid}']")
    page.wait_for_function("!document.getElementById('env-apply').disabled")
    page.wait_for_selector(f"#faults[data-session='{sid}'] tr[data-kind=thruster]", state="attached")   # its vessel's


def open_trainee(page, srv, s: dict, view3d: bool = False) -> None:
    page.goto(f"{srv.url}/?session={s['id']}&token={s['control_token']}&view3d={int(view3d)}")
    page.wait_for_function("window.dpLink && dpLink.connected && dpLink.canControl", timeout=20000)


def test_a_fault_from_the_instructor_alarms_the_trainee_whose_ack_the_instructor_sees(two, srv):
    instructor, trainee = two
    s = httpx.post(f"{srv.url}/api/sessions", json={"exercise": "drift-off", "trainee": "Ada"}).json()
    open_trainee(trainee, srv, s)
    open_instructor(instructor, srv, s["id"])
    # The fault panel lists the server's catalogue; inject the bow thruster's trip now.
    row = instructor.locator("#faults tr[data-target='bow']")
    row.locator("select").select_option("trip")
    row.locator("button").click()
    trainee.wait_for_selector("#alarm-list tr[data-key='trip-bow'].unacked", timeout=10000)
    assert "Bow thruster tripped" in trainee.inner_text("#alarm-list tr[data-key='trip-bow']")
    instructor.wait_for_selector("#sel-alarms tr[data-key='trip-bow'].unacked")
    trainee.click("#alarm-list tr[data-key='trip-bow'] button")
    # Acknowledged on the server: the instructor's page says so, and by whom.
    instructor.wait_for_selector("#sel-alarms tr[data-key='trip-bow'].acked", timeout=10000)
    assert "ack trainee" in instructor.inner_text("#sel-alarms tr[data-key='trip-bow'] td.ack")
    ack = httpx.get(f"{srv.url}/api/sessions/{s['id']}/state").json()["session"]["acks"]["trip-bow"]
    assert ack["by"] == "trainee"
    # Taking control shows on the trainee's page, and the trainee's commands are refused.
    instructor.click("#sel-control")
    trainee.wait_for_selector("#holder-banner:not([hidden])", timeout=10000)
    assert "INSTRUCTOR HAS CONTROL" in trainee.inner_text("#holder-banner")
    err = trainee.evaluate("dpLink.command('joystick', {surge: 0.1}).then(() => null, (e) => e.detail)")
    assert err.startswith("control: the instructor has control")
    instructor.wait_for_selector("#sel-control[aria-pressed='true']")     # as the instructor sees it, then back
    instructor.click("#sel-control")
    trainee.wait_for_selector("#holder-banner[hidden]", state="attached", timeout=10000)
    httpx.delete(f"{srv.url}/api/sessions/{s['id']}", headers={"X-Control-Token": TOKEN})


def test_a_current_ramp_from_the_instructor_moves_the_trainees_arrow(two, srv):
    instructor, trainee = two
    s = httpx.post(f"{srv.url}/api/sessions", json={"scenario": "calm", "trainee": "Grace"}).json()
    open_trainee(trainee, srv, s)
    open_instructor(instructor, srv, s["id"])
    instructor.fill("#env-cur-speed", "0.1")
    instructor.fill("#env-cur-dir", "90")
    instructor.fill("#env-ramp", "4")
    instructor.click("#env-apply")
    seen = []

    def arrow():
        a = trainee.evaluate("window.dpPlot.currentArrow")
        if a:
            seen.append(a)
        return a and abs(a["speed"] - 0.1) < 1e-9 and a
    final = wait_until(arrow, timeout=15, interval=0.1, what="the current arrow at the target")
    assert abs(final["direction"] - 1.5707963) < 1e-6
    mid = [a["speed"] for a in seen if 0.02 < a["speed"] < 0.08]
    assert len(mid) >= 3, f"the arrow jumped instead of following the ramp: {[a['speed'] for a in seen]}"
    lengths = [a["len"] for a in seen]
    assert lengths == sorted(lengths)                      # it grows, never back
    httpx.delete(f"{srv.url}/api/sessions/{s['id']}", headers={"X-Control-Token": TOKEN})


def test_two_trainees_on_two_sessions_see_their_own_vessel_in_3d(two, srv):
    p1, p2 = two
    a = httpx.post(f"{srv.url}/api/sessions", json={"scenario": "current", "seed": 1}).json()
    b = httpx.post(f"{srv.url}/api/sessions", json={"scenario": "current", "seed": 2}).json()
    hb = {"X-Control-Token": b["control_token"]}
    httpx.post(f"{srv.url}/api/sessions/{b['id']}/commands/speed", json={"factor": 4.0}, headers=hb)
    httpx.post(f"{srv.url}/api/sessions/{b['id']}/commands/setpoint", json={"north": 1.5, "east": 0.5}, headers=hb)
    open_trainee(p1, srv, a, view3d=True)
    open_trainee(p2, srv, b, view3d=True)
    for p, s in ((p1, a), (p2, b)):
        assert f"/s/{s['id']}" in p.get_attribute("#view3d", "src")

    def two_views():
        v = httpx.get(f"{srv.url}/api/viser").json()
        shown = {sid: v["poses"][cid] for cid, sid in v["views"].items() if v["poses"].get(cid)}
        return a["id"] in shown and b["id"] in shown and shown
    wait_until(two_views, timeout=30, interval=0.5, what="both 3D views showing their sessions")
    time.sleep(2.0)
    shown = two_views()
    ea = httpx.get(f"{srv.url}/api/sessions/{a['id']}/state").json()["eta"]
    eb = httpx.get(f"{srv.url}/api/sessions/{b['id']}/state").json()["eta"]
    assert shown[a["id"]][:2] == pytest.approx(ea[:2], abs=0.05)
    assert shown[b["id"]][:2] == pytest.approx(eb[:2], abs=0.15)
    assert abs(shown[a["id"]][0] - shown[b["id"]][0]) > 0.5           # different vessels, different poses
    for s in (a, b):
        httpx.delete(f"{srv.url}/api/sessions/{s['id']}", headers={"X-Control-Token": TOKEN})


def screenshot(out: Path) -> None:
    """The instructor page at 1366x768 with three trainees, one of them in an exercise with a fault."""
    from playwright.sync_api import sync_playwright

    out.mkdir(parents=True, exist_ok=True)
    with ServerProcess(["--workers", "1", "--no-viser", "--instructor-token", TOKEN]) as srv, sync_playwright() as p:
        h = httpx.Client(base_url=srv.url, timeout=10)
        made = [h.post("/api/sessions", json=b).json() for b in (
            {"exercise": "drift-off", "trainee": "Ada Lovelace"},
            {"exercise": "wind-squall", "trainee": "Grace Hopper"},
            {"exercise": "drive-off", "trainee": "Alan Turing"})]
        h.post(f"/api/sessions/{made[1]['id']}/commands/mode", json={"mode": "auto_position"},
               headers={"X-Control-Token": made[1]["control_token"]})
        third = made[2]["id"]
        h.post(f"/api/sessions/{third}/commands/fault", json={"target": "bow", "mode": "trip"},
               headers={"X-Control-Token": TOKEN})
        h.post(f"/api/sessions/{third}/commands/fault", json={"target": "position", "mode": "jump", "magnitude": 0.3,
                                                             "at": 60.0}, headers={"X-Control-Token": TOKEN})
        h.post(f"/api/sessions/{third}/commands/ack", json={"key": "trip-bow", "text": "Bow thruster tripped"},
               headers={"X-Control-Token": made[2]["control_token"]})
        h.post(f"/api/sessions/{third}/commands/environment", json={"current": {"speed": 0.08}, "ramp_s": 60},
               headers={"X-Control-Token": TOKEN})
        browser = launch(p)
        page = browser.new_page(viewport={"width": 1366, "height": 768})
        page.goto(f"{srv.url}/instructor.html?token={TOKEN}")
        page.wait_for_function("window.dpInstructor && dpInstructor.watches.size === 3", timeout=20000)
        time.sleep(3)
        page.click(f"#sessions tr[data-session='{third}']")
        time.sleep(1.5)
        page.screenshot(path=str(out / "instructor.png"))
        browser.close()


if __name__ == "__main__":
    screenshot(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/img"))
