"""Milliseconds per rendered frame (640x480 by default) with robofish_mj.render's defaults.

Usage:
    python benchmarks/frame_time.py [--width 640] [--height 480] [--frames 60] [--repeats 7]

Renders the fish swimming forward (state advanced between frames, like a video)
from every camera, with and without the path/trail overlays, and prints the
median and best wall-clock ms per frame (update_scene + overlays + render +
readPixels) and the CPU ms per frame of the whole process (llvmpipe's threads
included). Best-of-repeats is the number to compare with the target
(<= 12 ms/frame on a 2-core CPU with EGL/llvmpipe, the carp skin drawn): it is
the least disturbed by other processes. Also prints, on the same renderer and
in the same run, what MuJoCo's own drawing would cost (the skybox instead of
FrameRenderer's fog-coloured backdrop, trilinear sand instead of GL_NEAREST
minification: the frame before these were changed), what the optional scene
features cost, the skinless model (hull ellipsoids) and ``show_hydro``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import robofish_mj.render as render  # noqa: I001  (sets MUJOCO_GL before mujoco)

import mujoco
import numpy as np

from robofish_mj import model as fishmodel
from robofish_mj.openloop import tail_controls
from robofish_mj.params import DEFAULT

TARGET_MS = 12.0


def _states(nframe: int, *, skin: bool = True):
    """MjData snapshots (qpos) of a short forward swim, one per frame (no hydro: kinematics only)."""
    m = fishmodel.load(DEFAULT, skin=skin)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    ids = fishmodel.ids(m)
    qs = []
    for k in range(nframe):
        t = k / 30.0
        servo, _ = tail_controls(np.array([t + 1.0]), DEFAULT, "forward")
        # pose the tail as the servo references would, and move the fish forward
        d.qpos[list(ids.chain_qpos[:3])] = servo[0]
        d.qpos[ids.root_qpos] = 0.3 * t
        mujoco.mj_forward(m, d)
        qs.append(d.qpos.copy())
    return m, d, qs


def _toggle(apply):
    """(setup, undo) for :func:`time_frames` from ``apply(fr, on)``: on for the timed frames, then off."""
    return (lambda fr: apply(fr, True)), (lambda fr: apply(fr, False))


def _mujoco_drawing(skybox: bool, trilinear: bool):
    """(setup, undo) that make a FrameRenderer draw as MuJoCo would: its skybox and/or trilinear sand."""
    from OpenGL import GL

    def apply(fr, on: bool) -> None:
        if skybox:
            fr.backdrop = not on
            fr.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = int(on)
        if trilinear:
            fr.floor_min_filter(GL.GL_LINEAR_MIPMAP_LINEAR if on else GL.GL_NEAREST)

    return _toggle(apply)


def _hide_geoms(groups):
    """(setup, undo) that hide the model geoms of these groups (the floor is group 0, the skin 2)."""
    def apply(fr, on: bool) -> None:
        for g in groups:
            fr._option.geomgroup[g] = 0 if on else 1

    return _toggle(apply)


def time_frames(fr, m, d, qs, *, repeats: int, overlay: bool, flags: dict | None = None, change=None):
    th = np.linspace(0, 2 * np.pi, 400)
    path = np.column_stack([2 * np.sin(th), 2 - 2 * np.cos(th), np.zeros_like(th)])
    trail = np.column_stack([np.linspace(-1, 0, 300), np.zeros(300), np.zeros(300)])
    walls, cpus = [], []
    saved = {}
    for k, v in (flags or {}).items():
        saved[k] = int(fr.scene.flags[k])
        fr.scene.flags[k] = v
    if change is not None:
        change[0](fr)
    fr.render(d)  # warm up
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        for q in qs:
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_camlight(m, d)
            if overlay:
                fr.render(d, path_ned=path, trail_ned=trail)
            else:
                fr.render(d)
        walls.append((time.perf_counter() - w0) / len(qs) * 1e3)
        cpus.append((time.process_time() - c0) / len(qs) * 1e3)
    if change is not None:
        change[1](fr)
    for k, v in saved.items():
        fr.scene.flags[k] = v
    return statistics.median(walls), min(walls), statistics.median(cpus)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    m, d, qs = _states(args.frames)
    print(f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}  mujoco {mujoco.__version__}  {os.cpu_count()} CPUs  "
          f"{args.width}x{args.height}  {args.frames} frames x {args.repeats} repeats")
    try:
        load = os.getloadavg()[0]
        print(f"load average (1 min) before: {load:.2f}")
    except OSError:
        pass
    print(f"{'case':48s} {'median ms':>9s} {'best ms':>8s} {'cpu ms':>7s}")
    best_default = cpu_default = None
    F = mujoco.mjtRndFlag
    for cam in render.CAMERAS:
        with render.FrameRenderer(m, width=args.width, height=args.height, camera=cam) as fr:
            for overlay in (False, True):
                med, best, cpu = time_frames(fr, m, d, qs, repeats=args.repeats, overlay=overlay)
                label = f"{cam}{' + path/trail' if overlay else ''}"
                print(f"{label:48s} {med:9.2f} {best:8.2f} {cpu:7.2f}", flush=True)
                if cam == "tracking" and not overlay:
                    best_default, cpu_default = best, cpu
            if cam == "tracking":
                # the frame as MuJoCo draws it (before), alternated with the default, same renderer
                before = _mujoco_drawing(skybox=True, trilinear=True)
                rows = {"  (tracking, default, again)": None, "  (tracking, MuJoCo's skybox + trilinear sand)": before}
                for _ in range(2):
                    for name, change in rows.items():
                        med, best, cpu = time_frames(fr, m, d, qs, repeats=max(3, args.repeats // 2), overlay=False,
                                                     change=change)
                        print(f"{name:48s} {med:9.2f} {best:8.2f} {cpu:7.2f}", flush=True)
                for name, flags, change in (
                    ("  (tracking, skybox, not the backdrop)", None, _mujoco_drawing(skybox=True, trilinear=False)),
                    ("  (tracking, trilinear sand)", None, _mujoco_drawing(skybox=False, trilinear=True)),
                    ("  (tracking, skin hidden)", None, _hide_geoms([2])),
                    ("  (tracking, floor hidden)", None, _hide_geoms([0])),
                    ("  (tracking, fish and floor hidden)", None, _hide_geoms([0, 2])),
                    ("  (tracking, reflection on)", {F.mjRND_REFLECTION: 1}, None),
                ):
                    med, best, cpu = time_frames(fr, m, d, qs, repeats=max(3, args.repeats // 2), overlay=False,
                                                 flags=flags, change=change)
                    print(f"{name:48s} {med:9.2f} {best:8.2f} {cpu:7.2f}", flush=True)
    for label, skin, show in (("tracking, no skin (ellipsoids)", False, False), ("tracking, show_hydro", True, True)):
        m2, d2, qs2 = _states(args.frames, skin=skin)
        with render.FrameRenderer(m2, width=args.width, height=args.height, camera="tracking", show_hydro=show) as fr:
            med, best, cpu = time_frames(fr, m2, d2, qs2, repeats=args.repeats, overlay=False)
        print(f"{label:48s} {med:9.2f} {best:8.2f} {cpu:7.2f}", flush=True)
    ncpu = os.cpu_count() or 1
    print(f"tracking CPU ms/frame / {ncpu} cores = {cpu_default / ncpu:.2f} ms: the wall time on an idle machine "
          "if llvmpipe's threads split the work evenly (a lower bound)")
    ok = best_default is not None and best_default <= TARGET_MS
    print(f"tracking camera, defaults: best {best_default:.2f} ms/frame; target <= {TARGET_MS:g} ms: "
          f"{'met' if ok else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
