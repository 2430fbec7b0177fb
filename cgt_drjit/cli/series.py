"""``cgt-render SERIES --frames a:b``: rebuild, render and write every step of a series."""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from .checks import check_grid
from .cluster import check_cluster_args, cluster_requested, run_on_cluster
from .parser import VIDEO_SUFFIXES, UsageError
from .scene_inputs import load_series, make_camera, make_settings, note_camera_inside


def run_series(args: argparse.Namespace) -> dict[str, Any]:
    """Play --frames of a time series: rebuild, render and write every step."""
    from ..grid import SphereCenterGrid
    from ..image_io import write_exr, write_png
    from ..playback import parse_frames, play
    from ..progress import progress

    if args.method != "cgt":
        raise UsageError("time series render with --method cgt (the grid is rebuilt per step)")
    pattern = str(args.out) if args.out is not None else None
    if pattern is not None:
        try:
            first_name = pattern % 0
        except (TypeError, ValueError) as exc:  # not exactly one integer field
            raise UsageError(f"--out {pattern!r}: a series needs a pattern with one integer "
                             f"field such as frames/%04d.png ({exc})") from exc  # fmt: skip
        if "\x00" in first_name:  # %c
            raise UsageError(f"--out {pattern!r}: the pattern makes file names with a NUL")
        Path(first_name).parent.mkdir(parents=True, exist_ok=True)
    if cluster_requested(args):  # --dask / --workers: options checked before loading
        check_cluster_args(args, pattern)
    series = load_series(args)
    try:
        steps = parse_frames(args.frames or ":", len(series))
    except ValueError as exc:  # the message names --frames
        raise UsageError(str(exc)) from exc
    from ..particles import EmptyStepError

    first = None
    for k in steps:  # the first step with particles frames the camera
        try:
            first = series[k]
            break
        except EmptyStepError:
            continue
    if first is None:
        raise UsageError(f"{args.scene}: none of the {len(steps)} steps holds particles")
    camera = make_camera(args, first)
    settings = make_settings(args, first, camera)

    check_grid(SphereCenterGrid, first, args)
    note_camera_inside(camera, first)
    if cluster_requested(args):
        return run_on_cluster(args, steps, first, camera, settings, pattern)

    def per_frame_camera(particles):
        camera = make_camera(args, particles)
        note_camera_inside(camera, particles)
        return camera

    writer = _video_writer(args.video) if args.video is not None else None
    frames, wall = [], []
    try:
        with progress(f"cgt-render: {len(steps)} frames of {args.scene}", len(steps)) as bar:
            for item in play(series, settings, per_frame_camera if args.camera_per_frame
                             else camera, steps, args.lambda_, args.macrocell):  # fmt: skip
                if pattern is not None:
                    target = Path(pattern % item.step)
                    if target.suffix.lower() == ".png":
                        write_png(target, item.frame.rgb)
                    else:
                        f = item.frame
                        write_exr(target, f.rgb, f.hit.astype("float32"), f.depth, f.normal,
                                  f.ids, ao=f.ao)  # fmt: skip
                if writer is not None:
                    from ..image_io import linear_to_srgb8

                    writer.append_data(linear_to_srgb8(item.frame.rgb))
                if item.note:
                    print(f"cgt-render: note: {item.note}; rendered as background",
                          file=sys.stderr)  # fmt: skip
                frames.append({"step": item.step, "time": item.time, "particles": item.particles,
                               "load_wait_ms": item.load_ms, "build_ms": item.build_ms,
                               "render_ms": item.render_ms, "frame_ms": item.frame_ms})  # fmt: skip
                wall.append(time.perf_counter())
                bar.advance()
    finally:
        if writer is not None:
            writer.close()
    full = [f for f in frames if f["particles"]] or frames  # empty steps cost nothing
    later = full[2:] or full
    medians = {key: statistics.median(f[key] for f in later)
               for key in ("frame_ms", "build_ms", "render_ms")}  # fmt: skip
    report = series_report(args, camera, [f["step"] for f in frames], frames, medians, wall,
                           pattern)  # fmt: skip
    return {**report, "frames_per_s": 1e3 / medians["frame_ms"]}


def series_report(args: argparse.Namespace, camera, steps: list[int], frames: list[dict],
                  medians: dict[str, float | None], wall: list[float],
                  out: str | None) -> dict[str, Any]:  # fmt: skip
    """The timing JSON's keys every series run reports (one process or a cluster):
    ``medians`` of the per-frame ms, and the wall clock from the third frame done on
    (loading, build, render and writing, as a viewer sees it)."""
    frame_ms, build_ms = medians["frame_ms"], medians["build_ms"]
    return {
        "scene": str(args.scene),
        "series": True,
        "steps": steps,
        "frames": frames,
        "width": camera.width,
        "height": camera.height,
        **medians,
        "wall_frames_per_s": (len(wall) - 3) / (wall[-1] - wall[2]) if len(wall) > 3 else None,
        "build_share": build_ms / frame_ms if frame_ms else None,
        "out": out,
        "video": str(args.video) if args.video else None,
    }


def _video_writer(path: Path):
    """An imageio writer for .mp4 (imageio-ffmpeg) or .gif, or a clear error."""
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise UsageError(f"--video {path}: unknown video extension; use .mp4 or .gif")
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise UsageError("--video needs imageio: pip install 'cgt_drjit[video]'") from None
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise UsageError("--video .mp4 needs imageio-ffmpeg: pip install 'cgt_drjit[video]' "
                             "(or write a .gif)") from None  # fmt: skip
        return imageio.get_writer(str(path), fps=24, macro_block_size=1)
    return imageio.get_writer(str(path), duration=1 / 12, loop=0)
