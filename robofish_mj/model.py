"""Find the MJCF, apply parameters, and look up ids by name.

The only module that knows file paths. ``load(params)`` reads
``models/robofish/scene.xml`` (or ``robofish.xml``), writes every
parameter-dependent number through ``mujoco.MjSpec`` and compiles.
:func:`derive` computes those numbers as plain floats, so tests and the
analytic model can check them without MuJoCo.

MuJoCo frames: world z up; fish body x forward, y port, z up. NED (the paper's)
is obtained by flipping y and z (``NED_FLIP``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .params import DEFAULT, FishParams

__all__ = [
    "Derived",
    "FishIds",
    "NED_FLIP",
    "euler_zyx",
    "derive",
    "load",
    "snout_geometry",
    "model_dir",
    "xml_path",
    "ids",
]

# diag(1, -1, -1): MuJoCo (z up, y port) <-> NED (z down, y starboard), world and body alike.
NED_FLIP = np.diag([1.0, -1.0, -1.0])


def euler_zyx(R: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) (rad) of a body-to-earth rotation matrix (3, 3), zyx
    (docs/model.md, "Six-DoF body", Eq. 12)."""
    return (
        math.atan2(R[2, 1], R[2, 2]),
        -math.asin(max(-1.0, min(1.0, R[2, 0]))),
        math.atan2(R[1, 0], R[0, 0]),
    )

HULL_BODIES = ("head", "link2", "link3", "link4")
TAIL_JOINTS = ("joint2", "joint3", "joint4")
CHAIN_JOINTS = ("joint2", "joint3", "joint4", "fin")
SERVOS = ("servo2", "servo3", "servo4")
MOTORS = ("motor2", "motor3", "motor4")
BALLASTS = ("ballast_x", "ballast_y")
BUOYANT_GEOMS = ("hull_head", "hull_link2", "hull_link3", "hull_link4", "fin")
# Actuator groups (MJCF): 1 servos, 2 raw-torque motors, 3 ballast servos.
SERVO_GROUP, MOTOR_GROUP = 1, 2
BALLAST_RADIUS = 0.006  # m, visual sphere of each ballast mass


def model_dir() -> Path:
    """Directory holding robofish.xml and scene.xml (source tree or installed wheel)."""
    src = Path(__file__).resolve().parent.parent / "models" / "robofish"
    if (src / "robofish.xml").is_file():
        return src
    installed = Path(__file__).resolve().parent / "models" / "robofish"  # wheel: package data robofish_mj.models
    if (installed / "robofish.xml").is_file():
        return installed
    raise FileNotFoundError(
        f"robofish MJCF not found in {src} or {installed}; reinstall the package (pip install .)"
    )


def xml_path(scene: bool = True) -> Path:
    """Path of scene.xml (water scene with the fish) or robofish.xml (the fish alone)."""
    return model_dir() / ("scene.xml" if scene else "robofish.xml")


@dataclass(frozen=True)
class Derived:
    """Parameter-dependent numbers of the MJCF, in the MuJoCo body frames (m, kg, kg m^2).

    Attributes:
        volumes: displaced volume of head, links 2-4 and fin (m^3), (5,).
        masses: total mass of each link, ballasts included in the head (kg), (5,).
        shell_mass: head mass without the ballasts (kg).
        com_drop: how far each hull link's COM sits below its centroid (m).
        inertias: diagonal inertias of head shell, links 2-4, fin (kg m^2), (5, 3).
        geom_centres: centroid of each buoyant geom in its body frame, (5, 3).
        body_pos: position of link2, link3, link4, fin in their parents, (4, 3).
        cb_x: centre of buoyancy (straight pose) along the head's x (m).
        total_mass: kg.  total_volume: m^3.
        ballast_inertia: of each ballast sphere (kg m^2).
    """

    volumes: tuple
    masses: tuple
    shell_mass: float
    com_drop: float
    inertias: tuple
    geom_centres: tuple
    body_pos: tuple
    cb_x: float
    total_mass: float
    total_volume: float
    ballast_inertia: float


def _triangle(diag: tuple) -> tuple:
    """Diagonal inertia (3,) raised where needed so that each moment <= the sum of the other two."""
    ixx, iyy, izz = diag
    izz = max(izz, ixx - iyy, iyy - ixx)
    iyy = max(iyy, izz - ixx)
    return (ixx, iyy, izz)


def derive(params: FishParams | None = None) -> Derived:
    """Masses, inertias and positions the model gets from ``params`` (no MuJoCo).

    Each link's mass is density_ratio * rho * V (D9: neutral when the ratio is 1);
    hull COMs drop by ``com_drop`` so that, with the ballasts at depth h, the whole
    fish has CG ``cg_below_cb`` below CB. Yaw inertias are m l^2/12 (docs/model.md, "Parameters");
    roll m (b^2 + c^2)/5 and pitch m (l^2/12 + c^2/5) for the ellipsoidal sections.
    A short, wide section (l^2/12 + l^2/12 < b^2/5) would break the triangle
    inequality MuJoCo requires (I_yy + I_zz >= I_xx); its yaw inertia is then
    raised to I_xx - I_yy (``_triangle``; the default fish is not affected).

    Raises:
        ValueError: when the parameters cannot make a consistent fish (ballasts
            heavier than the head, or a CG drop outside the hull).
    """
    p = params or DEFAULT
    g, ms = p.geometry, p.masses
    l = g.link_lengths
    a = [li / 2 for li in l]
    b, c = g.hull_half_widths, g.hull_half_heights
    vol = [4.0 / 3.0 * math.pi * a[i] * b[i] * c[i] for i in range(4)]
    vol.append(l[4] * g.fin_thickness * p.fin.span)
    rho = p.fluid.density * ms.density_ratio
    mass = [rho * v for v in vol]
    mb = ms.ballast_mass_x + ms.ballast_mass_y
    shell = mass[0] - mb
    if shell <= 0.2 * mass[0]:
        raise ValueError(
            f"masses.ballast_mass_x + ballast_mass_y = {mb:.4g} kg leaves too little head mass "
            f"(head {mass[0]:.4g} kg); allowed: ballasts <= 80 % of the head mass"
        )
    total = sum(mass)
    hull_mass = shell + sum(mass[1:4])
    drop = (total * ms.cg_below_cb - mb * ms.ballast_depth) / hull_mass
    if not 0.0 <= drop < 0.5 * min(c):
        raise ValueError(
            f"masses.cg_below_cb = {ms.cg_below_cb:g} m needs hull COMs {drop * 1e3:.2f} mm below their "
            f"centroids; allowed: 0 to {0.5e3 * min(c):.2f} mm (change cg_below_cb or ballast_depth)"
        )
    rb = BALLAST_RADIUS
    ib = 0.4 * ms.ballast_mass_x * rb**2
    inert = []
    for i in range(4):
        # head: shell + ballasts together carry m_1's inertia (docs/model.md, "Parameters" gives
        # the whole link's)
        mi = mass[i]
        full = (mi * (b[i] ** 2 + c[i] ** 2) / 5, mi * (a[i] ** 2 / 3 + c[i] ** 2 / 5), mi * a[i] ** 2 / 3)
        if i == 0:
            full = tuple(max(v - 2 * ib, 0.25 * v) for v in full)
        inert.append(_triangle(full))
    t, L, m5 = g.fin_thickness, p.fin.span, mass[4]
    inert.append((m5 * (t**2 + L**2) / 12, m5 * (l[4] ** 2 + L**2) / 12, m5 * (l[4] ** 2 + t**2) / 12))
    centres = [(0.0, 0.0, 0.0)] + [(-a[i], 0.0, 0.0) for i in range(1, 5)]
    body_pos = [(-a[0], 0.0, 0.0), (-l[1], 0.0, 0.0), (-l[2], 0.0, 0.0), (-l[3], 0.0, 0.0)]
    # centroids along the straight fish, head frame
    xs = [0.0]
    joint_x = -a[0]
    for i in range(1, 5):
        xs.append(joint_x - a[i])
        joint_x -= l[i]
    cb_x = sum(v * x for v, x in zip(vol, xs)) / sum(vol)
    return Derived(
        volumes=tuple(vol),
        masses=tuple(mass),
        shell_mass=shell,
        com_drop=drop,
        inertias=tuple(inert),
        geom_centres=tuple(centres),
        body_pos=tuple(body_pos),
        cb_x=cb_x,
        total_mass=total,
        total_volume=sum(vol),
        ballast_inertia=ib,
    )


def snout_geometry(params: FishParams | None = None) -> dict:
    """``nose_ahead_m`` (the nose site ahead of the ``cb`` site along the head's x, m) and
    ``body_length_m`` (m): the Trajectory fields that place the snout."""
    p = params or DEFAULT
    return {"nose_ahead_m": p.geometry.link_lengths[0] / 2 - derive(p).cb_x, "body_length_m": p.geometry.body_length}


def _apply(spec, p: FishParams) -> None:
    """Write every parameter-dependent number of ``p`` into ``spec`` (in place)."""
    import mujoco

    d = derive(p)
    g = p.geometry
    opt = spec.option
    opt.timestep = p.timestep
    opt.integrator = {
        "Euler": mujoco.mjtIntegrator.mjINT_EULER,
        "RK4": mujoco.mjtIntegrator.mjINT_RK4,
        "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    }[p.integrator]
    opt.density = p.fluid.density
    opt.viscosity = p.fluid.viscosity
    opt.gravity = [0.0, 0.0, -p.fluid.gravity]
    # drive: disable the actuator group that is not in use (docs/model.md, "Tail drive";
    # docs/decisions.md, "Servo drive")
    opt.disableactuator = 1 << (MOTOR_GROUP if p.servo.drive == "servo" else SERVO_GROUP)

    a = [li / 2 for li in g.link_lengths]
    for i, name in enumerate(HULL_BODIES):
        body = spec.body(name)
        mass = d.shell_mass if i == 0 else d.masses[i]
        body.mass = mass
        body.ipos = [-a[i] if i else 0.0, 0.0, -d.com_drop]
        body.inertia = list(d.inertias[i])
        geom = spec.geom(f"hull_{name}")
        geom.size = [a[i], g.hull_half_widths[i], g.hull_half_heights[i]]
        geom.pos = list(d.geom_centres[i])
        geom.fluid_coefs = list(p.fluid.hull_fluidcoef)
    fin = spec.body("fin")
    fin.mass = d.masses[4]
    fin.ipos = list(d.geom_centres[4])
    fin.inertia = list(d.inertias[4])
    fgeom = spec.geom("fin")
    fgeom.size = [a[4], g.fin_thickness / 2, p.fin.span / 2]
    fgeom.pos = list(d.geom_centres[4])
    spec.site("fin_centre").pos = [-a[4], 0.0, 0.0]
    spec.site("fin_te").pos = [-g.link_lengths[4], 0.0, 0.0]
    spec.site("nose").pos = [a[0], 0.0, 0.0]
    spec.site("cb").pos = [d.cb_x, 0.0, 0.0]
    for name, pos in zip(("link2", "link3", "link4", "fin"), d.body_pos):
        spec.body(name).pos = list(pos)

    s = p.servo
    rng = math.radians(s.range_deg)
    k_spring = s.spring_stiffness if s.drive == "torque" else 0.0
    for jname in TAIL_JOINTS:
        j = spec.joint(jname)
        j.stiffness = [k_spring, 0.0, 0.0]
        j.damping = [s.joint_damping, 0.0, 0.0]
        j.armature = s.armature
        j.range = [-rng, rng]
    fj = spec.joint("fin")
    fj.stiffness = [p.fin.stiffness, 0.0, 0.0]
    fj.damping = [p.fin.damping, 0.0, 0.0]
    frng = math.radians(p.fin.range_deg)
    fj.range = [-frng, frng]
    for name in SERVOS:
        act = spec.actuator(name)
        act.gainprm[0] = s.kp
        act.biasprm[1] = -s.kp
        act.biasprm[2] = -s.kd
        act.forcerange = [-s.torque_limit, s.torque_limit]
        act.ctrlrange = [-rng, rng]
    for name in MOTORS:
        spec.actuator(name).ctrlrange = [-s.torque_limit, s.torque_limit]

    ms, bl = p.masses, p.ballast
    for name, mass, stroke in (
        ("ballast_x", ms.ballast_mass_x, bl.stroke_x),
        ("ballast_y", ms.ballast_mass_y, bl.stroke_y),
    ):
        body = spec.body(name)
        body.pos = [0.0, 0.0, -ms.ballast_depth]
        body.mass = max(mass, 1e-6)
        ib = 0.4 * max(mass, 1e-6) * BALLAST_RADIUS**2
        body.inertia = [ib, ib, ib]
        spec.joint(name).range = [-stroke, stroke]
        act = spec.actuator(name)
        act.gainprm[0] = bl.kp
        act.biasprm[1] = -bl.kp
        act.biasprm[2] = -bl.kv
        act.ctrlrange = [-stroke, stroke]


def load(params: FishParams | None = None, *, scene: bool = True, skin: bool = True):
    """Compile the robofish model with ``params`` applied.

    Args:
        params: the fish; defaults to ``robofish_mj.params.DEFAULT``.
        scene: True for scene.xml (water, floor, lights, cameras), False for the fish alone.
        skin: add the physics-inert carp skin (``robofish_mj.skin``) and hide the hull
            ellipsoids; False shows the ellipsoids instead. The dynamics are the same.

    Returns:
        mujoco.MjModel. Compile before installing the hydrodynamics callback
        (``robofish_mj.hydro.installed``).
    """
    import mujoco

    p = params or DEFAULT
    if not isinstance(p, FishParams):
        raise ValueError(f"params must be a robofish_mj.params.FishParams, got {type(p).__name__}")
    spec = mujoco.MjSpec.from_file(str(xml_path(scene)))
    _apply(spec, p)
    if skin:
        from . import skin as fishskin

        fishskin.add(spec, p, bodies=HULL_BODIES + ("fin",), hidden=BUOYANT_GEOMS + BALLASTS)
    return spec.compile()


@dataclass(frozen=True)
class FishIds:
    """Ids and addresses looked up once by name (ARCHITECTURE rule 2)."""

    head: int
    fin_body: int
    hull_bodies: tuple
    buoyant_geoms: tuple
    buoyant_bodies: tuple
    cb_site: int
    fin_centre: int
    fin_te: int
    nose: int
    root_qpos: int
    root_dof: int
    chain_qpos: tuple
    chain_dof: tuple
    ballast_qpos: tuple
    servos: tuple
    motors: tuple
    ballasts: tuple


def ids(model) -> FishIds:
    """Name -> id lookups for a compiled robofish model."""
    import mujoco

    def oid(kind, name):
        i = mujoco.mj_name2id(model, kind, name)
        if i < 0:
            raise ValueError(f"model has no {kind.name[6:].lower()} named {name!r}; is it a robofish model?")
        return i

    B, G, S, J, A = (
        mujoco.mjtObj.mjOBJ_BODY,
        mujoco.mjtObj.mjOBJ_GEOM,
        mujoco.mjtObj.mjOBJ_SITE,
        mujoco.mjtObj.mjOBJ_JOINT,
        mujoco.mjtObj.mjOBJ_ACTUATOR,
    )
    geoms = tuple(oid(G, n) for n in BUOYANT_GEOMS)
    root = oid(J, "root")
    chain = tuple(oid(J, n) for n in CHAIN_JOINTS)
    return FishIds(
        head=oid(B, "head"),
        fin_body=oid(B, "fin"),
        hull_bodies=tuple(oid(B, n) for n in HULL_BODIES),
        buoyant_geoms=geoms,
        buoyant_bodies=tuple(int(model.geom_bodyid[g]) for g in geoms),
        cb_site=oid(S, "cb"),
        fin_centre=oid(S, "fin_centre"),
        fin_te=oid(S, "fin_te"),
        nose=oid(S, "nose"),
        root_qpos=int(model.jnt_qposadr[root]),
        root_dof=int(model.jnt_dofadr[root]),
        chain_qpos=tuple(int(model.jnt_qposadr[j]) for j in chain),
        chain_dof=tuple(int(model.jnt_dofadr[j]) for j in chain),
        ballast_qpos=tuple(int(model.jnt_qposadr[oid(J, n)]) for n in BALLASTS),
        servos=tuple(oid(A, n) for n in SERVOS),
        motors=tuple(oid(A, n) for n in MOTORS),
        ballasts=tuple(oid(A, n) for n in BALLASTS),
    )
