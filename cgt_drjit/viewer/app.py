"""The viewer server: viser serves the page, its widgets and camera controls; frames come
from ``render()`` on the server and reach the page as JPEG background images.

viser (the library nerfstudio uses for the same job) ships its built web client inside
its wheel, so the page works with no network. Its three.js camera controls give orbit,
pan and zoom with mouse, wheel and touch; every camera move arrives here as a pose
(:mod:`.camera_sync`). Each page gets its own widgets and settings (two tabs are two
independent views); every value they send is checked by :mod:`.state` before use, and a
refused one is set back on the page with a notification. Closing a tab or dropping the
connection only removes that page. viser's "share URL" request (which would open a
public tunnel) is switched off.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import time
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..camera import Camera
from ..image_io import encode_png, linear_to_srgb8
from ..render import Settings
from ..shading import Headlight, Light, auto_rectangle_light
from .camera_sync import camera_from_pose, vertical_fov
from .frames import FrameResult, RenderLoop
from .scene import SceneSource
from .state import (
    MAX_AO,
    MAX_PASSES,
    MAX_REDUCE,
    MAX_SHADOWS,
    NO_ATTRIBUTE,
    SIZES,
    ViewError,
    ViewSettings,
)

JPEG_QUALITY = 90


@dataclass
class ViewerOptions:
    """Server-side choices (from the command line; the page cannot change them)."""

    host: str = "127.0.0.1"
    port: int = 8080
    settings: ViewSettings | None = None  # initial view settings (default: ViewSettings())
    light: Light | None = None  # the light the "light" switch turns on (default: auto area)
    base: Settings | None = None  # method, packet, ambient, background
    rest_s: float = 0.15
    verbose: bool = False


class Viewer:
    """A running viewer: ``Viewer(scene, options).start()`` serves until ``stop()``."""

    def __init__(self, scene: SceneSource, options: ViewerOptions | None = None) -> None:
        import viser

        self.scene = scene
        self.options = options or ViewerOptions()
        lo, hi = scene.bounds
        self.home = Camera.auto_frame(lo, hi, 768, 768, fov=40.0)
        light = self.options.light or auto_rectangle_light(lo, hi, self.home.origin, (0, 0, 1))
        defaults = self.options.settings or ViewSettings()
        if defaults.attribute is None and scene.limits.attribute_names:
            defaults = replace(defaults, attribute=scene.limits.attribute_names[0])
        if isinstance(light, Headlight):
            defaults = replace(defaults, light=False)
        if defaults.ao_distance is None:  # what the AO distance slider shows is what renders
            defaults = replace(defaults, ao_distance=scene.limits.default_ao_distance)
        self.defaults = defaults
        self.refused: list[str] = []  # every refused value, for the log and the tests
        self.sent: deque[dict] = deque(maxlen=1000)  # the last frames sent (benchmarks)
        self.pages: dict[int, _Page] = {}
        self.loop = RenderLoop(scene, self.options.base or Settings(), light, self._deliver,
                               self._step_changed, rest_s=self.options.rest_s)  # fmt: skip
        with contextlib.redirect_stdout(sys.stdout if self.options.verbose else io.StringIO()):
            # viser prints a panel with its address; cgt-view prints its own line
            self.server = viser.ViserServer(
                host=self.options.host,
                port=self.options.port,
                label="cgt-view",
                verbose=self.options.verbose,
            )
        self._lock_out_share_url()
        self.server.gui.configure_theme(show_logo=False, show_share_button=False,
                                        control_width="medium")  # fmt: skip
        self.server.scene.set_up_direction("+z")
        self.server.scene.world_axes.visible = False
        self.server.scene.configure_default_lights(enabled=False)  # the page draws no 3D
        self.server.scene.configure_environment_map(hdri=None)  # objects, only our frames
        initial = self.server.initial_camera
        initial.position = self.home.origin
        initial.look_at = self.home.target
        initial.up = self.home.up
        initial.fov = np.radians(vertical_fov(self.home))
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def start(self) -> Viewer:
        self.loop.start()
        return self

    def stop(self) -> None:
        self.loop.stop()
        self.server.stop()
        self.scene.close()

    def _lock_out_share_url(self) -> None:
        """viser lets any page ask the server for a public share tunnel; refuse that."""
        from viser import _messages

        ws = self.server._websock_server
        for message in (_messages.ShareUrlRequest, _messages.ShareUrlDisconnect):
            if message in ws._incoming_handlers:
                ws.unregister_handler(message)

    # -- pages --------------------------------------------------------------------------
    def _connect(self, client) -> None:
        page = _Page(self, client)
        self.pages[client.client_id] = page
        page.build_gui()

    def _disconnect(self, client) -> None:
        self.loop.remove_page(client.client_id)
        self.pages.pop(client.client_id, None)

    def _deliver(self, page_id: int, result: FrameResult) -> None:
        page = self.pages.get(page_id)
        if page is not None:
            page.show(result)

    def _step_changed(self, page_id: int, step: int) -> None:
        page = self.pages.get(page_id)
        if page is not None:
            page.set_widget("step", step)


class _Page:
    """One connected page: its widgets, its camera callback, its frame display."""

    def __init__(self, viewer: Viewer, client) -> None:
        self.viewer = viewer
        self.client = client
        self.limits = viewer.scene.limits
        self.view = viewer.loop.add_page(client.client_id, viewer.defaults)
        self.widgets: dict[str, Any] = {}
        self.cull_widgets: dict[str, Any] = {}
        self.stats = None
        self.frames = 0

    @property
    def settings(self) -> ViewSettings:
        return self.view.settings

    # -- widgets ------------------------------------------------------------------------
    def build_gui(self) -> None:
        gui, s, lim = self.client.gui, self.settings, self.limits
        names = lim.attribute_names
        self.stats = gui.add_markdown("*waiting for the first frame*")
        if lim.steps > 1:
            with gui.add_folder("Time"):
                self._input("step", gui.add_slider("Time step", 0, lim.steps - 1, 1, s.step))
                self._input("playing", gui.add_checkbox("Play", s.playing))
        with gui.add_folder("Colour"):
            self._input(
                "attribute",
                gui.add_dropdown(
                    "Colour by", (NO_ATTRIBUTE, *names), initial_value=s.attribute or NO_ATTRIBUTE
                ),
            )
            self._input("colormap", gui.add_dropdown("Colour map", _colormaps(),
                                                     initial_value=s.colormap))  # fmt: skip
            lo, hi = self._attribute_bounds(s.attribute)
            value = s.value_range or (lo, hi)
            self._input("value_range", gui.add_multi_slider(
                "Colour range", lo, hi, _step(lo, hi), value))  # fmt: skip
        if names:
            with gui.add_folder("Range culling"):
                for name in names:
                    lo, hi = lim.attribute_bounds[name]
                    value = s.cull.get(name, (lo, hi))
                    handle = gui.add_multi_slider(name, lo, hi, _step(lo, hi), value)
                    self.cull_widgets[name] = handle
                    handle.on_update(lambda event, n=name: self._cull_changed(n, event))
        with gui.add_folder("Light"):
            self._input("light", gui.add_checkbox("Area light", s.light))
            self._input("shadows", gui.add_slider("Shadow rays N", 0, MAX_SHADOWS, 1, s.shadows))
            self._input("ao", gui.add_slider("AO rays N", 0, MAX_AO, 1, s.ao))
            lo, hi = lim.ao_distance_range
            distance, step = s.ao_distance or lim.default_ao_distance, 0.05 * lim.mean_radius
            self._input("ao_distance", gui.add_slider("AO distance", lo, hi, step, distance))
            self._input("passes", gui.add_slider("Passes at rest", 1, MAX_PASSES, 1, s.passes))
        with gui.add_folder("Image"):
            self._input(
                "size",
                gui.add_dropdown("Size", tuple(str(v) for v in SIZES), initial_value=str(s.size)),
            )
            self._input("progressive", gui.add_checkbox("Progressive", s.progressive))
            self._input("reduce", gui.add_slider("Reduce while moving", 1, MAX_REDUCE, 1,
                                                 s.reduce))  # fmt: skip
            gui.add_button("Save image").on_click(lambda event: self.save_image())
            gui.add_button("Save camera").on_click(lambda event: self.save_camera())
            gui.add_button("Home view").on_click(lambda event: self.home())
        self.client.camera.on_update(self._camera_moved)
        if self.client.camera._state.update_timestamp:  # the pose before the callback
            self._take_camera(self.client.camera)

    def _input(self, name: str, handle) -> None:
        self.widgets[name] = handle
        handle.on_update(lambda event: self._changed(name, event))

    def set_widget(self, name: str, value) -> None:
        handle = self.widgets.get(name)
        if handle is not None:
            handle.value = str(value) if name == "size" else value

    def _changed(self, name: str, event) -> None:
        if event.client is None:  # set by the server itself (a revert, playback)
            return
        handle = self.widgets[name]
        raw = handle.value
        value = int(raw) if name == "size" and str(raw).isdigit() else raw
        old = self.settings
        try:
            new = old.with_value(name, value, self.limits)
            if name == "attribute":
                new = replace(new, value_range=None)
        except ViewError as exc:
            self._refuse(exc, name, old)
            return
        if name == "attribute":
            self._reset_colour_range(new.attribute)
        self.viewer.loop.update(self.client.client_id, settings=new, moving=name != "step")

    def _cull_changed(self, name: str, event) -> None:
        if event.client is None:
            return
        old = self.settings
        try:
            new = old.with_cull(name, self.cull_widgets[name].value, self.limits)
        except ViewError as exc:
            self._refuse(exc, f"cull:{name}", old)
            return
        self.viewer.loop.update(self.client.client_id, settings=new)

    def _refuse(self, exc: ViewError, name: str, old: ViewSettings) -> None:
        """Set the widget back to the value in force and tell the page why."""
        self.viewer.refused.append(f"{name}: {exc}")
        if name.startswith("cull:"):
            attr = name[5:]
            self.cull_widgets[attr].value = old.cull.get(attr, self.limits.attribute_bounds[attr])
        elif name == "value_range":
            self.widgets[name].value = old.value_range or self._attribute_bounds(old.attribute)
        elif name == "attribute":
            self.widgets[name].value = old.attribute or NO_ATTRIBUTE
        elif name == "ao_distance":
            self.widgets[name].value = old.ao_distance or self.limits.default_ao_distance
        else:
            self.set_widget(name, getattr(old, name))
        self.client.add_notification("Value refused", str(exc), color="red", auto_close_seconds=8)

    def _reset_colour_range(self, attribute: str | None) -> None:
        lo, hi = self._attribute_bounds(attribute)
        handle = self.widgets["value_range"]
        handle.min, handle.max, handle.step = lo, hi, _step(lo, hi)
        handle.value = (lo, hi)

    def _attribute_bounds(self, attribute: str | None) -> tuple[float, float]:
        return self.limits.attribute_bounds.get(attribute, (0.0, 1.0))

    # -- camera -------------------------------------------------------------------------
    async def _camera_moved(self, cam) -> None:
        self._take_camera(cam)

    def _take_camera(self, cam) -> None:
        try:
            camera = camera_from_pose(cam.wxyz, cam.position, cam.look_at, cam.fov, cam.aspect,
                                      self.settings.size)  # fmt: skip
        except ViewError as exc:
            self.viewer.refused.append(f"camera: {exc}")
            return
        self.viewer.loop.update(self.client.client_id, camera=camera)

    def home(self) -> None:
        cam, home = self.client.camera, self.viewer.home
        with self.client.atomic():
            cam.position = home.origin
            cam.look_at = home.target
            cam.up_direction = (0.0, 0.0, 1.0)

    # -- frames -------------------------------------------------------------------------
    def show(self, result: FrameResult) -> None:
        """Send a frame to the page (on the render thread) and update the numbers shown."""
        start = time.perf_counter()
        image = srgb8_display(result.rgb)
        self.client.scene.set_background_image(image, format="jpeg", jpeg_quality=JPEG_QUALITY)
        send_ms = (time.perf_counter() - start) * 1e3
        h, w = result.rgb.shape[:2]
        now = time.perf_counter()
        self.viewer.sent.append({"page": self.client.client_id, "sent_at": now,
                                 "stage": result.stage_name, "width": w, "height": h,
                                 "render_ms": result.render_ms, "build_ms": result.build_ms,
                                 "encode_ms": send_ms, "hit_pixels": result.hit_pixels,
                                 "final": result.final,
                                 "server_ms": (now - result.changed_at) * 1e3})  # fmt: skip
        self.frames += 1
        fps = len(self.view.delivered)
        step = f" · step {result.step}/{self.limits.steps - 1}" if self.limits.steps > 1 else ""
        state = "final" if result.final else "refining"
        self.stats.content = (
            f"**{result.frame_ms:.1f} ms** a frame · **{fps} frames/s**  \n"
            f"render {result.render_ms:.1f} ms · build {result.build_ms:.1f} ms · "
            f"encode {send_ms:.1f} ms  \n"
            f"{w}×{h} {result.stage_name}{step}  \n"
            f"hit pixels: {result.hit_pixels} · frame {self.frames} · {state}"
        )

    def save_image(self) -> None:
        last = self.view.last
        if last is None:
            return
        self.client.send_file_download("cgt-view.png", encode_png(last.rgb), save_immediately=True)

    def save_camera(self) -> None:
        last = self.view.last
        if last is None:
            return
        data = json.dumps(last.camera.to_dict(), indent=2) + "\n"
        self.client.send_file_download("camera.json", data.encode(), save_immediately=True)


_SRGB_LUT = linear_to_srgb8(np.arange(4096, dtype=np.float32) / 4095)


def srgb8_display(rgb: np.ndarray) -> np.ndarray:
    """Linear RGB to 8-bit sRGB for the page through a 4096-entry table (5x faster than
    the exact curve; within 1/255 of it, exact where it matters for saved images, which
    use :func:`cgt_drjit.image_io.encode_png`)."""
    x = np.nan_to_num(rgb * np.float32(4095.0), nan=0.0, copy=False)
    np.clip(x, 0, 4095, out=x)
    x += np.float32(0.5)
    return np.take(_SRGB_LUT, x.astype(np.uint16))


def _colormaps() -> tuple[str, ...]:
    from ..colormaps import colormap_names

    return colormap_names()


def _step(lo: float, hi: float) -> float:
    return float((hi - lo) / 1000) if hi > lo else 1e-3
