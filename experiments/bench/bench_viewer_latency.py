"""Viewer latency, measured in the browser: from a camera change to the new image drawn.

The viewer (cgt-view, in this process) shows the JP8 analog (815,345 particles, coloured
by temperature, headlight) in headless Chromium (Debian's package, software WebGL) driven
by Playwright, in a 768 x 768 viewport. One trial: with the image at rest, the mouse
(pressed on the canvas) moves 8 pixels; the page records the pointer event's time stamp,
and a sampler reads rows of the WebGL canvas after every frame's render callbacks and
records when they change. Latency = first change - pointer event, both on the page's own
clock (``performance.now``). Two modes, alternated trial by trial:

* reduced: progressive on, the first frame after a move is 384 x 384 without shadows
  (768 / reduce 2), which is what the goal (<= 100 ms) is about;
* full: progressive off, every move renders 768 x 768.

The server's part (render, sRGB + JPEG encode) of each first frame is read from the
viewer's log of sent frames; the rest is the page (the camera message, decoding the
JPEG, drawing) and the wait for the render thread. Writes
paper_tables/viewer_latency.{json,md}. ``--quick``: a 5 % JP8, 256^2, 7 trials.
"""

from __future__ import annotations

import argparse
import shutil
import socket
import time

from cgt_drjit.datasets import make_dataset
from cgt_drjit.viewer.app import Viewer, ViewerOptions
from cgt_drjit.viewer.scene import SceneSource
from cgt_drjit.viewer.state import ViewSettings

from ..lib import common
from ..lib.common import TABLES, Spread, machine_info, machine_markdown, markdown_table, write_json

GOAL_MS = 100.0
DRAG = 24  # pixels: one pointer move of a drag
VIEWPORT = 768  # square, so that the image is size x size; the panel floats on the right

# Keep the WebGL canvas's last frame readable and sample it after each frame's render.
SAMPLER = """
(() => {
  const getContext = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (type, attrs) {
    if (type === "webgl2" || type === "webgl") {
      attrs = Object.assign({}, attrs || {}, { preserveDrawingBuffer: true });
      const gl = getContext.call(this, type, attrs);
      if (gl) window.__contexts.push(gl);
      return gl;
    }
    return getContext.call(this, type, attrs);
  };
  window.__contexts = []; window.__changes = []; window.__inputs = []; window.__diffs = [];
  const THRESHOLD = 0.01, LEVELS = 16;
  window.addEventListener("pointermove", e => window.__inputs.push(e.timeStamp), true);
  // A change is a new image: more than 1 % of 480 sample points (5 rows x 96, at fixed
  // fractions of the canvas, so that viser's adaptive pixel ratio moves nothing, and
  // none in the middle fifth, where the page may draw its orbit centre) differ by more
  // than 16 levels in some channel from the last sample.
  let last = null;
  const rows = [0.3, 0.4, 0.5, 0.6, 0.7], columns = 120;
  function sample() {
    let gl = null;  // the largest WebGL canvas on the page: viser's scene
    for (const c of window.__contexts)
      if (!gl || c.drawingBufferWidth * c.drawingBufferHeight >
                 gl.drawingBufferWidth * gl.drawingBufferHeight) gl = c;
    window.__gl = gl;
    if (gl) {
      const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
      const buf = new Uint8Array(w * 4), points = [];
      const read = gl.getParameter(gl.READ_FRAMEBUFFER_BINDING);
      gl.bindFramebuffer(gl.READ_FRAMEBUFFER, null);
      for (const r of rows) {
        gl.readPixels(0, Math.floor(r * h), w, 1, gl.RGBA, gl.UNSIGNED_BYTE, buf);
        for (let i = 0; i < columns; i++) {
          if (i >= 0.4 * columns && i < 0.6 * columns) continue;
          const k = 4 * Math.floor((i + 0.5) / columns * w);
          points.push(buf[k], buf[k + 1], buf[k + 2]);
        }
      }
      gl.bindFramebuffer(gl.READ_FRAMEBUFFER, read);
      if (last !== null) {
        let differ = 0;
        for (let i = 0; i < points.length; i += 3)
          if (Math.max(Math.abs(points[i] - last[i]), Math.abs(points[i + 1] - last[i + 1]),
                       Math.abs(points[i + 2] - last[i + 2])) > LEVELS) differ++;
        if (differ > 0) window.__diffs.push([performance.now(), differ / (points.length / 3)]);
        if (differ > THRESHOLD * points.length / 3) window.__changes.push(performance.now());
      }
      last = points;
    }
    requestAnimationFrame(() => setTimeout(sample, 0));
  }
  requestAnimationFrame(() => setTimeout(sample, 0));
})();
"""


RENDERER = """() => {
  const gl = window.__gl, e = gl && gl.getExtension("WEBGL_debug_renderer_info");
  return e ? gl.getParameter(e.UNMASKED_RENDERER_WEBGL) : "unknown";
}"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def clock_offset(page) -> float:
    """The page clock minus this process's perf_counter, in ms (from the quickest of 9
    round trips; its error is at most half that round trip)."""
    best = None
    for _ in range(9):
        t0 = time.perf_counter()
        now = page.evaluate("() => performance.now()")
        t1 = time.perf_counter()
        if best is None or t1 - t0 < best[0]:
            best = (t1 - t0, now - 1e3 * (t0 + t1) / 2)
    return best[1]


def wait_rest(page, viewer, quiet_ms: float = 600.0, timeout_s: float = 120.0) -> None:
    """Until the render thread has nothing left to do and the canvas then stayed unchanged
    for quiet_ms (the frame at rest is drawn)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not (viewer.sent and viewer.loop.idle()):
            page.wait_for_timeout(100)
            continue
        last = page.evaluate("() => window.__changes.at(-1) || 0")
        now = page.evaluate("() => performance.now()")
        if now - last > quiet_ms:
            return
        page.wait_for_timeout(100)
    raise RuntimeError("the canvas never came to rest")


def trial(page, viewer, x: float, y: float, dx: float) -> dict:
    """One camera change: latency (ms) to the first changed canvas, and the server part."""
    page.mouse.move(x, y)
    page.mouse.down()
    page.wait_for_timeout(200)
    wait_rest(page, viewer)  # a press alone changes nothing; the frame it might cause is done
    n_inputs = page.evaluate("() => window.__inputs.length")
    n_changes = page.evaluate("() => window.__changes.length")
    sent_before = len(viewer.sent)
    page.mouse.move(x + dx, y)
    deadline = time.monotonic() + 60
    first = n_changes  # the first change drawn after a frame was sent (others: not ours)
    while True:
        count = page.evaluate("() => window.__changes.length")
        if count > first and len(viewer.sent) > sent_before:
            break
        first = count if len(viewer.sent) == sent_before else first
        if time.monotonic() > deadline:
            raise RuntimeError("no new image within 60 s of a camera change")
        page.wait_for_timeout(2)
    t_input = page.evaluate(f"() => window.__inputs[{n_inputs}]")
    t_drawn = page.evaluate(f"() => window.__changes[{first}]")
    page.mouse.up()
    sent = list(viewer.sent)[sent_before:]
    first = sent[0] if sent else {}
    offset = clock_offset(page)
    wait_rest(page, viewer)
    sent_at = 1e3 * first["sent_at"] + offset  # on the page's clock
    camera_at = sent_at - first["server_ms"]
    return {"latency_ms": t_drawn - t_input, "render_ms": first.get("render_ms"),
            "page_to_server_ms": camera_at - t_input, "sent_to_drawn_ms": t_drawn - sent_at,
            "server_ms": first.get("server_ms"),
            "encode_ms": first.get("encode_ms"), "stage": first.get("stage"),
            "size": [first.get("width"), first.get("height")]}  # fmt: skip


def set_progressive(page, viewer, on: bool) -> None:
    """Flip the page's Progressive switch (a click, as a user would) if needed."""
    pg = next(iter(viewer.pages.values()))
    if pg.settings.progressive != on:
        uuid = page.locator("label", has_text="Progressive").first.get_attribute("for")
        page.locator(f"[id='{uuid}']").first.click()
        deadline = time.monotonic() + 10
        while pg.settings.progressive != on:
            if time.monotonic() > deadline:
                raise RuntimeError("the Progressive switch did not change the setting")
            time.sleep(0.05)
    wait_rest(page, viewer)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=15, help="timed trials per mode")
    parser.add_argument("--quick", action="store_true", help="5 %% JP8, 256^2, 7 trials")
    args = parser.parse_args()
    scale, size = (0.05, 256) if args.quick else (1.0, VIEWPORT)
    trials = 7 if args.quick else max(args.trials, 7)
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium")
    if chromium is None:
        raise SystemExit("bench_viewer_latency: needs Debian's chromium (apt-get install chromium)")
    load_before = common.load_average()
    particles = make_dataset("jp8", scale=scale)
    settings = ViewSettings(attribute="temperature", colormap="inferno", size=size, reduce=2)
    viewer = Viewer(SceneSource.single(particles, "jp8"),
                    ViewerOptions(port=free_port(), settings=settings)).start()  # fmt: skip
    results: dict[str, list[dict]] = {"reduced": [], "full": []}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
            context = browser.new_context(viewport={"width": VIEWPORT, "height": VIEWPORT})
            context.add_init_script(SAMPLER)
            page = context.new_page()
            page.goto(viewer.url)
            page.get_by_text("hit pixels").first.wait_for(timeout=300_000)
            wait_rest(page, viewer, timeout_s=300)
            x, y = 0.25 * VIEWPORT, 0.5 * VIEWPORT  # left of the control panel
            for mode in ("reduced", "full"):  # warm-up: compiles every kernel size
                set_progressive(page, viewer, mode == "reduced")
                for k in range(2):
                    trial(page, viewer, x, y, DRAG if k % 2 == 0 else -DRAG)
            for k in range(trials):
                for mode in ("reduced", "full"):
                    set_progressive(page, viewer, mode == "reduced")
                    r = trial(page, viewer, x, y, DRAG if k % 2 == 0 else -DRAG)
                    results[mode].append(r)
                    print(f"{mode:7s} trial {k}: {r['latency_ms']:.1f} ms = pointer to server "
                          f"{r['page_to_server_ms']:.1f} + server {r['server_ms']:.1f} + sent "
                          f"to drawn {r['sent_to_drawn_ms']:.1f} ({r['stage']})",
                          flush=True)  # fmt: skip
            webgl = page.evaluate(RENDERER)
            browser_version = browser.version
            browser.close()
    finally:
        viewer.stop()
    alone = server_alone(particles, settings, trials)
    loads = [load_before, common.load_average()]
    write_outputs(results, alone, particles.n, size, trials, browser_version, webgl, args.quick,
                  loads)  # fmt: skip


def server_alone(particles, settings: ViewSettings, trials: int) -> dict[str, Spread]:
    """The server's share with the browser closed: the same render thread and the same
    sRGB + JPEG encode, a camera change handed to it directly (8 degrees of orbit, as
    from a drag), until the encoded frame is ready; reduced and full alternated."""
    import threading

    from viser._image_encoding import cv2_imencode_with_fallback

    from cgt_drjit.camera import Camera
    from cgt_drjit.render import Settings
    from cgt_drjit.shading import Headlight
    from cgt_drjit.viewer.app import JPEG_QUALITY, srgb8_display
    from cgt_drjit.viewer.frames import RenderLoop

    done = threading.Event()

    def deliver(page_id, result) -> None:
        cv2_imencode_with_fallback("jpeg", srgb8_display(result.rgb), JPEG_QUALITY, "rgb")
        done.set()

    scene = SceneSource.single(particles, "jp8")
    loop = RenderLoop(scene, Settings(), Headlight(), deliver, rest_s=0.15)
    loop.start()
    out: dict[str, list[float]] = {"reduced": [], "full": []}
    try:
        for k in range(trials + 2):
            for mode in ("reduced", "full"):
                view = ViewSettings(**{**vars(settings), "progressive": mode == "reduced"})
                cam = Camera.auto_frame(*scene.bounds, 768, 768, azimuth=45.0 + 8.0 * (k % 2))
                loop.add_page(1, view)
                while not loop.idle():
                    time.sleep(0.01)
                done.clear()
                start = time.perf_counter()
                loop.update(1, camera=cam)
                done.wait(60)
                if k >= 2:  # two warm-up rounds
                    out[mode].append((time.perf_counter() - start) * 1e3)
                while not loop.idle():
                    time.sleep(0.01)
                loop.remove_page(1)
    finally:
        loop.stop()
        scene.close()
    return {mode: Spread(v) for mode, v in out.items()}


def write_outputs(results, alone, particles, size, trials, browser_version, webgl, quick,
                  loads):  # fmt: skip
    """paper_tables/viewer_latency.{json,md}: per mode, the latency and its parts."""
    rows, summary = [], {}
    for mode, runs in results.items():
        part = {key: Spread([r[key] for r in runs if r[key] is not None])
                for key in ("latency_ms", "page_to_server_ms", "server_ms", "render_ms",
                            "encode_ms", "sent_to_drawn_ms")}  # fmt: skip
        w, h = runs[0]["size"]
        summary[mode] = {"image": f"{w}x{h}", **part, "server_alone_ms": alone[mode],
                         "trials": runs}  # fmt: skip
        rows.append([mode, f"{w} x {h}", part["latency_ms"], part["page_to_server_ms"],
                     part["server_ms"], part["render_ms"], part["encode_ms"],
                     part["sent_to_drawn_ms"], alone[mode]])  # fmt: skip
    info = machine_info()
    info["browser"] = f"Chromium {browser_version} (headless), WebGL: {webgl}"
    payload = {"dataset": "jp8", "particles": particles, "viewport": VIEWPORT, "size": size,
               "goal_reduced_ms": GOAL_MS, "machine": info, "load_average_before_after": loads,
               "modes": summary}  # fmt: skip
    name = "viewer_latency_quick" if quick else "viewer_latency"
    write_json(TABLES / f"{name}.json", payload)
    reduced = summary["reduced"]["latency_ms"]
    verdict = "meets" if float(reduced) <= GOAL_MS else "misses"
    header = [
        "mode",
        "image",
        "latency ms (in the browser)",
        "pointer to server ms",
        "server ms",
        "of which render ms",
        "of which encode ms",
        "sent to drawn ms",
        "server alone ms",
    ]
    md = [
        "# Viewer latency: camera change to new image drawn, in the browser",
        "",
        f"JP8 analog ({particles:,} particles), temperature through inferno, headlight; a "
        f"{VIEWPORT} x {VIEWPORT} viewport (image size {size}) in headless Chromium driven by "
        f"Playwright. Latency (browser): from the pointer event of a {DRAG}-pixel drag to the "
        "first frame whose WebGL canvas holds the new image (sampled after each frame's "
        "render callbacks), on the page's clock. Its parts: pointer to server (the page's "
        "input handling and camera message), server (camera message in to frame handed to "
        "the socket: the render thread's wait, render() and the sRGB + JPEG encode), sent "
        "to drawn (transfer, JPEG decode, texture upload and draw); the server's times are "
        "put on the page's clock by the quickest of 9 round trips, so the parts carry that "
        f"round trip's error. Median (min-max) of {trials} trials per mode after 2 warm-up "
        "trials each, the two modes alternated trial by trial. Server alone: the same "
        "render thread and encode with the browser closed, a camera change handed to it "
        "directly, until the JPEG is ready (the browser's software WebGL no longer shares "
        "the cores).",
        "",
        markdown_table(header, rows),
        "",
        f"Goal: <= {GOAL_MS:.0f} ms in the reduced mode; measured median "
        f"{float(reduced):.1f} ms in the browser: {verdict} it here. The renderer, the "
        "browser and its software WebGL (SwiftShader) share the machine's cores, so the "
        f"figures vary from run to run. {common.load_note(loads, info['cores'])}",
        "",
        machine_markdown(info) + f" Browser: {info['browser']}.",
        "",
    ]
    (TABLES / f"{name}.md").write_text("\n".join(md))
    print("\n".join(md))


if __name__ == "__main__":
    main()
