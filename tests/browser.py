"""Shared helpers for the browser tests (tests/test_web*.py) and the screenshot script.

- `Server`: the real server (`python -m server`) as a subprocess on a given port (so a test can kill
  and restart it on the same port), readiness by polling GET /api/health, output in a log file.
- `launch(playwright)`: Debian's headless Chromium with the flags verified in shared/spec/stack.md;
  never `playwright install`.

    python tests/browser.py docs/screenshots     # writes operator-day.png, operator-night.png, gains.png
"""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """The console server on 127.0.0.1:port; start() waits for /api/health, stop() ends it."""

    def __init__(self, port: int | None = None, args: list[str] | None = None):
        self.port = port or free_port()
        self.args = args if args is not None else ["--workers", "1", "--viser-port", "0"]
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None
        self.log_path = Path(tempfile.mkstemp(prefix="dpweb-server-", suffix=".log")[1])

    def start(self, timeout: float = 60.0) -> "Server":
        log = self.log_path.open("a")
        cmd = [sys.executable, "-m", "server", "--host", "127.0.0.1", "--port", str(self.port),
               "--log-level", "warning", *self.args]
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                                     env={**os.environ, "PYTHONUNBUFFERED": "1"})
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}; log:\n{self.log()}")
            try:
                if httpx.get(self.url + "/api/health", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.stop()
        raise RuntimeError(f"server not healthy after {timeout} s; log:\n{self.log()}")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.proc = None

    def kill(self) -> None:
        """Hard stop, as a crash would be."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self.proc = None

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def state(self, sid: str) -> dict:
        return httpx.get(f"{self.url}/api/sessions/{sid}/state", timeout=5.0).json()

    def __enter__(self) -> "Server":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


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
    with Server(args=["--workers", "1", "--viser-port", "0"]) as srv, sync_playwright() as p:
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


if __name__ == "__main__":
    screenshots(Path(sys.argv[1] if len(sys.argv) > 1 else ROOT / "docs" / "screenshots"))
