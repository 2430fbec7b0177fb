"""The viewer in a real browser: headless Chromium (Debian's ``chromium``) driven by
Playwright for Python, on a small three-step series served in this process.

What a person does is what the tests do: load the page, wait for the first image, drag
(mouse or finger) to orbit, drag a range slider's thumb, step the time slider and the AO
slider, close the tab and come back, open two tabs, save the image and the camera. A
forged message sent over the page's own connection (as a hostile page could) checks that
the server refuses out-of-range values. Images are compared as the browser shows them
(screenshots of the canvas left of the control panel).
"""

from __future__ import annotations

import io
import math
import os
import re
import shutil
import socket
import time

import numpy as np
import pytest

from cgt_drjit.io import load_series, write_npz
from cgt_drjit.particles import ParticleSet
from cgt_drjit.viewer.app import Viewer, ViewerOptions
from cgt_drjit.viewer.scene import SceneSource
from cgt_drjit.viewer.state import MAX_AO, ViewSettings

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
if CHROMIUM is None and not os.environ.get("CI"):
    pytest.skip("Debian's chromium is not installed (the README's set-up command installs it)",
                allow_module_level=True)  # fmt: skip
sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright

VIEWPORT = {"width": 900, "height": 600}
IMAGE = {"x": 0, "y": 0, "width": 540, "height": 600}  # the canvas left of the panel
TIMEOUT_S = 90.0
STATS = re.compile(r"hit pixels: (\d+) · frame (\d+) · (final|refining)")


CAPTURE_SOCKET = """() => {
  const send = WebSocket.prototype.send;
  WebSocket.prototype.send = function (data) {
    self.__socket = this;
    return send.call(this, data);
  };
}"""


def step_particles(k: int, n: int = 3000) -> ParticleSet:
    rng = np.random.default_rng(k)
    pos = rng.random((n, 3)) * 10
    pos[:, 0] += 3.0 * k  # every step is visibly elsewhere
    return ParticleSet(pos, 0.3, {"temperature": rng.random(n) * 1000, "speed": rng.random(n)})


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def viewer(tmp_path_factory):
    folder = tmp_path_factory.mktemp("series")
    for k in range(3):
        write_npz(folder / f"step{k:02d}.npz", step_particles(k))
    scene = SceneSource(load_series(folder), "series")
    settings = ViewSettings(attribute="temperature", size=256, reduce=2, shadows=2)
    v = Viewer(scene, ViewerOptions(port=free_port(), settings=settings, rest_s=0.1)).start()
    yield v
    v.stop()


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:  # under CI the set-up command must have installed it
        pytest.fail("Debian's chromium is not installed (apt-get install chromium)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture
def page(browser, viewer):
    context = browser.new_context(viewport=VIEWPORT)
    pg = context.new_page()
    pg.workers_seen = []  # viser's client talks to the server from a web worker
    pg.on("worker", pg.workers_seen.append)
    pg.goto(viewer.url)
    yield pg
    context.close()


def stats(pg) -> tuple[int, int, bool] | None:
    """(hit pixels, frame number, final) as the page shows them, None before a frame."""
    text = pg.locator("body").inner_text()
    m = STATS.search(text)
    return (int(m[1]), int(m[2]), m[3] == "final") if m else None


def wait_final(pg, after: int = 0, timeout: float = TIMEOUT_S) -> tuple[int, int, bool]:
    """Wait until the page shows a final frame numbered above ``after``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        s = stats(pg)
        if s is not None and s[1] > after and s[2]:
            pg.wait_for_timeout(400)  # let the browser draw it
            return s
        pg.wait_for_timeout(100)
    raise AssertionError(f"no final frame after frame {after}; the page shows {stats(pg)}")


def shot(pg) -> np.ndarray:
    import imageio.v3 as iio

    return iio.imread(io.BytesIO(pg.screenshot(clip=IMAGE)))[..., :3].astype(np.int16)


def steady_shot(pg, timeout: float = TIMEOUT_S) -> np.ndarray:
    """A screenshot once the browser has drawn the last frame: two shots 300 ms apart that
    agree (the frame counter can show a frame before its image is decoded and drawn)."""
    deadline = time.monotonic() + timeout
    last = shot(pg)
    while time.monotonic() < deadline:
        pg.wait_for_timeout(300)
        now = shot(pg)
        if np.array_equal(now, last):
            return now
        last = now
    raise AssertionError("the page's image kept changing")


def jpeg_sent(rgb: np.ndarray) -> np.ndarray:
    """The image the viewer sends for a linear RGB frame, decoded (8-bit sRGB, its JPEG)."""
    import imageio.v3 as iio
    from viser._scene_api import _encode_image_binary

    from cgt_drjit.viewer.app import JPEG_QUALITY, srgb8_display

    _, data = _encode_image_binary(srgb8_display(rgb), "jpeg", jpeg_quality=JPEG_QUALITY)
    return iio.imread(io.BytesIO(data))[..., :3].astype(np.int16)


def all_passes(pg, server):
    """The server's frame once every pass at rest is accumulated (a final frame may hold
    fewer passes, with noisier shadows), with the page showing it; returns that frame."""
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        last = server.view.last
        if last and last.final and last.passes == server.settings.passes:
            wait_final(pg, after=server.frames - 1)
            return last
        pg.wait_for_timeout(100)
    raise AssertionError(f"no frame with all {server.settings.passes} passes; last {last}")


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels that differ by more than 24/255 in some channel."""
    return float((np.abs(a - b).max(axis=-1) > 24).mean())


def widget_id(pg, label: str) -> str:
    """A widget's id, read from its label in the page."""
    return pg.locator("label", has_text=re.compile(f"^{re.escape(label)}$")).first.get_attribute(
        "for"
    )


def page_of(viewer) -> object:
    deadline = time.monotonic() + 10
    while not viewer.pages and time.monotonic() < deadline:
        time.sleep(0.05)
    return list(viewer.pages.values())[-1]


def settled(pg, viewer, quiet_s: float = 1.0):
    """The page's server side once its first camera poses are rendered to the end and
    nothing changed for ``quiet_s``, with the page showing the last frame."""
    wait_final(pg)
    server = page_of(viewer)
    deadline = time.monotonic() + TIMEOUT_S
    version, since = server.view.version, time.monotonic()
    while time.monotonic() < deadline:
        if server.view.version != version or not viewer.loop.idle():
            version, since = server.view.version, time.monotonic()
        elif time.monotonic() - since > quiet_s:
            wait_final(pg, after=server.frames - 1)
            return server
        pg.wait_for_timeout(100)
    raise AssertionError("the page's view did not settle")


def test_01_page_loads_and_shows_the_first_image(page):
    hits, frame, final = wait_final(page)
    assert hits > 1000 and frame >= 1
    image = shot(page)
    white = (image > 240).all(axis=-1).mean()
    assert 0.05 < white < 0.95, white  # particles on a white background


def test_02_drag_orbits(page, viewer):
    _, frame, _ = wait_final(page)
    before, origin = shot(page), page_of(viewer).view.camera.origin
    page.mouse.move(260, 300)
    page.mouse.down()
    page.mouse.move(360, 280, steps=12)
    page.mouse.up()
    _, frame2, _ = wait_final(page, after=frame)
    assert changed(before, shot(page)) > 0.05
    assert page_of(viewer).view.camera.origin != origin


def test_03_range_slider_culls(page, viewer):
    hits, frame, _ = wait_final(page)
    before = shot(page)
    slider = page.locator(f"[id='{widget_id(page, 'speed')}']")
    upper = slider.locator(".multi-slider-thumb").nth(1)
    box = upper.bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(box["x"] - 0.6 * slider.bounding_box()["width"], box["y"], steps=8)
    page.mouse.up()
    # The slider's last value rendered to the end: a final frame of a value passed during
    # the drag (the viewer renders each as it comes) would show fewer particles culled.
    settled(page, viewer)
    hits2, frame2, _ = wait_final(page, after=frame)
    assert hits2 < 0.9 * hits, (hits, hits2, frame, frame2)
    assert changed(before, shot(page)) > 0.02
    assert "speed" in page_of(viewer).settings.cull


def test_04_time_step_shows_another_step(page, viewer):
    _, frame, _ = wait_final(page)
    before = shot(page)
    thumb = page.locator(f"[id='{widget_id(page, 'Time step')}'] [role=slider]")
    thumb.focus()
    page.keyboard.press("ArrowRight")
    page.keyboard.press("ArrowRight")
    _, frame2, _ = wait_final(page, after=frame)
    assert "step 2/2" in page.locator("body").inner_text()
    assert page_of(viewer).settings.step == 2
    assert changed(before, shot(page)) > 0.05


def test_05_closed_tab_then_reconnect_and_two_tabs(browser, viewer):
    context = browser.new_context(viewport=VIEWPORT)
    first = context.new_page()
    first.goto(viewer.url)
    wait_final(first)
    first.close()  # the server keeps running
    second, third = context.new_page(), context.new_page()
    second.goto(viewer.url)
    third.goto(viewer.url)
    assert wait_final(second)[0] > 1000 and wait_final(third)[0] > 1000
    deadline = time.monotonic() + 20
    while len(viewer.pages) != 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    assert len(viewer.pages) == 2  # the closed tab's page is gone, two are open
    context.close()


def test_06_out_of_range_values_are_refused(page, viewer):
    import msgspec

    wait_final(page)
    refused = len(viewer.refused)
    shadows = widget_id(page, "Shadow rays N")
    colormap = widget_id(page, "Colour map")

    # Take hold of the page's own connection: the worker's socket records itself on its
    # next send (a camera message after a small drag), then carries the forged messages.
    for worker in page.workers_seen:
        worker.evaluate(CAPTURE_SOCKET)
    page.mouse.move(200, 300)
    page.mouse.down()
    page.mouse.move(210, 300, steps=3)
    page.mouse.up()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        owners = [w for w in page.workers_seen if w.evaluate("() => !!self.__socket")]
        if owners:
            worker = owners[0]
            break
        page.wait_for_timeout(100)
    else:
        raise AssertionError("the page's connection sent nothing after a drag")

    def send(message: dict) -> None:
        worker.evaluate("bytes => self.__socket.send(new Uint8Array(bytes))",
                        list(msgspec.msgpack.encode(message)))  # fmt: skip

    send({"type": "GuiUpdateMessage", "uuid": shadows, "updates": {"value": 1000}})
    send({"type": "GuiUpdateMessage", "uuid": colormap, "updates": {"value": "/etc/passwd"}})
    send({"type": "ViewerCameraMessage", "wxyz": [math.nan, 0, 0, 1], "position": [0, 0, 0],
          "fov": 0.7, "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 900,
          "look_at": [0, 0, 0], "up_direction": [0, 0, 1]})  # fmt: skip
    page.get_by_text("Value refused").first.wait_for(timeout=20_000)
    deadline = time.monotonic() + 20
    while len(viewer.refused) < refused + 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    new = viewer.refused[refused:]
    assert any("shadows: 1000 is out of range" in r for r in new), new
    assert any("colormap" in r for r in new) and any("camera" in r for r in new), new
    settings = page_of(viewer).settings
    assert settings.shadows == 2 and settings.colormap == "viridis"
    thumb = page.locator(f"[id='{shadows}'] [role=slider]")
    deadline = time.monotonic() + 20
    while thumb.get_attribute("aria-valuenow") != "2" and time.monotonic() < deadline:
        page.wait_for_timeout(100)
    assert thumb.get_attribute("aria-valuenow") == "2"  # the page shows the value in force


def test_07_save_image_and_camera(page, viewer):
    """The two buttons download the last full frame as PNG and its camera as the JSON of
    the camera contract (which loads back into the same camera)."""
    import imageio.v3 as iio

    from cgt_drjit.camera import Camera
    from cgt_drjit.image_io import encode_png

    wait_final(page)
    last = page_of(viewer).view.last
    with page.expect_download(timeout=30_000) as download:
        page.get_by_role("button", name="Save image").click()
    png = open(download.value.path(), "rb").read()
    assert png == encode_png(last.rgb)
    assert iio.imread(io.BytesIO(png)).shape[:2] == last.rgb.shape[:2]
    with page.expect_download(timeout=30_000) as download:
        page.get_by_role("button", name="Save camera").click()
    import json

    camera = Camera.from_dict(json.loads(open(download.value.path()).read()))
    assert camera == last.camera


def test_08_touch_drag_orbits(browser, viewer):
    """A one-finger drag on a touch screen orbits as the mouse does."""
    context = browser.new_context(viewport=VIEWPORT, has_touch=True)
    pg = context.new_page()
    pg.goto(viewer.url)
    try:
        _, frame, _ = wait_final(pg)
        before = shot(pg)
        origin = page_of(viewer).view.camera.origin
        cdp = context.new_cdp_session(pg)

        def touch(kind: str, x: float, y: float) -> None:
            points = [] if kind == "touchEnd" else [{"x": x, "y": y}]
            cdp.send("Input.dispatchTouchEvent", {"type": kind, "touchPoints": points})

        touch("touchStart", 260, 300)
        for k in range(1, 13):
            touch("touchMove", 260 + 8 * k, 300)
            pg.wait_for_timeout(20)
        touch("touchEnd", 356, 300)
        wait_final(pg, after=frame)
        assert page_of(viewer).view.camera.origin != origin
        assert changed(before, shot(pg)) > 0.05
    finally:
        context.close()


def test_09_ao_rays_change_the_image(page, viewer):
    """A click near the low end of the AO slider (N = 1 or 2): the passes at rest now
    carry ambient occlusion, which darkens the crevices between particles in the image
    the browser shows (the headlight's ambient term is 0.15: a few levels of 255 each)."""
    server = settled(page, viewer)
    before, camera, plain = steady_shot(page), server.view.camera, server.view.last.rgb
    # a click on the slider's track (arrow keys would also turn viser's camera)
    box = page.locator(f"[id='{widget_id(page, 'AO rays N')}']").bounding_box()
    page.mouse.click(box["x"] + box["width"] * 1.2 / MAX_AO, box["y"] + box["height"] / 2)
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline and server.settings.ao == 0:
        page.wait_for_timeout(100)
    assert server.settings.ao > 0, "the click did not turn AO on"
    last = all_passes(page, server)  # the last AO pass rendered, and the page shows it
    after = steady_shot(page)
    assert server.view.camera == camera  # the same view, only AO changed
    assert np.all(last.rgb <= plain + 1e-6)  # AO only takes light away ...
    # ... also in the JPEG images the page is sent (measured: 0.1 % of pixels brighter by
    # over 8/255, JPEG ringing at the silhouettes; 8.4 % darker) ...
    sent = (jpeg_sent(plain) - jpeg_sent(last.rgb)).max(axis=-1)
    assert (sent < -8).mean() < 0.005 and (sent > 8).mean() > 0.04
    # ... and the page shows the darker image (measured: 12.8 % of the screen's pixels
    # darker by over 8/255; 0.9 % brighter, the ringing spread by the browser's upscaling).
    darker = (before - after).max(axis=-1)
    assert (darker > 8).mean() > 0.04
    assert (darker < -8).mean() < 0.25 * (darker > 8).mean()
