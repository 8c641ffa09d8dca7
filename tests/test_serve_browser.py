"""`uad-lite serve` in a real headless Chromium (Debian's), driven by playwright, on the real default model.

Reports (prints, never asserts) the time from upload to the first map and per extra instruction, with the
library's own times for the same work in the same run as the baseline.
"""

import base64
import io
import json
import os
import shutil
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest
from PIL import Image

import uad_lite
from uad_lite.assets import COFFEE

try:
    from playwright import sync_api
except ImportError:
    sync_api = None

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
INSTRUCTIONS = ["inside of the cup -- region to pour liquid into", "handle of the cup -- region to grasp and lift",
                "saucer -- region to put the cup down on"]


def require(what: str, present: bool) -> None:
    """Skip when a browser test's tool is missing locally; in CI (where .ci/run installs it) fail."""
    if not present:
        message = f"{what} is not installed (.ci/run installs it: apt-get install chromium; pip install playwright)"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)


def chromium() -> str | None:
    return shutil.which("chromium") or (os.path.exists("/usr/bin/chromium") and "/usr/bin/chromium") or None


@pytest.fixture()
def server(default_bundle, tmp_path):
    """`uad-lite serve` in a subprocess on a free port of 127.0.0.1; yields its URL."""
    log = tmp_path / "serve.log"
    with open(log, "w") as stderr:
        process = subprocess.Popen([sys.executable, "-m", "uad_lite", "serve", "--port", "0", "--bundle",
                                    str(default_bundle.path)], stdout=subprocess.PIPE, stderr=stderr, text=True)
    try:
        line = process.stdout.readline()
        assert "http://127.0.0.1:" in line, (line, log.read_text())
        yield line.split()[2]
    finally:
        process.terminate()
        process.wait(timeout=30)


def ms(seconds: float) -> str:
    return f"{seconds * 1000:.0f} ms"


def times(seconds: dict) -> str:
    return f"{ms(seconds['wall'])} (page {ms(seconds['page'])}, server {ms(seconds['server'])})"


def api_info(url: str) -> dict:
    with urllib.request.urlopen(f"{url}/api/info", timeout=30) as response:
        return json.load(response)


def canvas_pixels(page, card: int) -> np.ndarray:
    """What the page draws for the `card`-th map (1-based), as an H x W x 3 array."""
    url = page.evaluate(f"document.querySelector('.card:nth-child({card}) canvas').toDataURL('image/png')")
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))).convert("RGB"))


def peak_of(page, card: int) -> tuple[int, int]:
    x, y = page.get_attribute(f".card:nth-child({card})", "data-peak").split(",")
    return int(x), int(y)


def wait_for_image(page, image: str, same: bool) -> None:
    """Wait until the page has set an image (`image` if `same`, another one if not) and drawn every map on it."""
    page.wait_for_function("""([image, same]) => (document.getElementById('drop').dataset.image === image) === same
        && [...document.querySelectorAll('.card')].every(card => card.dataset.state === 'done')""",
                           arg=[image, same], timeout=60_000)


def backbone_passes(page) -> int:
    return int(page.get_attribute("#status", "data-backbone-passes"))


def assert_shows_a_map(pixels: np.ndarray, photo: np.ndarray, peak: tuple[int, int], top: float) -> None:
    """The overlay colours a region of the photo: not nothing, not everything (the peak's marker left out), as
    strongly as the map's maximum `top` says (the overlay draws the values as they are: 50 levels at 1)."""
    assert pixels.shape == photo.shape
    heat = np.abs(pixels.astype(np.int16) - photo).mean(axis=2)
    yy, xx = np.mgrid[:heat.shape[0], :heat.shape[1]]
    heat = heat[(xx - peak[0]) ** 2 + (yy - peak[1]) ** 2 > 30 ** 2]
    lit = float((heat > 20).mean())
    assert heat.max() > 50 * top and 0.01 < lit < 0.5, (heat.max(), top, lit)


def add_instruction(page, text: str, cards: int) -> dict:
    """Type an instruction, press Enter, wait until its map is drawn. Seconds: "wall" from typing to the map
    on the test's clock, "page" from the request to the drawn map as the page measures it, "server"."""
    start = time.perf_counter()
    page.fill("#instruction", text)
    page.press("#instruction", "Enter")
    page.wait_for_selector(f".card:nth-child({cards})[data-state=done]", timeout=60_000)
    wall = time.perf_counter() - start
    return {"wall": wall, **{part: float(page.get_attribute("#status", f"data-{part}-ms")) / 1000
                             for part in ("page", "server")}}


def library_times(bundle) -> list[float]:
    """The baseline, in a fresh process as the server's: features + first map, then one more map (seconds)."""
    code = ("import sys, time, uad_lite; from uad_lite.assets import COFFEE; m = uad_lite.load(sys.argv[1]); "
            "t0 = time.perf_counter(); f = m.features(COFFEE); m.maps(f, [sys.argv[2]]); t1 = time.perf_counter(); "
            "m.maps(f, [sys.argv[3]]); print(t1 - t0, time.perf_counter() - t1)")
    done = subprocess.run([sys.executable, "-c", code, str(bundle.path), *INSTRUCTIONS[:2]], capture_output=True,
                          text=True, timeout=300, check=True)
    return [float(t) for t in done.stdout.split()]


@pytest.mark.slow
def test_the_page_in_a_real_browser(server, default_bundle, tmp_path, capsys):
    require("Debian's chromium", chromium() is not None)
    require("playwright's Python package", sync_api is not None)
    (tmp_path / "notes.txt").write_text("not a photo")
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch_persistent_context(
            str(tmp_path / "profile"), executable_path=chromium(), headless=True, args=CHROMIUM_ARGS,
            viewport={"width": 1240, "height": 660}, accept_downloads=True)
        try:
            page = browser.new_page()
            page.goto(server)
            page.wait_for_selector("#examples button")

            page.set_input_files("#file", str(tmp_path / "notes.txt"))  # bad input: one line, server lives on
            page.wait_for_function("document.getElementById('message').textContent.includes('not an image')")

            start = time.perf_counter()
            page.set_input_files("#file", str(COFFEE))
            page.wait_for_selector("#drop[data-image]", timeout=60_000)
            upload = time.perf_counter() - start
            image = page.get_attribute("#drop", "data-image")
            assert page.text_content("#message") == ""

            page.fill("#instruction", "   ")
            page.press("#instruction", "Enter")
            page.wait_for_function("document.getElementById('message').textContent.includes('instruction is empty')")

            first = add_instruction(page, INSTRUCTIONS[0], 1)
            photo = np.asarray(Image.open(COFFEE).convert("RGB")).astype(np.int16)
            shown = canvas_pixels(page, 1)
            assert_shows_a_map(shown, photo, peak_of(page, 1), float(page.get_attribute(".card:nth-child(1)", "data-max")))
            assert backbone_passes(page) == 1

            extra = [add_instruction(page, text, i + 2) for i, text in enumerate(INSTRUCTIONS[1:])]
            assert backbone_passes(page) == 1 and api_info(server)["backbone_passes"] == 1  # no new pass
            assert not np.array_equal(canvas_pixels(page, 2), shown)  # another instruction, another map

            page.hover(".card:nth-child(1) canvas", position={"x": 120, "y": 60})
            assert "value at (" in page.text_content(".card:nth-child(1) .readout")
            page.fill("#threshold", "0.3")
            assert "mask(0.30)" in page.text_content(".card:nth-child(1) .stats")
            assert canvas_pixels(page, 1).mean() < shown.mean() - 10  # what lies below 0.3 is darkened
            with page.expect_download() as download:
                page.click(".card:nth-child(1) a.npy")
            download.value.save_as(tmp_path / "map.npy")
            values = np.load(tmp_path / "map.npy")
            y, x = np.unravel_index(values.argmax(), values.shape)
            assert values.shape == (400, 600) and peak_of(page, 1) == (x, y)
            page.fill("#threshold", "0")
            screenshot = tmp_path / "serve.png"
            page.screenshot(path=str(screenshot), full_page=True)

            page.click("#examples button:text('chelsea')")  # another image: every instruction again, one pass
            wait_for_image(page, image, same=False)
            assert backbone_passes(page) == 2 and len(page.query_selector_all(".card")) == 3
            page.click("#examples button:text('coffee')")  # its features are still cached
            wait_for_image(page, image, same=True)
            assert backbone_passes(page) == 2
            np.testing.assert_array_equal(canvas_pixels(page, 1), shown)
        finally:
            browser.close()
    library_first, library_extra = library_times(default_bundle)
    with capsys.disabled():
        print(f"\nserve in Chromium: upload to first map {ms(upload + first['wall'])} (upload {ms(upload)}, then "
              f"{times(first)}); each extra instruction: " + "; ".join(times(t) for t in extra)
              + f". Library in a fresh process: features + map {ms(library_first)}, another map {ms(library_extra)}. "
              f"Screenshot: {screenshot}")
