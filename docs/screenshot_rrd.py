"""A screenshot of a recording in Rerun's web viewer, headless (how the README's picture and the
issue notes' screenshots are made). Needs Debian's chromium (`apt-get install chromium`) and
Playwright in any venv (`pip install playwright`; no browser download: the system chromium is
used, WebGL through SwiftShader).

    tiltgcs view flight.rrd --web-port 9095 --grpc-port 9885 &
    python docs/screenshot_rrd.py http://127.0.0.1:9095/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9885%2Fproxy out.png

The data of a ~3 MB recording is drawn ~25 s after the page opens on the 2-core machine (software
rendering); the script waits ``--wait`` s (default 40)."""

from __future__ import annotations

import argparse
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("url")
    ap.add_argument("out")
    ap.add_argument("--wait", type=float, default=40.0)
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=args.chromium, headless=True,
                                    args=["--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                                          "--ignore-gpu-blocklist"])
        page = browser.new_page(viewport={"width": 1600, "height": 1000})
        t0 = time.monotonic()
        page.goto(args.url)
        time.sleep(args.wait)
        page.screenshot(path=args.out)
        print(f"wrote {args.out} ({time.monotonic() - t0:.1f} s after opening)")
        browser.close()


if __name__ == "__main__":
    main()
