"""eventbot-mission --view in a real headless browser: Debian's chromium (installed by ``make test``, see the
Makefile's DEB_PACKAGES) driven by Playwright through its ``executable_path``, loads Rerun's web viewer from the
mission's own server while a short mission runs; the viewer's own state (``save_recording()``: the recording it
received, as RRD) must hold the map, the camera image and the robot's pose."""

from __future__ import annotations

import base64
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
WANTED = {"/map/grid", "/camera/image", "/map/robot"}

# the recording the viewer holds, as base64 (a byte array through JSON would be one number per byte)
SAVE_JS = """() => {
  const b = window._handle.save_recording();
  let s = "";
  for (let i = 0; i < b.length; i += 0x8000) s += String.fromCharCode.apply(null, b.subarray(i, i + 0x8000));
  return btoa(s);
}"""


def _need_browser():
    missing = "chromium is not installed (Debian package chromium; `make test` installs it)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing = "playwright is not installed (the [dev] extra)"
    else:
        if CHROMIUM:
            return
    if os.environ.get("CI"):
        pytest.fail(missing + ": CI must run the live-view browser test")
    pytest.skip(missing)


def _entities(rrd: bytes) -> set[str]:
    from rerun.chunk import RrdReader

    with tempfile.NamedTemporaryFile(suffix=".rrd") as f:
        f.write(rrd)
        f.flush()
        return {str(c.entity_path) for c in RrdReader(f.name).stream()}


def _url(proc: subprocess.Popen, timeout: float) -> str:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            raise AssertionError(
                f"eventbot-mission ended (exit {proc.wait()}) before printing the live view URL"
            )
        m = re.search(r"live view: (http://\S+)", line)
        if m:
            return m.group(1)
    raise AssertionError("no live view URL printed")


def _wait_entities(page, timeout: float) -> set[str]:
    end, seen = time.monotonic() + timeout, set()
    while time.monotonic() < end:
        try:
            seen = _entities(base64.b64decode(page.evaluate(SAVE_JS)))
        except Exception:  # no recording in the viewer yet  # noqa: BLE001
            seen = set()
        if WANTED <= seen:
            return seen
        time.sleep(1.0)
    return seen


def test_the_live_view_shows_the_mission_in_a_headless_browser(tmp_path):
    _need_browser()
    from playwright.sync_api import sync_playwright

    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "behaviors.cli", "--max-sim-time", "5", "--camera-size", "160x120"]
    cmd += ["--view", "--view-port", "0", "--view-hold", "120", "--out", str(run)]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM,
                args=["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"],
            )
            page = browser.new_page(viewport={"width": 1280, "height": 720})
            url = _url(proc, 60)
            assert url.startswith("http://127.0.0.1:")
            page.goto(url + "&hide_welcome_screen&persist=0&renderer=webgl")
            assert page.title() == "Rerun Viewer"
            page.wait_for_function("window._handle !== undefined", timeout=90_000)  # the viewer started
            seen = _wait_entities(page, 60)
            assert WANTED <= seen, f"entities in the browser's viewer: {sorted(seen)}"
            assert {"/map/scan", "/tree"} <= seen
            shot = os.environ.get("EVENTBOT_LIVE_VIEW_SCREENSHOT")
            if shot:  # docs/live_view.png: a screenshot of the view once the mission is over
                proc.stdout.readline()  # wait for the run's last progress line
                time.sleep(8)
                page.screenshot(path=shot)
            browser.close()
        proc.send_signal(signal.SIGTERM)  # ends the hold: the run folder is written
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode in (0, 1, 143), (
        out
    )  # its outcome (a budget run out: 1; stopped while running: 143)
    assert WANTED <= _entities((run / "mission.rrd").read_bytes())
