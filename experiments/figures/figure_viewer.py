"""The README's screenshot of the viewer: figures/viewer.png.

Serves the JP8 analog (temperature through inferno, the area light on, 2 x 2 shadow rays
accumulated over 4 passes) with cgt-view's Viewer, opens it in headless Chromium
(Debian's package) through Playwright, waits for the final frame and saves a
screenshot scaled to 800 pixels wide. ``--quick``: a 5 % JP8.
"""

from __future__ import annotations

import argparse
import io
import re
import shutil
import socket
import time

import numpy as np

from cgt_drjit.datasets import make_dataset
from cgt_drjit.viewer.app import Viewer, ViewerOptions
from cgt_drjit.viewer.scene import SceneSource
from cgt_drjit.viewer.state import ViewSettings

from ..lib.common import FIGURES

FINAL = re.compile(r"frame \d+ · final")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a 5 %% JP8")
    args = parser.parse_args()
    import imageio.v3 as iio
    from PIL import Image
    from playwright.sync_api import sync_playwright

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    particles = make_dataset("jp8", scale=0.05 if args.quick else 1.0)
    settings = ViewSettings(attribute="temperature", colormap="inferno", light=True,
                            shadows=2, passes=4, size=1024)  # fmt: skip
    viewer = Viewer(SceneSource.single(particles, "jp8"),
                    ViewerOptions(port=port, settings=settings)).start()  # fmt: skip
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium"),
                                        args=["--no-sandbox"])  # fmt: skip
            page = browser.new_page(viewport={"width": 1200, "height": 760})
            page.goto(viewer.url)
            deadline = time.monotonic() + 600
            while not FINAL.search(page.locator("body").inner_text()):
                if time.monotonic() > deadline:
                    raise SystemExit("figure_viewer: no final frame within 10 minutes")
                page.wait_for_timeout(500)
            page.wait_for_timeout(1500)
            for close in page.locator("button.mantine-Notification-closeButton").all():
                close.click()  # the browser's "software WebGL" note
            page.wait_for_timeout(500)
            png = page.screenshot()
            browser.close()
    finally:
        viewer.stop()
    image = Image.fromarray(iio.imread(io.BytesIO(png))[..., :3])
    image = image.resize((800, round(800 * image.height / image.width)), Image.LANCZOS)
    FIGURES.mkdir(exist_ok=True)
    out = FIGURES / "viewer.png"
    image.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB), {np.asarray(image).shape}")


if __name__ == "__main__":
    main()
