"""``python -m teleop.web.screenshot``: a picture of the browser page, for the README.

Starts ``python -m teleop --web`` on a free loopback port, opens the page in headless
Debian chromium through Playwright (``executable_path=shutil.which("chromium")``; never
``playwright install``), flies the arm forward for a moment, and saves
``figures/web_page.png`` at 1280x800.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time

from playwright.sync_api import sync_playwright

from controller.registry import ROBOTS

from ..outputs import SCREENSHOT_FORMATS, OutputError, check_writable

DEFAULT_OUT = "figures/web_page.png"


def main(argv: list[str] | None = None) -> int:
    """Take the screenshot; return non-zero (one line on stderr) if it cannot."""
    p = argparse.ArgumentParser(prog="python -m teleop.web.screenshot", description=__doc__)
    p.add_argument("--out", default=DEFAULT_OUT, help=f"PNG path (default {DEFAULT_OUT})")
    p.add_argument("--robot", choices=sorted(ROBOTS), default="panda")
    args = p.parse_args(argv)
    try:
        check_writable(args.out, "screenshot", SCREENSHOT_FORMATS)
    except OutputError as exc:
        print(f"screenshot: error: {exc}", file=sys.stderr)
        return 2
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("screenshot: error: no chromium (apt-get install chromium)", file=sys.stderr)
        return 2
    try:
        return take_screenshot(args, chromium)
    except KeyboardInterrupt:  # the app (sent the same Ctrl-C) and chromium are gone
        print("screenshot: interrupted; nothing was written", file=sys.stderr)
        return 130


def take_screenshot(args: argparse.Namespace, chromium: str) -> int:
    """Start the web app, fly it for a second in ``chromium``, save the page to ``args.out``."""
    with tempfile.TemporaryDirectory() as tmp:
        app = subprocess.Popen(
            [sys.executable, "-m", "teleop", "--web", "--port", "0", "--robot", args.robot,
             "--duration", "120", "--log", f"{tmp}/web", "--plot", f"{tmp}/cond.png"],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            match = re.search(r"open (http://\S+)", app.stdout.readline())
            if match is None:
                print("screenshot: error: the app printed no URL", file=sys.stderr)
                return 1
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=chromium, headless=True)
                page = browser.new_page(viewport={"width": 640, "height": 400})
                page.goto(match.group(1))
                page.wait_for_selector("#teleop-role[data-role=control]", timeout=60_000)
                page.keyboard.down("w")
                time.sleep(1.0)
                page.keyboard.up("w")
                # The "software WebGL" notice is about this headless machine, not the page.
                for button in page.locator("button.mantine-Notification-closeButton").all():
                    button.click()
                page.set_viewport_size({"width": 1280, "height": 800})
                time.sleep(4.0)  # software WebGL: a few frames per second at this size
                page.screenshot(path=args.out)
                page.click("button[data-action=quit]")
                browser.close()
            app.wait(timeout=30)
        finally:
            if app.poll() is None:
                app.kill()
    print(f"Wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
