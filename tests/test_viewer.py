"""The viewer page in a real headless browser (Chromium through Selenium and Debian's chromedriver):
it loads offline, the robot is drawn and moves when the time slider is stepped through the DOM, the
console shows no error and nothing is fetched. Skips with one line where no Chromium is installed."""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from ocp.viz.browser import CHROMIUM_FLAGS, find_chromedriver, find_chromium
from ocp.plan.plan import Plan
from ocp.viz.page import comparison_html, write_viewer

from vizdata import with_capsules, write_plan

CHROMIUM, DRIVER = find_chromium(), find_chromedriver()
NO_BROWSER = "no Chromium/chromedriver here (apt-get install chromium chromium-driver)"
# CI sets REORIENT_REQUIRE_BROWSER=1 (.ci/run installs the browser): there a missing browser fails instead of skipping
REQUIRED = os.environ.get("REORIENT_REQUIRE_BROWSER") == "1"
needs_browser = pytest.mark.skipif((CHROMIUM is None or DRIVER is None) and not REQUIRED, reason=NO_BROWSER)


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    base = tmp_path_factory.mktemp("viewer")
    return (write_plan(base / "planar", "planar3", 1.23), write_plan(base / "spatial", "spatial4", 0.9),
            write_plan(base / "tree", "solo12", 0.8))


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    if CHROMIUM is None or DRIVER is None:
        assert not REQUIRED, NO_BROWSER
        pytest.skip(NO_BROWSER)
    if REQUIRED:
        from selenium import webdriver
    else:
        webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install -e '.[test]')")
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('profile')}")
    options.add_argument("--window-size=1280,900")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=DRIVER), options=options)
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()


def _open(driver, page):
    from selenium.webdriver.support.ui import WebDriverWait
    driver.get_log("browser")  # drop what an earlier page left
    driver.get(page.as_uri())
    WebDriverWait(driver, 60).until(lambda d: d.execute_script("return document.body.dataset.ready") == "1")


def _step_slider(driver, t: float) -> None:
    """Move the time slider as a user would (value, then an input event) and wait for the frame."""
    from selenium.webdriver.support.ui import WebDriverWait
    slider = driver.find_element("id", "time")
    driver.execute_script("arguments[0].value = arguments[1]; arguments[0].dispatchEvent(new Event('input'));",
                          slider, str(t))
    WebDriverWait(driver, 20).until(
        lambda d: abs(float(d.execute_script("return document.body.dataset.shownTime")) - float(slider.get_attribute("value"))) < 1e-5)


def _canvas_pixels(driver, index: int = 0) -> np.ndarray:
    from PIL import Image
    canvas = driver.find_element("css selector", f"#view-{index} canvas")
    return np.asarray(Image.open(io.BytesIO(canvas.screenshot_as_png)).convert("RGB")).astype(int)


def _robot_pixels(rgb: np.ndarray) -> tuple[int, int]:
    """(pixels of the reference body's red, pixels of the other links' blue) in a view."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    red = (r > 120) & (r > g + 60) & (r > b + 60)
    blue = (b > 90) & (b > r + 40) & (g < b)
    return int(red.sum()), int(blue.sum())


def _assert_clean(driver) -> None:
    severe = [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]
    assert not severe, severe
    assert driver.find_element("id", "status").text == ""  # WebGL was there
    fetched = driver.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
    assert all(name.startswith(("blob:", "data:")) for name in fetched), fetched


@needs_browser
@pytest.mark.parametrize("which, capsules", [("planar", False), ("spatial", False), ("spatial", True), ("tree", False)])
def test_viewer_draws_the_robot_and_it_moves(browser, plans, tmp_path, which, capsules):
    """Chains with and without capsules, and a tree (solo12: 13 links, its own capsules)."""
    directory = plans[("planar", "spatial", "tree").index(which)]
    plan = Plan.read(directory)
    if capsules:
        plan = Plan.read(directory, robot=with_capsules(plan.robot))
    page = write_viewer(plan, tmp_path / "view.html")
    _open(browser, page)
    _step_slider(browser, 0.0)
    start = _canvas_pixels(browser)
    _step_slider(browser, 0.5 * plan.duration)
    middle = _canvas_pixels(browser)
    assert start.shape == middle.shape and start.shape[0] > 200 and start.shape[1] > 300
    for rgb in (start, middle):
        red, blue = _robot_pixels(rgb)
        assert red > 150 and blue > 300, (red, blue)
    changed = np.any(np.abs(start - middle) > 40, axis=2)
    assert changed.sum() > 500, changed.sum()
    # the readout follows the slider: at mid-plan it shows the re-simulated attitude error of that time
    text = browser.find_element("id", "readout-0").text
    assert re.match(r"t = \d+\.\d\d s, attitude error \d+\.\d\d deg", text), text
    _assert_clean(browser)


@needs_browser
def test_plot_axes_have_round_ticks_and_an_error_never_below_zero(browser, plans, tmp_path):
    page = write_viewer(Plan.read(plans[0]), tmp_path / "view.html")
    _open(browser, page)
    plots = browser.find_elements("css selector", "canvas.plot")
    assert len(plots) == 4
    for plot in plots:
        ticks = json.loads(plot.get_attribute("data-ticks"))
        lo, hi = json.loads(plot.get_attribute("data-range"))
        assert len(ticks) >= 3 and all(lo <= v <= hi for v in ticks)
        step = ticks[1] - ticks[0]
        mantissa = step / 10 ** np.floor(np.log10(step) + 1e-9)
        assert min(abs(mantissa - m) for m in (1, 2, 5)) < 1e-9, ticks
        assert np.allclose(np.diff(ticks), step) and np.allclose(np.round(np.array(ticks) / step), np.array(ticks) / step)
    lo, _ = json.loads(plots[-1].get_attribute("data-range"))   # the attitude error to the target
    assert lo == 0.0 and json.loads(plots[-1].get_attribute("data-ticks"))[0] == 0
    assert int(browser.execute_script("return document.body.dataset.height")) == \
        browser.execute_script("return document.documentElement.scrollHeight")
    _assert_clean(browser)


@needs_browser
def test_comparison_page_shows_every_plan_on_one_clock(browser, plans, tmp_path):
    a, b = Plan.read(plans[0], label="first"), Plan.read(plans[1], label="second")
    page = tmp_path / "comparison.html"
    page.write_text(comparison_html([a, b], "two plans", ["method", "duration s"],
                                    [["first", f"{a.duration:.3f}"], ["second", f"{b.duration:.3f}"]]))
    _open(browser, page)
    slider = browser.find_element("id", "time")
    assert float(slider.get_attribute("max")) == pytest.approx(max(a.duration, b.duration))
    _step_slider(browser, 0.0)
    before = [_canvas_pixels(browser, i) for i in (0, 1)]
    _step_slider(browser, 0.45)
    after = [_canvas_pixels(browser, i) for i in (0, 1)]
    for x, y in zip(before, after):
        assert sum(_robot_pixels(x)) > 300
        assert np.any(np.abs(x - y) > 40, axis=2).sum() > 200
    assert "first" in browser.find_element("id", "tables").text
    _assert_clean(browser)


def test_page_is_self_contained(plans, tmp_path):
    page = write_viewer(Plan.read(plans[0]), tmp_path / "view.html").read_text()
    # no URL the browser would fetch: no src/href attributes, no http(s) imports
    assert not re.search(r"""<(script|link|img|iframe)[^>]*\s(src|href)=""", page)
    assert "import(" in page and "three.js 0.170.0" in page and "Permission is hereby granted" in page
    data = json.loads(re.search(r'<script id="reorient-data" type="application/json">(.*?)</script>', page, re.S)
                      .group(1))
    plan = data["plans"][0]
    assert len(plan["frames"]) == len(plan["t"]) and plan["t"][-1] == pytest.approx(1.23)
    assert len(plan["frames"][0]["p"]) == 3  # one polyline per link


def _page_data(page: str) -> dict:
    return json.loads(re.search(r'<script id="reorient-data" type="application/json">(.*?)</script>', page, re.S)
                      .group(1))


def test_comparison_page_draws_a_hidden_curve_wide_under_a_dashed_one(plans):
    """Two methods with the same motion (the adaptive method replays the gradient method's): the first
    one's error curve would lie exactly under the second's, so it is drawn wide, and says so."""
    same = [Plan.read(plans[0], label=name) for name in ("gradient", "other", "adaptive")]
    other = Plan.read(plans[1], label="other")
    data = _page_data(comparison_html([same[0], other, same[2]], "three", ["method"], [["gradient"]]))
    curves = [p["curve"] for p in data["plans"]]
    assert curves[0]["label"] == "gradient (wide, under adaptive)" and curves[0]["width"] > curves[2]["width"]
    assert curves[0]["alpha"] < 1 and not curves[0]["dashed"]
    assert curves[1] == {"label": "other", "width": 1.4, "alpha": 1.0, "dashed": False}   # apart: unchanged
    assert curves[2]["label"] == "adaptive" and curves[2]["dashed"]


def test_view_cli(plans, tmp_path):
    out = tmp_path / "page.html"
    proc = subprocess.run([sys.executable, "-m", "ocp.cli", "view", str(plans[0]), "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert out.read_text().startswith("<!DOCTYPE html>")
    proc = subprocess.run([sys.executable, "-m", "ocp.cli", "view", str(plans[0]), "--out", str(tmp_path / "x.png")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and ".html" in proc.stderr


@pytest.mark.parametrize("at", ["99", "-1", "1.2301", "nan"])
def test_view_at_outside_the_plan_is_refused_with_the_range(plans, tmp_path, at, capsys):
    from ocp.cli import main
    code = main(["view", str(plans[0]), "--out", str(tmp_path / "v.html"), "--screenshot", str(tmp_path / "v.png"),
                 "--at", at])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert f"--at {at} is outside the plan; give a time in [0, 1.23] s" in err
    assert not (tmp_path / "v.html").exists()   # refused before anything is written


@needs_browser
def test_view_screenshot_at_a_time(plans, tmp_path):
    from PIL import Image
    shots = []
    for at in ("0", "0.6"):
        png = tmp_path / f"shot{at}.png"
        proc = subprocess.run([sys.executable, "-m", "ocp.cli", "view", str(plans[0]), "--out", str(tmp_path / "v.html"),
                               "--screenshot", str(png), "--at", at], capture_output=True, text=True, timeout=180)
        assert proc.returncode == 0, proc.stderr
        with Image.open(png) as im:
            assert im.size[0] == 1280 and im.size[1] > 900   # the whole page, not the first 900 px of it
            shots.append(np.asarray(im.convert("RGB")).astype(int))
    for shot in shots:   # it ends below the footer, in the page's white margin: no table row cut in two
        assert np.all(shot[-8:] > 240)
        assert np.any(shot[-60:-8] < 200)
    assert all(sum(_robot_pixels(s)) > 1000 for s in shots)
    assert np.any(np.abs(shots[0] - shots[1]) > 40, axis=2).sum() > 500  # #t=0.6 opened the page at 0.6 s
