"""The A/B view (web/ab.html) in headless Debian Chromium against the real server: start the
twin, move the setpoint, read the energy ratio off the page and check it against the server's; the
CSV export; the thesis-run button with its progress bar, table and plot.

    python tests/test_ab_browser.py docs/screenshots      # writes ab.png
"""
from __future__ import annotations

import csv
import io
import sys
import time
from pathlib import Path

import httpx
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from browser import ROOT, launch, wait_until  # noqa: E402

from server.testing import ServerProcess  # noqa: E402

pytestmark = pytest.mark.browser
pytest.importorskip("playwright.sync_api")


START = "ab.html?scenario=training&seed=2&a=pinv&b=rudder&b_alpha=32&start=1"


def start_twin(page, srv) -> str:
    page.goto(f"{srv.url}/{START}")
    page.wait_for_function("window.dpLink && dpLink.connected && dpLink.state && dpLink.state.twin", timeout=20000)
    return page.evaluate("dpLink.id")


def auto_position(page) -> None:
    def pressed():
        if page.get_attribute("[data-mode=auto_position]", "aria-pressed") == "true":
            return True
        page.click("[data-mode=auto_position]")       # refused until the observer has its first fix
        return False
    wait_until(pressed, timeout=10, interval=0.3, what="Auto position on both runs")


def test_twin_setpoint_moves_both_and_the_page_shows_the_servers_ratio(page, srv):
    sid = start_twin(page, srv)
    info = httpx.get(f"{srv.url}/api/sessions/{sid}").json()
    assert info["twin"] == {"a": {"allocation": "pinv", "alpha_max_deg": None},
                            "b": {"allocation": "rudder", "alpha_max_deg": 32.0}}
    auto_position(page)
    page.fill("#sp-n", "0")
    page.fill("#sp-e", "0.3")
    page.fill("#sp-h", "0")
    page.click("#sp-apply")
    st = wait_until(lambda: (s := srv.state(sid))["gnc"]["setpoint"][1] == 0.3 and s, what="setpoint on A")
    assert st["b"]["gnc"]["setpoint"][:2] == [0.0, 0.3]              # the same command reached B
    t_set = st["t"]
    wait_until(lambda: srv.state(sid)["t"] > t_set + 3.0, timeout=10, what="3 s of the step")
    # Freeze the twin, then the number on the page must be the server's ratio of the frozen frame.
    page.evaluate("dpLink.command('pause')")
    frozen = srv.state(sid)
    wait_until(lambda: page.get_attribute("#ratio-total", "data-t") == repr(frozen["t"]) or
               float(page.get_attribute("#ratio-total", "data-t") or -1) == frozen["t"], what="the paused frame")
    ratio = frozen["twin"]["ratio"]["total"]
    assert page.inner_text("#ratio-total") == f"{ratio:.3f}"
    assert ratio < 0.6                                 # the rudders save energy during the step
    # The paused frame refreshes the smaller figures too; it may come up to one frame period after the last
    # running frame of the same step (a command's frame keeps to the client's rate).
    mains = f"{frozen['twin']['ratio']['mains']:.3f}"
    wait_until(lambda: page.inner_text("[data-ratio=mains]") == mains, what="the paused frame's figures")
    wait_until(lambda: "mWh" in page.inner_text("#e-a") and "kWh" in page.inner_text("#ef-b"), what="energy table")
    assert "λ = 70" in page.inner_text("#froude") and "2.4010·10^7" in page.inner_text("#froude")
    assert "A: pseudo-inverse" in page.inner_text("#th-a") and "rudder α 32°" in page.inner_text("#th-b")
    # both vessels are on the plot's readout, with their errors from the setpoint
    assert page.inner_text("#ab-err [data-run=a]").startswith("A: ") and "mm" in page.inner_text("#ab-err [data-run=b]")
    # the CSV download is the same comparison
    with page.expect_download() as dl:
        page.click("#export-csv")
    rows = list(csv.DictReader(io.StringIO(Path(dl.value.path()).read_text())))
    assert float(rows[-1]["t_s"]) == frozen["t"]
    assert float(rows[-1]["ratio_energy_total_b_over_a"]) == ratio
    assert dl.value.suggested_filename.endswith(".csv")


def test_the_ab_view_on_the_supply_vessel_shows_its_five_thrusters_at_full_scale(page, srv):
    page.goto(f"{srv.url}/ab.html?scenario=supply-calm&seed=1&a=pinv&b=rudder&b_alpha=32&start=1")
    page.wait_for_function("window.dpLink && dpLink.connected && dpLink.state && dpLink.state.twin", timeout=20000)
    sid = page.evaluate("dpLink.id")
    auto_position(page)
    wait_until(lambda: page.inner_text("#sway-step") == "Sway step +19.8 m", what="the Froude-scaled step")
    before = srv.state(sid)["gnc"]["setpoint"][1]
    page.click("#sway-step")
    wait_until(lambda: abs(srv.state(sid)["gnc"]["setpoint"][1] - before - 19.8) < 0.01,
               what=f"the setpoint 19.8 m east of {before}")
    names = ["port_main", "stbd_main", "bow_1", "bow_2", "azimuth"]
    assert page.eval_on_selector_all("#ab-bars .ab-bar", "bs => bs.map(b => b.id)") == [f"bar-{n}" for n in names]
    wait_until(lambda: "Wh" in page.inner_text("#e-a") and "mWh" not in page.inner_text("#e-a"), what="energy")
    assert page.is_hidden("#ef-a") and page.inner_text("#e-label") == "energy"     # no model scale to convert
    assert page.inner_text("#froude").startswith("full-scale vessel")
    assert page.inner_text("[data-ratio=azimuth]") not in ("", "—")
    assert "\u2009m ·" in page.inner_text("#ab-err [data-run=a]")            # metres, not millimetres


def test_allocation_page_button_starts_a_twin_in_one_action(page, srv):
    page.goto(f"{srv.url}/allocation.html?scenario=calm&seed=7")
    page.wait_for_function("window.dpLink && dpLink.connected && dpLink.state", timeout=20000)
    single = page.evaluate("dpLink.id")
    page.select_option("#ab-a", "pinv")
    page.select_option("#ab-b", "rudder")
    page.fill("#ab-alpha", "20")
    page.click("#ab-start")
    page.wait_for_url("**/ab.html?*")
    page.wait_for_function("window.dpLink && dpLink.state && dpLink.state.twin", timeout=20000)
    sid = page.evaluate("dpLink.id")
    assert sid != single
    info = httpx.get(f"{srv.url}/api/sessions/{sid}").json()
    assert (info["scenario"], info["seed"]) == ("calm", 7)
    assert info["twin"]["b"] == {"allocation": "rudder", "alpha_max_deg": 20.0}
    assert "session=" + sid in page.url                      # a reload joins the twin instead of starting another
    wait_until(lambda: "rudder α 20°" in page.inner_text("#th-b"), what="the runs' labels")


def test_thesis_run_button_shows_progress_table_and_plot(page, srv):
    page.goto(f"{srv.url}/ab.html")
    page.click("#thesis-run")
    seen = set()

    def done():
        seen.add(page.get_attribute("#thesis-progress", "aria-valuenow"))
        return page.evaluate("!!window.thesisResult")
    wait_until(done, timeout=60, interval=0.2, what="the thesis run")
    assert len(seen) >= 2                          # the bar moved on the way
    st = page.evaluate("window.thesisResult")
    r32 = st["result"]["ratios_to_alpha0"]["32"]
    cell = page.inner_text("#thesis-table tr[data-alpha='32'] td[data-key=peak_main] b")
    assert cell == f"{r32['peak_main']:.3f}" and 0.11 <= r32["peak_main"] <= 0.19
    assert page.inner_text("#thesis-table tr[data-alpha='32'] td[data-key=peak_bow] b") == f"{r32['peak_bow']:.3f}"
    assert "15 %" in page.inner_text("#thesis-table .thesis-row")
    assert page.inner_text("#thesis-progress b").startswith("done in")
    page.wait_for_function("document.getElementById('thesis-plot').naturalWidth > 1000")
    assert page.inner_text("#thesis-checks").startswith("acceptance")
    assert "--alpha-max 0 10 20 32" in page.inner_text("#thesis-cmd")


# ---------------------------------------------------------------------- screenshot
def screenshot(out: Path) -> None:
    from playwright.sync_api import sync_playwright
    out.mkdir(parents=True, exist_ok=True)
    with ServerProcess(["--workers", "1", "--no-viser"]) as srv, sync_playwright() as p:
        browser = launch(p)
        page = browser.new_page(viewport={"width": 1366, "height": 768})
        start_twin(page, srv)
        auto_position(page)
        time.sleep(1.0)
        page.click("#sway-step")
        page.click("#thesis-run")
        page.wait_for_function("window.thesisResult", timeout=90000)
        time.sleep(8)
        page.screenshot(path=str(out / "ab.png"), full_page=True)
        browser.close()


if __name__ == "__main__":
    screenshot(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "screenshots")
