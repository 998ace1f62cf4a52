"""Screenshots of ``clothgrasp annotate`` for docs/annotate.md, on synthetic frames.

Usage: ``.venv/bin/python tools/annotate_screenshots.py [--out docs/images]``

Makes three synthetic 640 x 480 scenes (``clothgrasp_ros.synth``, seed 2026) in
a temporary folder, serves them, opens the page in headless chromium (Debian's
``/usr/bin/chromium`` and ``/usr/bin/chromedriver``, selenium) and writes
``annotate_colour.png`` (colour layer, detector prefill) and
``annotate_depth.png`` (depth layer, the brush tool), each under 300 KB.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from clothgrasp_ros.annotate.frames import FrameStore  # noqa: E402
from clothgrasp_ros.annotate.server import make_server  # noqa: E402
from clothgrasp_ros.io.pcd import write_pcd  # noqa: E402
from clothgrasp_ros.synth import make_sample  # noqa: E402

MAX_BYTES = 300 * 1024


def make_driver():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = "/usr/bin/chromium"
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1400,900"):
        opts.add_argument(arg)
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)


def save_small(png_bytes, path):
    """Write a screenshot as PNG, halving the colours, then the size, until under 300 KB."""
    img = cv2.imdecode(np.frombuffer(png_bytes, np.uint8), cv2.IMREAD_COLOR)
    levels = 32
    while True:
        q = (img // (256 // levels)) * (256 // levels) + (128 // levels)
        ok, buf = cv2.imencode(".png", q, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        if len(buf) <= MAX_BYTES or levels <= 8:
            break
        levels //= 2
    while len(buf) > MAX_BYTES:
        q = cv2.resize(q, None, fx=0.8, fy=0.8, interpolation=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".png", q, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    with open(path, "wb") as f:
        f.write(buf.tobytes())
    print(f"wrote {path} ({len(buf) // 1024} KB)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "images"))
    args = ap.parse_args(argv)
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    with tempfile.TemporaryDirectory() as tmp:
        frames = os.path.join(tmp, "frames")
        os.makedirs(frames)
        for i, cls in enumerate(("shirt", "tshirt", "pants")):
            cloud, _, _ = make_sample(cls, 2026 + i)
            write_pcd(os.path.join(frames, f"synthetic_{cls}.pcd"), cloud)
        server = make_server(FrameStore(frames, os.path.join(tmp, "labels")))
        threading.Thread(target=server.serve_forever, daemon=True).start()
        driver = make_driver()
        try:
            host, port = server.server_address[:2]
            driver.get(f"http://{host}:{port}/")
            wait = WebDriverWait(driver, 120)
            body = driver.find_element(By.TAG_NAME, "body")
            wait.until(lambda d: body.get_attribute("data-loaded") == "synthetic_pants")
            save_small(
                driver.get_screenshot_as_png(), os.path.join(args.out, "annotate_colour.png")
            )
            canvas = driver.find_element(By.ID, "view")
            ActionChains(driver).send_keys("d", "b").move_to_element_with_offset(
                canvas, 60, 40
            ).perform()
            save_small(
                driver.get_screenshot_as_png(), os.path.join(args.out, "annotate_depth.png")
            )
        finally:
            driver.quit()
            server.shutdown()
            server.server_close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
