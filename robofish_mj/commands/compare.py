"""``robofish compare``: the MuJoCo model against the paper's analytic model, same params.

Runs the forward, ccw and cw gaits from rest in both models and prints the
Trajectory.summary() figures side by side (or JSON). Both sides use the same
FishParams, the same gait functions (robofish_mj.gait) and the same fin force
law (Lighthill trailing-edge force + lift F_J, docs/model.md, "Caudal-fin force in MuJoCo"). By default the
analytic model also gets what the MuJoCo model has and the paper's model lacks:
the tail's reaction on the body (``recoil``: body u, v, r and the tail as one
Lagrangian system), MuJoCo's ellipsoid fluid law on the head and each tail
link (``hull_model="ellipsoid"``), the added mass of each hull link and of the
fin with the numbers MuJoCo's mass matrix carries (``hull_added_mass="links"``,
``robofish_mj.hydro.added_mass_table``) and the straight-line tow drag measured
on the MuJoCo model (:func:`measure_tow_drag`, docs/decisions.md, "Hull drag"). ``--no-hull-added-mass``
takes the added mass out of both (``params.fluid.added_mass`` False in MuJoCo).
What is left is the 3-D multibody (MuJoCo: tail links pitch and roll with the
head, COMs below the hull centres, implicitfast at 1 ms) against the planar tail
on a Fossen body (analytic, BDF). ``--no-recoil --hull fossen`` runs the paper's
own analytic model instead (with Eq. 15's spheroid M_A).

JSON: {"forward": {"mujoco": {...}, "analytic": {...}}, "ccw": {...}, "cw": {...}};
each inner object has surge_speed_mps, mean_thrust_N, peak_thrust_N,
yaw_rate_dps, tail_amplitude_m, sim_time_s, wall_time_s (plus the other
summary keys), in SI units and NED (yaw rate > 0 = clockwise from above).
"""

from __future__ import annotations

import argparse
import importlib

from ._common import Progress, print_json, ranged_float

GAITS = ("forward", "ccw", "cw")
MODELS = ("mujoco", "analytic")
KEYS = (
    ("surge speed", "surge_speed_mps", "m/s", "{:.3f}"),
    ("fin thrust, mean", "mean_thrust_N", "N", "{:.4f}"),
    ("fin thrust, peak", "peak_thrust_N", "N", "{:.4f}"),
    ("yaw rate", "yaw_rate_dps", "deg/s", "{:.2f}"),
    ("tail-tip half amplitude", "tail_amplitude_m", "m", "{:.4f}"),
    ("max |roll|", "max_abs_roll_deg", "deg", "{:.1f}"),
    ("max |pitch|", "max_abs_pitch_deg", "deg", "{:.1f}"),
    ("simulated time", "sim_time_s", "s", "{:.1f}"),
    ("wall time", "wall_time_s", "s", "{:.2f}"),
)


def register(sub) -> None:
    from ..analytic import MUJOCO_TOW_DRAG

    p = sub.add_parser(
        "compare",
        help="run forward/ccw/cw in the MuJoCo and the analytic model and compare",
        description=(
            "Swim forward, ccw and cw from rest in the MuJoCo model and in the paper's analytic "
            "model (numpy/scipy) under the same parameters, and compare speed, thrust, yaw rate "
            "and tail amplitude."
        ),
    )
    p.add_argument("--duration", type=ranged_float("--duration", 0.0, 600.0, lo_open=True, unit="s"),
                   default=20.0, help="simulated seconds per run (default 20)")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="write a PNG overlaying both models' x-y tracks and link angles (atomic)")
    p.add_argument("--force", action="store_true", help="replace the --plot FILE if it exists")
    p.add_argument("--tow-drag", type=ranged_float("--tow-drag", 0.0, 100.0, lo_open=True, unit="kg/m"),
                   default=MUJOCO_TOW_DRAG,
                   help=f"analytic surge drag D = c U^2 in kg/m (default {MUJOCO_TOW_DRAG}, the MuJoCo hull's tow test)")
    p.add_argument("--paper-drag", action="store_true",
                   help="no measured tow drag in the analytic model: its hull's own drag curve (with --hull fossen: "
                        "the X_u, X_|u|u = 3.25 kg/m; docs/model.md, \"Parameters\")")
    p.add_argument("--no-recoil", action="store_true",
                   help="analytic tail on a fixed base, as in the paper (default: tail and body coupled, as in MuJoCo)")
    p.add_argument("--hull", choices=("ellipsoid", "fossen"), default="ellipsoid",
                   help="analytic hull fluid forces: MuJoCo's ellipsoid law on head and tail links (default) or the "
                        "paper's Fossen D(nu) with no drag on the tail links")
    p.add_argument("--hull-added-mass", action=argparse.BooleanOptionalAction, default=True,
                   help="added mass in both models (default): MuJoCo's mass matrix and, with recoil, the analytic "
                        "model carry the same per-link Lamb/Eq. (2) added mass (hydro.added_mass_table); with "
                        "--no-recoil the analytic body has the paper's Eq. (15) spheroid M_A. "
                        "--no-hull-added-mass: in neither")
    p.add_argument("--munk", action="store_true",
                   help="keep the added-mass Coriolis terms C_A of the analytic body-level M_A (Eq. 17, Munk "
                        "moments; only with --no-recoil, where M_A is the spheroid's); with per-link added mass "
                        "the links' velocity products are always in (the ellipsoid law's and the fin's)")
    p.add_argument("--fin-model", choices=("lighthill", "paper"), default="lighthill",
                   help="analytic fin law: Lighthill + lift as MuJoCo (default) or the paper's Eqs. (2)-(3)")
    p.set_defaults(func=run)


def _mujoco_simulate():
    try:
        return importlib.import_module("robofish_mj.openloop").simulate
    except ModuleNotFoundError as exc:
        if exc.name == "robofish_mj.openloop":
            raise RuntimeError("robofish_mj.openloop (the MuJoCo run) is not available in this installation") from None
        raise


TOW_SPEEDS = (0.05, 0.1, 0.2, 0.3, 0.4)  # m/s, the swimming range and above


def measure_tow_drag(params=None, *, speeds=TOW_SPEEDS) -> dict:
    """Straight-line tow drag of the MuJoCo fish: D = c U^2 fitted over ``speeds``
    (docs/decisions.md, "Hull drag").

    The rigid straight fish (keyframe ``rest``: tail joints at 0, joint rates 0) is given a
    forward velocity U along its own x; ``mj_forward`` with the hydrodynamics installed then
    gives the passive hydrodynamic force on the free joint (the ellipsoid hull forces, from the
    callback or MuJoCo as ``fluid.hull_forces`` says, plus the callback's fin forces, which vanish
    on the straight fish). No time stepping: the force
    at a prescribed velocity is the tow force at that terminal speed.

    Returns:
        {"c": least-squares c (kg/m) of D = c U^2, "speeds": U (m/s), "drag": D (N),
        "c_linear": X_u (kg/s) and "c_quadratic" (kg/m) of the fit D = X_u U + c U^2}.
    """
    import mujoco
    import numpy as np

    from .. import hydro
    from .. import model as fishmodel
    from ..params import DEFAULT

    p = params if params is not None else DEFAULT
    m = fishmodel.load(p)
    d = mujoco.MjData(m)
    ids = fishmodel.ids(m)
    U = np.asarray(speeds, dtype=float)
    D = np.empty_like(U)
    with hydro.installed(m, p):
        for i, u in enumerate(U):
            mujoco.mj_resetDataKeyframe(m, d, 0)
            d.qvel[ids.root_dof] = u  # free joint: world-frame linear velocity; the fish heads along world +x
            mujoco.mj_forward(m, d)
            D[i] = -d.qfrc_passive[ids.root_dof]
    c = float(D @ U**2 / (U**2 @ U**2))
    lin, quad = np.linalg.lstsq(np.vstack([U, U**2]).T, D, rcond=None)[0]
    return {"c": c, "speeds": U, "drag": D, "c_linear": float(lin), "c_quadratic": float(quad)}


def compare(params=None, *, duration: float = 20.0, tow_drag: float | None = None, munk: bool = False,
            fin_model: str = "lighthill", recoil: bool = True, hull_model: str = "ellipsoid",
            hull_added_mass: bool = True, gaits=GAITS, progress=None) -> tuple[dict, dict]:
    """Run each gait in both models.

    Args:
        params: FishParams (default DEFAULT).
        duration: simulated seconds per run.
        tow_drag: analytic straight-line drag coefficient (kg/m), e.g. MUJOCO_TOW_DRAG or
            measure_tow_drag()["c"]; None = the analytic hull's own (the D(nu) of docs/model.md,
            "Parameters", or the ellipsoid law's tow curve).
        munk: include C_A (Eq. 17) in the analytic body.
        fin_model: analytic fin law.
        recoil: analytic tail and body coupled (the tail's reaction on the head), as MuJoCo.
        hull_model: analytic hull fluid forces: "ellipsoid" (MuJoCo's law on head and tail
            links, default) or "fossen" (the paper's D(nu), no drag on the tail links).
        hull_added_mass: added mass in both models. True: ``params.fluid.added_mass`` on in
            MuJoCo and, in the analytic model, the same per-link added mass with recoil
            (``hull_added_mass="links"``) or Eq. (15)'s spheroid M_A without. False: in
            neither (``params.fluid.added_mass`` off in MuJoCo).
        gaits: patterns to run.
        progress: optional callable(fraction_done) over all runs, 0..1.

    Returns:
        (summaries {gait: {model: summary dict}}, trajectories {gait: {model: Trajectory}}).
    """
    from .. import analytic
    from ..params import DEFAULT

    params = (params if params is not None else DEFAULT).replace(fluid__added_mass=bool(hull_added_mass))
    analytic_added_mass = ("links" if recoil else "spheroid") if hull_added_mass else "none"
    mj_sim = _mujoco_simulate()
    out, trajs = {}, {}
    for i, gait in enumerate(gaits):
        cb = (lambda t, i=i: progress((i + 0.8 * t / duration) / len(gaits))) if progress else None
        mj = mj_sim(params, gait=gait, duration=duration, progress=cb)
        an = analytic.simulate(params, gait=gait, duration=duration, tow_drag=tow_drag,
                               added_mass_coriolis=munk, fin_model=fin_model, recoil=recoil,
                               hull_model=hull_model, hull_added_mass=analytic_added_mass)
        trajs[gait] = {"mujoco": mj, "analytic": an}
        out[gait] = {"mujoco": mj.summary(), "analytic": an.summary()}
    return out, trajs


def write_plot(trajs: dict, path: str) -> None:
    """PNG: x-y tracks (east right, north up) and joint angles of both models, atomic write."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ..outputs import save_figure

    gaits = list(trajs)
    fig, axes = plt.subplots(2, len(gaits), figsize=(4.5 * len(gaits), 7.5), squeeze=False)
    styles = {"mujoco": dict(color="C0", lw=1.4), "analytic": dict(color="C3", lw=1.2, ls="--")}
    for j, gait in enumerate(gaits):
        ax = axes[0, j]
        for model, tr in trajs[gait].items():
            ax.plot(tr.position_ned[:, 1], tr.position_ned[:, 0], label=model, **styles[model])
        ax.set_title(f"{gait}: track (NED)")
        ax.set_xlabel("y east (m)")
        ax.set_ylabel("x north (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=8)
        ax = axes[1, j]
        for model, tr in trajs[gait].items():
            sel = tr.t >= tr.t[-1] - 1.0
            for k in range(4):
                ax.plot(tr.t[sel], np.degrees(tr.joint_angles[sel, k]), color=f"C{k}",
                        ls=styles[model].get("ls", "-"), lw=1.0,
                        label=f"θ{k + 2} {model}" if j == 0 else None)
        ax.set_title(f"{gait}: joint angles, last 1 s (solid MuJoCo, dashed analytic)")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("deg")
        if j == 0:
            ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def run(args: argparse.Namespace) -> int:
    if args.plot:  # fail before the runs
        from ..outputs import check_output_path

        check_output_path(args.plot, force=args.force, suffixes=(".png",), option="--plot")
    bar = Progress(1.0, "compare")
    tow = None if args.paper_drag else args.tow_drag
    out, trajs = compare(duration=args.duration, tow_drag=tow, munk=args.munk, fin_model=args.fin_model,
                         recoil=not args.no_recoil, hull_model=args.hull, hull_added_mass=args.hull_added_mass,
                         progress=bar.update)
    bar.close()
    if args.plot:
        write_plot(trajs, args.plot)
    if args.json:
        print_json(out)
        return 0
    drag = "hull's own drag" if tow is None else f"tow drag {tow:g} kg/m"
    print(f"robofish compare: {args.duration:g} s per run; analytic: {args.fin_model} fin, {args.hull} hull, {drag}, "
          f"recoil {'off' if args.no_recoil else 'on'}, "
          f"M_A {('spheroid' if args.no_recoil else 'per link, as MuJoCo') if args.hull_added_mass else 'off (both)'}, "
          f"C_A {'on' if args.munk else 'off'}")
    for gait in GAITS:
        print(f"\n  {gait:<28} {'mujoco':>10} {'analytic':>10}")
        for label, key, unit, fmt in KEYS:
            a, b = out[gait]["mujoco"][key], out[gait]["analytic"][key]
            print(f"  {label + ' (' + unit + ')':<28} {fmt.format(a):>10} {fmt.format(b):>10}")
    if args.plot:
        print(f"\nplot written to {args.plot}")
    return 0
