"""The annotation page in a real headless browser (Debian's chromium + chromedriver, selenium).

One frame is labelled end to end by keys and clicks; the files written are
then read by ``clothgrasp train --labels``.
"""

import json
import os
import shutil

import cv2
import numpy as np
import pytest
from annotate_helpers import running_server, write_frames

from clothgrasp_ros.annotate.frames import simplify_polygon
from clothgrasp_ros.cli import main
from clothgrasp_ros.io.dataset import load_sample, validate_meta

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
TIMEOUT_S = 30

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
if not (os.access(CHROMIUM, os.X_OK) and os.access(CHROMEDRIVER, os.X_OK)):
    pytest.skip(
        f"{CHROMIUM} or {CHROMEDRIVER} missing (apt install chromium chromium-driver, "
        "as tools/setup.sh does)",
        allow_module_level=True,
    )
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402


def make_driver():
    """Headless chromium with the options the project's tests and tools use."""
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1400,900"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)


class Page:
    """Keys and clicks on the annotation page, in image pixels."""

    def __init__(self, driver):
        self.d = driver
        self.wait = WebDriverWait(driver, TIMEOUT_S)
        self.canvas = driver.find_element(By.ID, "view")

    def state(self):
        return self.d.execute_script("return window.annotator.state()")

    def until(self, fn, what):
        return self.wait.until(lambda d: fn(), message=what)

    def loaded(self, name):
        self.until(
            lambda: self.d.find_element(By.TAG_NAME, "body").get_attribute("data-loaded") == name,
            f"frame {name} loaded",
        )

    def keys(self, *keys):
        ActionChains(self.d).send_keys(*keys).perform()

    def _offset(self, uv):
        s = self.state()["scale"]
        w, h = self.canvas.size["width"], self.canvas.size["height"]
        return int(round((uv[0] + 0.5) * s - w / 2)), int(round((uv[1] + 0.5) * s - h / 2))

    def click(self, uv):
        dx, dy = self._offset(uv)
        ActionChains(self.d).move_to_element_with_offset(self.canvas, dx, dy).click().perform()

    def stroke(self, uvs):
        chain = ActionChains(self.d)
        dx, dy = self._offset(uvs[0])
        chain.move_to_element_with_offset(self.canvas, dx, dy).click_and_hold()
        for uv in uvs[1:]:
            dx, dy = self._offset(uv)
            chain.move_to_element_with_offset(self.canvas, dx, dy)
        chain.release().perform()

    def save_state(self):
        return self.d.find_element(By.TAG_NAME, "body").get_attribute("data-save")


@pytest.fixture()
def driver():
    d = make_driver()
    try:
        yield d
    finally:
        d.quit()


def test_label_one_frame_by_keys_and_clicks_then_train(tmp_path, driver):
    frames = tmp_path / "frames"
    labels = tmp_path / "labels"
    truth = write_frames(frames, classes=("shirt", "pants"))
    name, meta, gt_mask = truth[0]
    with running_server(frames, labels) as (base, _):
        driver.get(base + "/")
        page = Page(driver)
        page.loaded("frame_0")
        assert "0 of 2 labelled, 0 skipped" in driver.find_element(By.ID, "progress").text
        assert "broken.pcd" in driver.find_element(By.ID, "unreadable").text

        page.keys("1")  # class shirt
        page.until(lambda: page.state()["cls"] == "shirt", "class by key")

        page.keys("g", "x")  # grasp tool, drop the detector's points, place the truth's
        for gp in meta["grasp_points"]:
            page.click(gp["uv"])
        page.until(lambda: len(page.state()["grasp"]) == 2, "two grasp points")

        poly = simplify_polygon(meta["keypart"]["polygon_uv"], 8)
        page.keys("k", "x")  # key-part tool, clear the prefill, draw the truth's outline
        for uv in poly:
            page.click(uv)
        page.until(lambda: len(page.state()["poly"]) >= 3, "key-part polygon")

        before = page.state()
        page.keys("b")  # brush +: a stroke across the table corner, then undo it
        page.stroke([[5, 110], [30, 110], [50, 112]])
        page.until(lambda: page.state()["maskCount"] > before["maskCount"], "brush stroke")
        ActionChains(driver).key_down(Keys.CONTROL).send_keys("z").key_up(Keys.CONTROL).perform()
        page.until(lambda: page.state()["maskCount"] == before["maskCount"], "undo of the stroke")
        assert page.state()["poly"] == before["poly"] and page.state()["grasp"] == before["grasp"]

        page.until(lambda: page.save_state() == "saved", "autosave")
        state = page.state()
        page.keys("n")
        page.loaded("frame_1")
        page.until(
            lambda: "1 of 2 labelled" in driver.find_element(By.ID, "progress").text, "progress"
        )
        errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert not errors, errors

    written = json.loads((labels / f"{name}.json").read_text())
    validate_meta(written)
    assert written["class"] == "shirt" and written["keypart"]["label"] == "neck_shirt"
    assert len(written["grasp_points"]) == 2
    for gp, want in zip(written["grasp_points"], meta["grasp_points"]):
        assert np.hypot(*np.subtract(gp["uv"], want["uv"])) < 1.5
    assert len(written["keypart"]["polygon_uv"]) == len(state["poly"])
    mask = cv2.imread(str(labels / f"{name}_mask.png"), cv2.IMREAD_GRAYSCALE)
    assert mask.shape == (120, 160) and int((mask > 127).sum()) == state["maskCount"]
    sample = load_sample(frames / f"{name}.pcd", labels=labels)
    assert sample.mask.sum() == state["maskCount"]
    assert not (frames / f"{name}.json").exists()

    model = tmp_path / "model.npz"
    code = main(
        [
            "train",
            "--detector",
            "paper",
            "--dataset",
            str(frames),
            "--labels",
            str(labels),
            "--out",
            str(model),
            "--quiet",
        ]
    )
    assert code == 0 and model.is_file()


def test_skip_and_listing_by_keys(tmp_path, driver):
    frames = tmp_path / "frames"
    write_frames(frames, classes=("tshirt", "pants"), bad=False)
    shutil.rmtree(tmp_path / "labels", ignore_errors=True)
    with running_server(frames, tmp_path / "labels") as (base, _):
        driver.get(base + "/")
        page = Page(driver)
        page.loaded("frame_0")
        page.keys("s")
        page.loaded("frame_1")
        page.until(
            lambda: "0 of 2 labelled, 1 skipped" in driver.find_element(By.ID, "progress").text,
            "skip",
        )
        page.keys(Keys.ARROW_LEFT)
        page.loaded("frame_0")
