"""``robofish reproduce``: the paper's results in one command.

Writes ``DIR/report.md`` (Tables 1-3 and the free-swim numbers, paper beside
ours, each difference explained; Table 3 with the paper's numbers, the paper's Eq. 23
law on our fish and our guidance), ``DIR/results.json`` (every number: ``table3`` is our
guidance, ``table3_paper_law`` the paper's law, ``table2_together`` roll and pitch stepped together),
``DIR/figures/*.png`` (Figs. 11-13, 17-24) and ``DIR/videos/p1.mp4``,
``DIR/videos/p2.mp4``. Everything is written into a temporary folder beside
DIR and moved into place at the end, so an interrupted run leaves no
half-written report. An existing DIR is replaced only with ``--force``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from ._common import Progress, UserError, _finite


def register(sub) -> None:
    p = sub.add_parser(
        "reproduce",
        help="regenerate the paper's tables, figures and videos next to ours",
        description="Run the free swim, Table 1-3 experiments, draw the figures, render P1/P2 videos, write a report.",
    )
    p.add_argument("--out", default="reproduction", metavar="DIR", help="output folder (default: ./reproduction)")
    p.add_argument("--quick", action="store_true", help="shorter runs, videos at 10 frames/s and 320x240 (a few minutes; what CI runs)")
    p.add_argument("--force", action="store_true", help="replace DIR if it exists")
    p.set_defaults(func=run)


def _check_out(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} exists and is not a folder")
    if out.exists() and not force:
        raise UserError(f"--out {out} exists; pass --force to replace it")
    parent = out.resolve().parent
    if not parent.is_dir():
        raise UserError(f"--out: folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"--out: folder {parent} is not writable")


def run(args: argparse.Namespace) -> int:
    from .. import render, report
    from .render import _user_errors

    out = Path(args.out)
    _check_out(out, args.force)
    _user_errors(render.ensure_ffmpeg)  # fail early on a missing ffmpeg
    plan = report.Plan(quick=args.quick)
    bars: list[Progress] = []

    def stage(label: str, total: float):
        if bars:
            bars[-1].close()
        bars.append(Progress(total, label, min_seconds=0.0))
        return bars[-1].update

    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.absolute().parent))
    wall0 = time.perf_counter()
    try:
        (tmp / "videos").mkdir()
        results, series = _user_errors(lambda: report.run_all(plan, stage=stage, video_dir=tmp / "videos"))
        if bars:
            bars[-1].close()
        report.write_figures(series, tmp / "figures")
        results["wall_time_s"] = time.perf_counter() - wall0
        (tmp / "results.json").write_text(json.dumps(_finite(results), indent=2, default=float, allow_nan=False) + "\n")
        (tmp / "report.md").write_text(report.report_markdown(results))
        os.chmod(tmp, 0o755)
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            out.rename(old)
            try:
                tmp.rename(out)
            except BaseException:
                old.rename(out)  # put the previous results back
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    t3, t3p = results["table3"], results["table3_paper_law"]
    print(f"wrote {out}/report.md, results.json, figures/ ({len(report.FIGURES)} PNGs), videos/p1.mp4, videos/p2.mp4")
    print(f"  free swim {results['free_swim']['forward']['surge_speed_mps']:.3f} m/s (paper 0.184); 3-D RMSE, "
          f"our guidance / the paper's Eq. 23 on our fish / the paper: P1 {t3['p1']['rmse_3d_m']:.3f} / "
          f"{t3p['p1']['rmse_3d_m']:.3f} / 0.144 m, P2 {t3['p2']['rmse_3d_m']:.3f} / {t3p['p2']['rmse_3d_m']:.3f} / 0.124 m")
    print(f"  {time.perf_counter() - wall0:.0f} s", file=sys.stderr)
    return 0
