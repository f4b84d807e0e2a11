"""Helpers for the browser tests (the fixtures are in tests/conftest.py) and the screenshot script.

- `launch(playwright)`: Debian's headless Chromium (/usr/bin/chromium) with flags that work without a
  GPU or a sandbox in a container; never `playwright install`.
- `wait_until(predicate)`: poll until something holds.

    python tests/browser.py docs/screenshots     # writes operator-day.png, operator-night.png, gains.png
    python tests/browser.py /tmp/shots --supply  # supply-north-sea.png (console) and supply-3d.png (3D view)
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from server.testing import ServerProcess  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
VIEW = {"width": 1024, "height": 640}     # small pages for the tests: SwiftShader draws on the CPU


def launch(playwright):
    return playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)


def wait_until(predicate, timeout: float = 10.0, interval: float = 0.1, what: str = "condition"):
    """Poll `predicate` until it returns a truthy value; that value is returned."""
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        last = predicate()
        if last:
            return last
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s waiting for {what} (last: {last!r})")


# ---------------------------------------------------------------------- screenshots
def close_viser_notice(page) -> None:
    """viser's "software WebGL rendering" notice covers the small view in headless Chromium."""
    try:
        page.frame_locator("#view3d").locator("button.mantine-Notification-closeButton").first.click(timeout=5000)
    except Exception:   # no notice: nothing to close
        pass
    time.sleep(1)


def screenshots(out: Path) -> None:
    """Operator screen in day and night palettes, the gains page; 1366x768 as the console targets."""
    from playwright.sync_api import sync_playwright

    out.mkdir(parents=True, exist_ok=True)
    with ServerProcess(["--workers", "1"]) as srv, sync_playwright() as p:
        browser = launch(p)
        page = browser.new_page(viewport={"width": 1366, "height": 768})
        page.goto(f"{srv.url}/?scenario=training&palette=day")
        page.wait_for_function("window.dpLink && window.dpLink.connected", timeout=20000)
        page.click("[data-mode=auto_position]")
        page.wait_for_selector("[data-mode=auto_position][aria-pressed=true]")
        page.evaluate("dpLink.command('speed', {factor: 3})")
        page.fill("#sp-n", "0.6")
        page.fill("#sp-e", "0.4")
        page.fill("#sp-h", "30")
        page.click("#sp-apply")
        time.sleep(5)
        close_viser_notice(page)
        page.screenshot(path=str(out / "operator-day.png"))
        page.click("[data-palette=night]")          # reloads the 3D view in viser's dark mode
        time.sleep(4)
        close_viser_notice(page)
        page.screenshot(path=str(out / "operator-night.png"))
        page.click("[data-palette=day]")
        page.click("nav a[data-page='gains.html']")
        page.wait_for_selector("input[data-key='controller.omega_x']")
        time.sleep(1)
        page.fill("input[data-key='controller.omega_x']", "-1")
        page.keyboard.press("Enter")
        page.wait_for_selector("tr[data-row='controller.omega_x'] .err")
        time.sleep(4)
        page.screenshot(path=str(out / "gains.png"))
        browser.close()


def supply_screenshots(out: Path, size: tuple[int, int] = (1280, 800)) -> None:
    """The supply vessel in Auto position in the North Sea: its console (supply-north-sea.png) and its 3D
    view opened on its own (supply-3d.png)."""
    from playwright.sync_api import sync_playwright

    out.mkdir(parents=True, exist_ok=True)
    with ServerProcess(["--workers", "1"]) as srv, sync_playwright() as p:
        browser = launch(p)
        page = browser.new_page(viewport={"width": size[0], "height": size[1]})
        page.goto(f"{srv.url}/?scenario=supply-north-sea&palette=day")
        page.wait_for_function("window.dpLink && window.dpLink.connected", timeout=20000)
        page.click("[data-mode=auto_position]")
        page.wait_for_selector("[data-mode=auto_position][aria-pressed=true]")
        time.sleep(8)
        close_viser_notice(page)
        page.screenshot(path=str(out / "supply-north-sea.png"))
        port = page.evaluate("fetch('/api/viser').then((r) => r.json()).then((v) => v.port)")
        sid = page.evaluate("dpLink.id")
        view = browser.new_page(viewport={"width": size[0], "height": size[1]})
        view.goto(f"http://127.0.0.1:{port}/?websocket=ws://127.0.0.1:{port}/s/{sid}&hideViserLogo")
        time.sleep(6)
        view.evaluate("document.querySelectorAll('button.mantine-Notification-closeButton').forEach((b) => b.click())")
        view.mouse.move(size[0] * 0.4, size[1] * 0.5)
        for _ in range(4):                   # closer than the console panel's start pose
            view.mouse.wheel(0, -200)
            time.sleep(0.3)
        time.sleep(3)
        view.screenshot(path=str(out / "supply-3d.png"))
        browser.close()


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else ROOT / "docs" / "screenshots")
    if "--supply" in sys.argv:
        supply_screenshots(target)
    else:
        screenshots(target)
