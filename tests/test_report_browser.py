"""The smoke preset's Snakemake report opened in a real browser (headless Chromium through
Selenium): the page renders, every figure and animation in it decodes, and a screenshot is
kept. Needs Debian's chromium and chromium-driver (README, "Tests"); skips without them."""

from __future__ import annotations

import shutil
import time

import numpy as np
import pytest
from PIL import Image

from workflows import SMOKE, snakemake

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(CHROMIUM is None or CHROMEDRIVER is None,
                       reason="needs Chromium and its driver: apt-get install chromium chromium-driver"),
]

#: figures of the smoke run that the report must carry (beside Table I's tables)
FIGURES = ["results/figures/sample_efficiency.png", "results/figures/repertoire_omni.png",
           "results/figures/navigation.png", "results/figures/navigation_paths.png",
           "results/figures/model_accuracy.png", "results/figures/skills_omni.gif",
           "results/figures/navigation_replay_daqd.gif", "results/figures/navigation_replay_qd.gif",
           "results/figures/navigation_replay_qd_upper.gif"]
CATEGORIES = ["Table I: continual acquisition", "Fig. 3: sample efficiency", "Fig. 5: navigation", "Skills"]

# every image result of the report, decoded by the browser from the data the page holds
DECODE_ALL = """
const done = arguments[arguments.length - 1];
const images = Object.entries(results).filter(([name, r]) => r.mime_type.startsWith('image/'));
Promise.all(images.map(([name, r]) => new Promise(resolve => {
  const img = new Image();
  img.onload = () => resolve([name, img.naturalWidth, img.naturalHeight]);
  img.onerror = () => resolve([name, 0, 0]);
  img.src = r.data_uri;
}))).then(done);
"""


@pytest.fixture(scope="module")
def browser():
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1280,900"):
        options.add_argument(arg)
    options.binary_location = CHROMIUM
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_script_timeout(60)
    yield driver
    driver.quit()


def test_report_opens_and_every_figure_loads(smoke, browser, tmp_path):
    from selenium.webdriver.common.by import By

    report = smoke / "results" / "browser_report.html"
    snakemake(smoke, "--configfile", SMOKE, "--report", report.relative_to(smoke))
    browser.get(report.as_uri())
    names = browser.execute_script("return Object.keys(results)")
    missing = [f for f in FIGURES if f not in names]
    assert not missing, f"the report lacks {missing}; it holds {names}"

    decoded = {name: (w, h) for name, w, h in browser.execute_async_script(DECODE_ALL)}
    broken = [name for name, (w, h) in decoded.items() if w == 0 or h == 0]
    assert not broken, f"images the browser cannot decode: {broken}"
    for name in FIGURES:  # the browser sees the picture the pipeline wrote, at its size
        with Image.open(smoke / name) as img:
            assert decoded[name] == img.size, name

    # the app itself renders: the results menu lists every category
    browser.find_element(By.XPATH, "//*[text()='Results']").click()
    time.sleep(0.5)
    text = browser.find_element(By.TAG_NAME, "body").text
    assert all(c in text for c in CATEGORIES), text
    shot = tmp_path / "report.png"
    assert browser.save_screenshot(str(shot))
    with Image.open(shot) as img:
        grey = np.asarray(img.convert("L"))
        assert img.size[0] >= 1000 and len(np.unique(grey)) > 10  # not a blank page
