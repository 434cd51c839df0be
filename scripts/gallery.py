"""Write the README gallery: a still of the skinned fish and a frame strip of P2 tracking.

Usage:
    python scripts/gallery.py [--out docs/images]

Writes robofish.png (the fish swimming forward, portrait camera, 640x480) and
p2_strip.png (four frames of the closed-loop P2 run, path camera, reference
path and trail drawn). Both come from one simulation each, as ``robofish render``.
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
from robofish_mj.plant import FishState

STRIP_TIMES_S = (6.0, 20.0, 34.0, 48.0)


def p2_strip(out: Path, *, width: int = 400, height: int = 300) -> None:
    """Frames of P2 at STRIP_TIMES_S side by side (path camera, path and trail overlaid)."""
    import mediapy

    path = get_path("p2")
    reference = path.position(np.linspace(0.0, path.duration, 400))
    frames = []

    def drive(stepper) -> None:
        reader = FishState(stepper.model)
        trail = []
        with render.FrameRenderer(stepper.model, width=width, height=height, camera="path") as fr:
            t = 0.0
            for t_frame in STRIP_TIMES_S:
                while t < t_frame:
                    t = min(t + 0.25, t_frame)
                    stepper.advance_to(t)
                    trail.append(reader.position_ned(stepper.data))
                frames.append(fr.render(stepper.data, path_ned=reference, trail_ned=np.array(trail)))

    run_track(path, duration=max(STRIP_TIMES_S) + 0.1, driver=drive)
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
