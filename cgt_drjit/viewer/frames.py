"""Progressive frames for every open page, on one render thread, latest request only.

Each page (a :class:`PageView`) holds its newest camera and settings and a version that
every change increments. The render thread never queues requests: when it is free it asks
each page for the next frame its *current* state needs, so the camera poses and slider
values that arrived while it was busy are never rendered. A moving frame whose state
changed while it rendered is still shown (it is the newest view there is); a shadow pass
of an outdated state is dropped; viser's send buffer keeps only the newest background
image of a page, so a slow connection drops frames instead of queueing them. The stages
of one version, in order:

==========  =============================================================================
stage       frame
==========  =============================================================================
REDUCED     while the camera or a setting moves: ``size / reduce`` pixels, no shadows, no
            ambient occlusion
FULL        once nothing changed for ``rest_s``: full size (shadows and AO only when the
            view is not progressive, as pass 1)
PASS k      at rest, with the light on and shadows N > 0, or AO N > 0: full size, N x N
            shadow rays with jitter seed k and N x N AO rays of sample set k, averaged
            with the passes before (``passes`` in all)
==========  =============================================================================

The passes are one running mean for shadows and AO together: the shading is linear in
both visibility and AO, so after K passes the image is one frame of K shadow seeds
averaged and of K AO sample sets (``Settings.ao_sets = K``, what ``AOAccumulator`` gives),
within float rounding. A time step change (the slider, or playing) starts at FULL: the
camera is at rest. While a series plays there are no passes (no shadows, no AO). All
Dr.Jit work happens on the render thread.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import IntEnum

import numpy as np

from ..camera import Camera
from ..render import Frame, Settings, render
from ..shading import Light
from .camera_sync import image_size, resized
from .scene import SceneSource, StepGrid
from .state import ViewSettings

REST_S = 0.15  # the camera rests when nothing changed for this long


class Stage(IntEnum):
    NONE = 0
    REDUCED = 1
    FULL = 2
    PASS = 3  # PASS + k - 1 is shadow / AO pass k (k >= 1)


@dataclass
class FrameResult:
    """One finished frame for a page."""

    version: int
    stage: int
    step: int
    rgb: np.ndarray  # linear RGB (accumulated over the passes so far)
    camera: Camera
    hit_pixels: int
    render_ms: float
    build_ms: float
    passes: int  # shadow / AO passes averaged in rgb (0: neither)
    final: bool  # nothing more to render for this version
    changed_at: float = 0.0  # perf_counter time of the change this frame shows

    @property
    def frame_ms(self) -> float:
        return self.render_ms + self.build_ms

    @property
    def stage_name(self) -> str:
        if self.stage == Stage.REDUCED:
            return "reduced"
        if self.stage == Stage.FULL:
            return "full"
        return f"pass {self.passes}"


class PageView:
    """The state one page asked for, and how far the render thread has come with it."""

    def __init__(self, page_id: int, settings: ViewSettings) -> None:
        self.page_id = page_id
        self.settings = settings
        self.camera: Camera | None = None  # the page's camera; the image size is set later
        self.version = 0
        self.changed_at = 0.0  # time.monotonic() of the last change (rest detection)
        self.changed_perf = 0.0  # time.perf_counter() of the same (latency logs)
        self.moving = True  # the last change was a camera move or a setting (not a step)
        self.done_version = -1
        self.done_stage = Stage.NONE
        self.accum: np.ndarray | None = None
        self.last: FrameResult | None = None  # the last full-size frame
        self.delivered: list[float] = []  # wall-clock times of the last frames (frames/s)


@dataclass(eq=False)
class RenderLoop:
    """The render thread: picks the next frame any page needs and delivers it.

    ``deliver(page_id, result)`` is called on the render thread; ``step_changed(page_id,
    step)`` when playing advanced a page's step.
    """

    scene: SceneSource
    base: Settings
    light: Light
    deliver: Callable[[int, FrameResult], None]
    step_changed: Callable[[int, int], None] = lambda page, step: None
    rest_s: float = REST_S

    def __post_init__(self) -> None:
        self.pages: dict[int, PageView] = {}
        self.cond = threading.Condition()
        self.errors: list[str] = []
        self._stop = False
        self._busy = False  # a frame is being rendered or delivered
        self._thread = threading.Thread(target=self._run, name="cgt-view-render", daemon=True)

    # -- called from the server's threads ---------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        with self.cond:
            self._stop = True
            self.cond.notify_all()
        self._thread.join(timeout=30)

    def idle(self) -> bool:
        """Whether every page's current state is rendered to the end (nothing in flight)."""
        with self.cond:
            return not self._busy and all(p.camera is None or (p.done_version == p.version and
                                            self._stage_after(p, p.done_stage) is None)
                       for p in self.pages.values())  # fmt: skip

    def add_page(self, page_id: int, settings: ViewSettings) -> PageView:
        with self.cond:
            page = self.pages[page_id] = PageView(page_id, settings)
            return page

    def remove_page(self, page_id: int) -> None:
        with self.cond:
            self.pages.pop(page_id, None)

    def update(
        self,
        page_id: int,
        *,
        settings: ViewSettings | None = None,
        camera: Camera | None = None,
        moving: bool = True,
    ) -> None:
        """A new camera and/or settings for a page: the next frame shows them."""
        with self.cond:
            page = self.pages.get(page_id)
            if page is None:
                return
            if settings is None and camera == page.camera:
                return  # the page re-sent the pose it had (a click): nothing to render
            if settings is not None:
                if settings.step != page.settings.step:
                    self.scene.prefetch(settings.step)
                page.settings = settings
            if camera is not None:
                page.camera = camera
            page.version += 1
            page.changed_at = time.monotonic()
            page.changed_perf = time.perf_counter()
            page.moving = moving
            self.cond.notify_all()

    # -- the render thread ------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            with self.cond:
                if self._stop:
                    return
                job, wait = self._next_job(time.monotonic())
                if job is None:
                    self.cond.wait(timeout=wait)
                    continue
                self._busy = True
            page, version, stage, settings, camera, changed = job
            try:
                result = self._render(page, version, stage, settings, camera)
                result.changed_at = changed
            except Exception:  # a bug: keep serving the other pages, keep the message
                self.errors.append(traceback.format_exc())
                traceback.print_exc()
                with self.cond:
                    page.done_version, page.done_stage = version, Stage.PASS + 10**6
                    self._busy = False
                continue
            with self.cond:
                open_page = self.pages.get(page.page_id) is page
                current = open_page and page.version == version
                if current:
                    page.done_version, page.done_stage = version, stage
                    if stage >= Stage.FULL:
                        page.last = result  # what "Save image" saves
                    result.final = self._stage_after(page, stage) is None
                    if settings.playing and stage >= Stage.FULL and self.scene.steps > 1:
                        self._advance(page)
            # A state that changed while the frame rendered: its moving frame is still the
            # newest view there is, so it is shown; a shadow pass of it is dropped.
            try:
                if current or (open_page and stage <= Stage.FULL):
                    now = time.perf_counter()
                    page.delivered = [t for t in page.delivered if now - t < 1.0] + [now]
                    self.deliver(page.page_id, result)
            except Exception:  # e.g. the page closed while its frame was sent
                self.errors.append(traceback.format_exc())
                traceback.print_exc()
            finally:
                with self.cond:
                    self._busy = False

    def _advance(self, page: PageView) -> None:
        """Playing: the page moves on to the next step, after the last to the first (called
        with the lock held)."""
        step = (page.settings.step + 1) % self.scene.steps
        page.settings = replace(page.settings, step=step)
        page.version += 1
        page.changed_at = time.monotonic()
        page.changed_perf = time.perf_counter()
        page.moving = False
        self.scene.prefetch((step + 1) % self.scene.steps)
        threading.Thread(target=self.step_changed, args=(page.page_id, step), daemon=True).start()

    def _stage_after(self, page: PageView, done: int) -> int | None:
        """The stage that follows ``done`` for the page's current settings (None: finished)."""
        s = page.settings
        if done == Stage.NONE:
            return Stage.REDUCED if s.progressive and page.moving else Stage.FULL
        if done == Stage.REDUCED:
            return Stage.FULL
        refined = has_passes(s)
        passes_done = 0 if done == Stage.FULL and s.progressive else done - Stage.PASS + 1
        if done == Stage.FULL and not s.progressive:
            passes_done = 1 if refined else 0
        if refined and passes_done < s.passes:
            return Stage.PASS + passes_done
        return None

    def _next_job(self, now: float):
        """(job, None) for the most urgent page, or (None, seconds to wait)."""
        wait = None
        candidates = []
        for page in self.pages.values():
            if page.camera is None:
                continue
            done = page.done_stage if page.done_version == page.version else Stage.NONE
            stage = self._stage_after(page, done)
            if stage is None:
                continue
            if stage > Stage.REDUCED and page.moving and page.settings.progressive:
                ready_at = page.changed_at + self.rest_s
                if now < ready_at:
                    wait = ready_at - now if wait is None else min(wait, ready_at - now)
                    continue
            last = page.delivered[-1] if page.delivered else 0.0
            candidates.append((stage, last, page))
        if not candidates:
            return None, wait
        stage, _, page = min(candidates, key=lambda c: (c[0] > Stage.FULL, c[1]))
        return (page, page.version, stage, page.settings, page.camera, page.changed_perf), None

    def _render(
        self, page: PageView, version: int, stage: int, view: ViewSettings, camera: Camera
    ) -> FrameResult:
        step_grid: StepGrid = self.scene.grid(view.step)
        width, height = image_size(view.size, camera.aspect)
        shadows = ao = seed = 0
        if stage == Stage.REDUCED:
            width, height = max(1, width // view.reduce), max(1, height // view.reduce)
        elif has_passes(view) and (stage >= Stage.PASS or not view.progressive):
            seed = stage - Stage.PASS if stage >= Stage.PASS else 0
            shadows = view.shadows if view.light else 0
            ao = view.ao
        cam = resized(camera, width, height)
        frame: Frame = render(step_grid.grid, cam, self.settings(view, shadows, seed, ao))
        rgb = frame.rgb
        passes = 0
        if shadows or ao:
            passes = seed + 1
            if seed > 0 and page.accum is not None and page.accum.shape == rgb.shape:
                rgb = page.accum + (rgb - page.accum) / passes
            page.accum = rgb
        return FrameResult(version=version, stage=stage, step=view.step, rgb=rgb, camera=cam,
                           hit_pixels=int(frame.hit.sum()), render_ms=frame.render_ms,
                           build_ms=step_grid.build_ms, passes=passes, final=False)  # fmt: skip

    def settings(self, view: ViewSettings, shadows: int = 0, seed: int = 0, ao: int = 0
                 ) -> Settings:  # fmt: skip
        """The render Settings of a view: ``shadows`` rays with jitter ``seed``, ``ao`` rays
        of AO sample set ``seed`` (pass ``seed + 1``)."""
        lit = view.light
        return replace(
            self.base,
            attribute=view.attribute,
            colormap=view.colormap,
            value_range=view.value_range if view.attribute else None,
            cull=tuple((name, lo, hi) for name, (lo, hi) in view.cull.items()),
            light=self.light if lit else None,
            shadows=shadows if lit else 0,
            shadow_seed=seed,
            ao=ao,
            ao_distance=view.ao_distance,
            ao_sets=1,
            ao_set=seed,
        )


def has_passes(view: ViewSettings) -> bool:
    """Whether the view refines at rest: the light on with shadows, or AO (not while a
    series plays)."""
    return not view.playing and ((view.light and view.shadows > 0) or view.ao > 0)
