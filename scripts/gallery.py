"""Write the README gallery: a still of the skinned fish and a frame strip of P2 tracking.

Usage:
    python scripts/gallery.py [--out docs/images]

Writes robofish.png (the fish swimming forward, portrait camera, 640x480) and
p2_strip.png (four frames of the closed-loop P2 run, path camera, reference
path and trail drawn). Both replay one simulation each, as ``robofish render``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import robofish_mj.render as render  # noqa: I001  (sets MUJOCO_GL before mujoco)

import numpy as np

from robofish_mj.experiments import run_track
from robofish_mj.control.paths import get_path
from robofish_mj.outputs import write_atomic
from robofish_mj import model as fishmodel
from robofish_mj.params import DEFAULT

STRIP_TIMES_S = (6.0, 20.0, 34.0, 48.0)


def p2_strip(out: Path, *, width: int = 400, height: int = 300) -> None:
    """Frames of P2 at STRIP_TIMES_S side by side (path camera, path and trail overlaid): the run's
    recorded states nearest those times, replayed as ``render.record_video`` does."""
    import mediapy
    import mujoco

    path = get_path("p2")
    reference = path.position(np.linspace(0.0, path.duration, 400))
    traj = run_track(path, duration=max(STRIP_TIMES_S) + 0.1).trajectory
    m = fishmodel.load(DEFAULT.replace(gait__ramp_time=0.0))
    d = mujoco.MjData(m)
    trail_every = np.arange(0, traj.t.size, max(1, int(round(0.25 / np.median(np.diff(traj.t))))))  # every 0.25 s
    frames = []
    with render.FrameRenderer(m, width=width, height=height, camera="path") as fr:
        for i in traj.nearest(STRIP_TIMES_S):
            render.pose(m, d, traj.qpos[i], traj.t[i])
            trail = traj.position_ned[np.append(trail_every[trail_every < i], i)]
            frames.append(fr.render(d, path_ned=reference, trail_ned=trail))
    with write_atomic(out) as tmp:
        mediapy.write_image(tmp, np.hstack(frames))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="docs/images", help="folder to write into (default docs/images)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    render.render_swim(gait="forward", duration=3.2, out_path=out / "robofish.png", camera="portrait")
    p2_strip(out / "p2_strip.png")
    print(f"wrote {out / 'robofish.png'} and {out / 'p2_strip.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
