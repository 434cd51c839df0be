"""Physical and numerical parameters of the robotic carp.

Every field carries its SI unit and its source: "paper" (Koca et al.,
Appl. Sci. 2018, 8, 180), "assumed" (an engineering estimate, derived in
docs/model.md, "Parameters") or "calibrated" (fitted on the MuJoCo model, docs/decisions.md).

All dataclasses are frozen; build variants with :func:`dataclasses.replace`.
Validation happens in ``__post_init__`` and raises :class:`ValueError` naming
the field, the value and the allowed range. This module does not import mujoco.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "Geometry",
    "Masses",
    "Fluid",
    "Fin",
    "Servo",
    "Ballast",
    "Gait",
    "FishParams",
    "DEFAULT",
    "check_range",
]

INFLOW_MODES = ("relative", "fixed")
HULL_FORCE_SOURCES = ("callback", "mujoco")
# Largest stable and accurate time step per integrator (s), measured on the default fish (FishParams).
MAX_TIMESTEP = {"implicitfast": 0.0015, "implicit": 0.0015, "Euler": 0.001, "RK4": 0.001}
DRIVES = ("servo", "torque")


def check_int(name: str, value: Any, lo: int) -> int:
    """Return ``value`` as an int if it is an integer (Python or NumPy, not a bool) >= ``lo``.

    Raises:
        ValueError: naming ``name``, the bound and the value.
    """
    if isinstance(value, bool) or not (isinstance(value, numbers.Integral) and value >= lo):
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    return int(value)


def check_range(
    name: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> float:
    """Return ``value`` as a float if it is finite and inside [lo, hi].

    Raises:
        ValueError: naming ``name``, the value and the allowed range.
    """
    u = f" {unit}" if unit else ""
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    rng = f"{'(' if lo_open or lo is None else '['}{lo_s}, {hi_s}{')' if hi_open or hi is None else ']'}"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in {rng}{u}, got {value!r}") from None
    bad = not math.isfinite(v)
    if lo is not None:
        bad = bad or (v <= lo if lo_open else v < lo)
    if hi is not None:
        bad = bad or (v >= hi if hi_open else v > hi)
    if bad:
        raise ValueError(f"{name} must be in {rng}{u}, got {value!r}")
    return v


def _check_tuple(name: str, values: Any, n: int, lo=None, hi=None, *, lo_open=False, unit="") -> tuple:
    try:
        vals = tuple(values)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of {n} numbers, got {values!r}") from None
    if len(vals) != n:
        raise ValueError(f"{name} must have {n} entries, got {len(vals)}: {values!r}")
    return tuple(
        check_range(f"{name}[{i}]", v, lo, hi, lo_open=lo_open, unit=unit) for i, v in enumerate(vals)
    )


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}; got {value!r}")


@dataclass(frozen=True)
class Geometry:
    """Link lengths and hull shape. Body frame: x forward, links in a row tailward."""

    # l_1..l_5: head, three servo links, caudal fin (m). Paper (docs/model.md, "Links and joints");
    # total 0.200 m.
    link_lengths: tuple[float, float, float, float, float] = (0.044, 0.043, 0.040, 0.010, 0.063)
    # Hull ellipsoid half-widths (lateral semi-axes) of links 1-4 (m). Assumed: sized so
    # rho*V reproduces the masses 0.027/0.040/0.015/0.0015 kg at width/height
    # 0.6, 0.6, 0.45, 0.3 (tapering to the peduncle; docs/model.md, "Parameters").
    hull_half_widths: tuple[float, float, float, float] = (0.0133, 0.0163, 0.0090, 0.0046)
    # Hull ellipsoid half-heights (vertical semi-axes) of links 1-4 (m). Assumed, as above;
    # the tallest section is 54 mm (carp: <= 52 mm at 0.2 m, docs/model.md, "Parameters").
    hull_half_heights: tuple[float, float, float, float] = (0.0221, 0.0272, 0.0199, 0.0155)
    # Caudal-fin plate thickness (m). Assumed: 0.8 mm gives the fin mass 0.003 kg
    # (docs/model.md, "Parameters").
    fin_thickness: float = 0.0008

    def __post_init__(self) -> None:
        _check_tuple("geometry.link_lengths", self.link_lengths, 5, 0.0, 1.0, lo_open=True, unit="m")
        _check_tuple("geometry.hull_half_widths", self.hull_half_widths, 4, 0.0, 0.5, lo_open=True, unit="m")
        _check_tuple("geometry.hull_half_heights", self.hull_half_heights, 4, 0.0, 0.5, lo_open=True, unit="m")
        check_range("geometry.fin_thickness", self.fin_thickness, 0.0, 0.05, lo_open=True, unit="m")

    @property
    def body_length(self) -> float:
        """Total length BL (m)."""
        return float(sum(self.link_lengths))


@dataclass(frozen=True)
class Masses:
    """Mass distribution. Link masses follow the hull volumes (see model.py)."""

    # Mean fish density over water density (-). 1.0 = neutrally buoyant (D9);
    # every link's mass is density_ratio * rho * V_link.
    density_ratio: float = 1.0
    # m_x, m_y: ballast masses sliding along x and y in the head, part of m_1 (kg). Assumed
    # (docs/model.md, "Parameters").
    ballast_mass_x: float = 0.008
    ballast_mass_y: float = 0.008
    # h_x = h_y: ballast depth below the head's centre line (m). Assumed (docs/model.md, "Parameters").
    ballast_depth: float = 0.005
    # BG: centre of gravity below the centre of buoyancy, ballast neutral (m). Assumed
    # (docs/model.md, "Parameters"; docs/decisions.md, "Neutral buoyancy").
    cg_below_cb: float = 0.003

    def __post_init__(self) -> None:
        check_range("masses.density_ratio", self.density_ratio, 0.5, 2.0)
        check_range("masses.ballast_mass_x", self.ballast_mass_x, 0.0, 0.02, unit="kg")
        check_range("masses.ballast_mass_y", self.ballast_mass_y, 0.0, 0.02, unit="kg")
        check_range("masses.ballast_depth", self.ballast_depth, 0.0, 0.02, unit="m")
        check_range("masses.cg_below_cb", self.cg_below_cb, 0.0, 0.015, unit="m")


@dataclass(frozen=True)
class Fluid:
    """Water and the hull's built-in (MuJoCo ellipsoid) fluid model."""

    # rho: water density (kg/m^3). Assumed (docs/model.md, "Parameters").
    density: float = 1000.0
    # Dynamic viscosity of water at ~22 C (Pa s). Issue 2.
    viscosity: float = 0.0009
    # g: gravitational acceleration (m/s^2). Assumed (docs/model.md, "Parameters").
    gravity: float = 9.81
    # MuJoCo ellipsoid-model coefficients of the hull geoms: blunt drag, slender
    # drag, angular drag, Kutta lift, Magnus lift (-). Calibrated (docs/decisions.md, "Hull drag"): blunt drag
    # 0.5 -> 0.1, a tandem-shielding correction (four ellipsoids in a row each see
    # the full frontal-area drag in MuJoCo; a real body shields its rear sections).
    # Kutta lift 1 -> 0 and Magnus lift 1 -> 0: the hull sections are neither
    # lifting surfaces nor spinning bodies in a uniform stream; on the undulating
    # tandem ellipsoids MuJoCo's Kutta term gave a spurious mean vertical force (the
    # fish dived or rose 1.4-1.7 m in 10 s) and its Magnus term a speed-dependent
    # pitch-up (+13 deg at 0.4 m/s) beyond the ballast's authority. The fin's lift
    # is in the callback; drag and the added-mass velocity terms are the ellipsoid law's.
    hull_fluidcoef: tuple[float, float, float, float, float] = (0.1, 0.25, 1.5, 0.0, 0.0)
    # Who evaluates that ellipsoid model: "callback" = robofish's passive callback, the same law
    # as MuJoCo's term for term, taken explicitly (MuJoCo's own fluid model is switched off while
    # the callback is installed, so the implicit integrators no longer differentiate it: a step
    # 2-3x cheaper); "mujoco" = MuJoCo's fluid model, differentiated by implicit/implicitfast
    # (the reference). docs/model.md, "Hull fluid forces in the callback".
    hull_forces: str = "callback"
    # Fin inflow: "relative" = the fin's actual velocity through the water;
    # "fixed" = the paper's constant U_m along the body axis (D3).
    inflow: str = "relative"
    # U_m: the paper's constant inflow speed at the fin (m/s). Paper.
    inflow_speed: float = 0.08
    # Potential-flow added mass in the equations of motion: Lamb's coefficients on each hull
    # ellipsoid, Eq. (2)'s m_a normal to the fin (docs/model.md, "Added mass"). False = the
    # water moves with no inertia of its own (MuJoCo's fluid model alone).
    added_mass: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.added_mass, bool):
            raise ValueError(f"fluid.added_mass must be True or False, got {self.added_mass!r}")
        check_range("fluid.density", self.density, 0.0, 2000.0, lo_open=True, unit="kg/m^3")
        check_range("fluid.viscosity", self.viscosity, 0.0, 1.0, unit="Pa s")
        check_range("fluid.gravity", self.gravity, 0.0, 100.0, unit="m/s^2")
        _check_tuple("fluid.hull_fluidcoef", self.hull_fluidcoef, 5, 0.0, 10.0)
        _check_choice("fluid.inflow", self.inflow, INFLOW_MODES)
        _check_choice("fluid.hull_forces", self.hull_forces, HULL_FORCE_SOURCES)
        check_range("fluid.inflow_speed", self.inflow_speed, 0.0, 2.0, unit="m/s")


@dataclass(frozen=True)
class Fin:
    """Caudal fin: force-law geometry (Eqs. 2-3) and the passive peduncle joint."""

    # L: fin span (m). Assumed (docs/model.md, "Parameters").
    span: float = 0.06
    # C: fin half-chord (m). Assumed (docs/model.md, "Parameters"). m_a = pi rho L C^2 = 0.118 kg.
    half_chord: float = 0.025
    # k_5: peduncle spring (N m/rad). Assumed (docs/model.md, "Parameters").
    stiffness: float = 0.05
    # b_5: peduncle damper (N m s/rad). Assumed (docs/model.md, "Parameters").
    damping: float = 1e-4
    # Hinge range of the passive fin (deg). Assumed: mechanical stop.
    range_deg: float = 60.0
    # Scale of Lighthill's trailing-edge reactive force (-). 1 = elongated-body theory
    # (docs/model.md, "Caudal-fin force in MuJoCo").
    reactive_scale: float = 1.0
    # Scale of the quasi-steady lift F_J, Eq. (3) (-). 1 = the paper's 2 pi lift slope.
    lift_scale: float = 1.0

    def __post_init__(self) -> None:
        check_range("fin.span", self.span, 0.0, 0.5, lo_open=True, unit="m")
        check_range("fin.half_chord", self.half_chord, 0.0, 0.25, lo_open=True, unit="m")
        # <= 0.5 N m/rad (10x the default): the light fin on a stiffer spring, with strong fin
        # forces, outruns the step (9-10 N m/rad diverged within 0.03 s; 2 with 5x the reactive
        # force under Euler diverged; issue 8). Force scales: 0-2x the model's, likewise.
        check_range("fin.stiffness", self.stiffness, 0.0, 0.5, unit="N m/rad")
        check_range("fin.damping", self.damping, 0.0, 1.0, unit="N m s/rad")
        check_range("fin.range_deg", self.range_deg, 0.0, 90.0, lo_open=True, unit="deg")
        check_range("fin.reactive_scale", self.reactive_scale, 0.0, 2.0)
        check_range("fin.lift_scale", self.lift_scale, 0.0, 2.0)

    @property
    def added_mass(self) -> float:
        """m_a = pi rho L C^2 at rho = 1000 kg/m^3 (kg), Eq. (2)."""
        return math.pi * 1000.0 * self.span * self.half_chord**2


@dataclass(frozen=True)
class Servo:
    """Tail joints 2-4 and their drives (docs/model.md, "Tail drive"; docs/decisions.md, "Servo drive")."""

    # "servo": position servos on sine references (D2, recommended);
    # "torque": the paper's raw torques T = A sin(2 pi f t +- Delta) on sprung joints.
    drive: str = "servo"
    # K_p: servo stiffness (N m/rad). Assumed (docs/model.md, "Parameters"; 9-g servo class).
    kp: float = 2.0
    # K_d: servo damping (N m s/rad). Assumed (docs/model.md, "Parameters").
    kd: float = 0.02
    # Peak servo torque (N m). Assumed: 9-g servo class stall torque ~0.15 N m.
    torque_limit: float = 0.15
    # k_j: joint springs, used by the torque drive only (N m/rad). Assumed (docs/model.md, "Parameters").
    spring_stiffness: float = 0.1
    # b_j: joint damping, both drives (N m s/rad). Assumed (docs/model.md, "Parameters").
    joint_damping: float = 1e-3
    # Rotor armature of each tail joint (kg m^2). Assumed: numerical, keeps Euler stable
    # (docs/decisions.md, "Fin force models tried").
    armature: float = 1e-5
    # Joint range of the driven tail joints (deg). Assumed: servo travel.
    range_deg: float = 60.0

    def __post_init__(self) -> None:
        _check_choice("servo.drive", self.drive, DRIVES)
        check_range("servo.kp", self.kp, 0.0, 100.0, lo_open=True, unit="N m/rad")
        check_range("servo.kd", self.kd, 0.0, 10.0, unit="N m s/rad")
        check_range("servo.torque_limit", self.torque_limit, 0.0, 10.0, lo_open=True, unit="N m")
        check_range("servo.spring_stiffness", self.spring_stiffness, 0.0, 10.0, unit="N m/rad")
        check_range("servo.joint_damping", self.joint_damping, 0.0, 1.0, unit="N m s/rad")
        check_range("servo.armature", self.armature, 0.0, 1.0, unit="kg m^2")
        check_range("servo.range_deg", self.range_deg, 0.0, 90.0, lo_open=True, unit="deg")


@dataclass(frozen=True)
class Ballast:
    """The two sliding ballast masses in the head (docs/model.md, "Ballast mechanism")."""

    # Delta l_x stroke: +-stroke_x along body x (m). Assumed (docs/model.md, "Parameters").
    stroke_x: float = 0.015
    # Delta l_y stroke: +-stroke_y along body y (m). Assumed (docs/model.md, "Parameters").
    stroke_y: float = 0.012
    # Position-actuator stiffness of each slide (N/m). Assumed: gravity sag < 0.6 mm at 20 deg.
    kp: float = 50.0
    # Position-actuator damping of each slide (N s/m). Assumed: critically damped with kp, 0.008 kg.
    kv: float = 1.26

    def __post_init__(self) -> None:
        check_range("ballast.stroke_x", self.stroke_x, 0.0, 0.02, lo_open=True, unit="m")
        check_range("ballast.stroke_y", self.stroke_y, 0.0, 0.012, lo_open=True, unit="m")
        check_range("ballast.kp", self.kp, 0.0, 1e4, lo_open=True, unit="N/m")
        check_range("ballast.kv", self.kv, 0.0, 1e3, unit="N s/m")


@dataclass(frozen=True)
class Gait:
    """Tail-beat pattern (docs/model.md, "Tail drive"; docs/decisions.md, "Servo drive",
    "Free-swim schedule" and "Tail-beat frequency")."""

    # f_T: tail-beat frequency (Hz). Paper: 2.857 Hz; carp range 1.818-2.857 Hz.
    frequency: float = 2.857
    # Theta_2..Theta_4: servo reference amplitudes (deg). Calibrated with the two phases below on
    # the fish with added mass (CMA-ES on the recoil at 0.17 and 0.40 m/s, then scaled to the paper's
    # speed): 0.184 m/s from rest at St 0.30, head yaw 5.3 deg, snout 0.022 BL, surge ripple 1 %
    # (docs/decisions.md, "Forward gait").
    amplitudes_deg: tuple[float, float, float] = (7.1, 16.9, 25.2)
    # Delta: phase lag between joints 2-3 and 3-4 (rad). Calibrated, 122 deg; the old pi/4 left the
    # head yawing 15 deg per beat (Lighthill's recoil, uncancelled).
    phase_lag: float = math.radians(122.0)
    # Phase lead of joint 2 over the travelling wave (deg): joint 2 moves as sin(2 pi f t + lead),
    # joints 3-4 as sin(2 pi f t - (j-2) Delta). Calibrated, -46 deg: with Delta, the two phases of
    # joint 2 cancel both the yaw and the sway recoil of the head (0 = the paper's plain wave).
    joint2_lead_deg: float = -46.0
    # beta_turn: bias on every driven joint for CCW (+) / CW (-) turns (deg). Assumed
    # (docs/model.md, "Tail drive").
    turn_bias_deg: float = 15.0
    # A_max: raw-torque amplitude of the torque drive (N m). Assumed (docs/model.md, "Parameters").
    torque_amplitude: float = 0.05
    # Delta for the torque drive (rad). Assumed (docs/model.md, "Parameters").
    torque_phase_lag: float = math.pi / 3
    # Scale of the fitted body-wave joint angles for ``--gait wave`` (-). Calibrated: the
    # literature carp wave on this chain gives (4, 11, 11.5) deg; x1.25 swims at ~0.186 m/s with
    # added mass (head yaw 8.7 deg: the fitted wave does not cancel the recoil as the default gait does).
    wave_amplitude_scale: float = 1.25
    # Ramp-in time of the tail beat from rest (s). Assumed: avoids an impulsive start.
    ramp_time: float = 0.5
    # Tail-beat frequencies the closed loop's speed command may use (Hz): it sets the frequency at the
    # calibrated amplitudes inside this range, the amplitude below it (docs/decisions.md, "Speed by
    # frequency"). 1.8 Hz is the carp's lowest routine beat; 8 Hz is chosen above the 6.0 Hz that P1/P2's
    # 0.41 m/s needs straight, to leave room for turns (the servos track 8 Hz: tests/test_taildrive.py).
    frequency_range_Hz: tuple[float, float] = (2.4, 8.0)
    # Largest joint reference the closed loop's drive may command, amplitude plus |bias| (deg). Chosen:
    # the body-angle range of the joint targets; a turn takes amplitude, and the frequency
    # rises to keep the thrust.
    joint_limit_deg: float = 34.0

    def __post_init__(self) -> None:
        check_range("gait.frequency", self.frequency, 0.0, 10.0, lo_open=True, unit="Hz")
        _check_tuple("gait.amplitudes_deg", self.amplitudes_deg, 3, 0.0, 45.0, unit="deg")
        check_range("gait.phase_lag", self.phase_lag, -math.pi, math.pi, unit="rad")
        check_range("gait.joint2_lead_deg", self.joint2_lead_deg, -180.0, 180.0, unit="deg")
        check_range("gait.turn_bias_deg", self.turn_bias_deg, 0.0, 45.0, unit="deg")
        check_range("gait.torque_amplitude", self.torque_amplitude, 0.0, 0.5, unit="N m")
        check_range("gait.torque_phase_lag", self.torque_phase_lag, -math.pi, math.pi, unit="rad")
        check_range("gait.ramp_time", self.ramp_time, 0.0, 10.0, unit="s")
        check_range("gait.wave_amplitude_scale", self.wave_amplitude_scale, 0.0, 3.0, unit="")
        _check_tuple("gait.frequency_range_Hz", self.frequency_range_Hz, 2, 0.0, 20.0, unit="Hz")
        lo, hi = self.frequency_range_Hz
        if not 0.0 < lo < hi:
            raise ValueError(f"gait.frequency_range_Hz must be (f_min, f_max) with 0 < f_min < f_max, "
                             f"got {tuple(self.frequency_range_Hz)!r} Hz")
        check_range("gait.joint_limit_deg", self.joint_limit_deg, 0.0, 90.0, lo_open=True, unit="deg")


@dataclass(frozen=True)
class FishParams:
    """Everything that defines one simulated fish."""

    geometry: Geometry = field(default_factory=Geometry)
    masses: Masses = field(default_factory=Masses)
    fluid: Fluid = field(default_factory=Fluid)
    fin: Fin = field(default_factory=Fin)
    servo: Servo = field(default_factory=Servo)
    ballast: Ballast = field(default_factory=Ballast)
    gait: Gait = field(default_factory=Gait)
    # Simulation time step (s). Measured (docs/decisions.md, "Time step and integrator"): at 1 ms the
    # open-loop speed and P2's closed-loop RMSE are within 2 % of 0.25 ms (+0.05 %, +1.4 %); on P2,
    # 2 ms is at the edge (+2.0 %) and 2.5 ms is off (+3.0 %), though the open-loop swim stays within
    # 0.4 % up to 5 ms. MAX_TIMESTEP holds the stability limits.
    timestep: float = 0.001
    # MuJoCo integrator: "implicitfast" (default), "implicit", "Euler" or "RK4".
    integrator: str = "implicitfast"

    def __post_init__(self) -> None:
        for name, cls in (
            ("geometry", Geometry),
            ("masses", Masses),
            ("fluid", Fluid),
            ("fin", Fin),
            ("servo", Servo),
            ("ballast", Ballast),
            ("gait", Gait),
        ):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        _check_choice("integrator", self.integrator, ("implicitfast", "Euler", "RK4", "implicit"))
        max_dt = MAX_TIMESTEP[self.integrator]
        check_range(f"timestep (with integrator {self.integrator})", self.timestep, 0.0, max_dt, lo_open=True, unit="s")
        self._check_actuator_stability()

    def _check_actuator_stability(self) -> None:
        """Actuator gains a step of ``timestep`` can integrate (measured limits,
        docs/decisions.md, "Fin force models tried").

        Position gains are explicit in every MuJoCo integrator: kp dt^2 must stay below the
        actuated inertia (omega dt <= 1). Euler and RK4 also treat velocity gains
        explicitly: kv dt below the inertia. The smallest tail inertia is the fin and
        link 4 about joint 4, ~6e-6 kg m^2, plus the joint armature.
        """
        dt, integ = self.timestep, self.integrator
        inertia = self.servo.armature + 6e-6  # kg m^2
        m_min = max(min(self.masses.ballast_mass_x, self.masses.ballast_mass_y), 1e-6)
        where = f"(with timestep {dt:g} s, integrator {integ})"
        check_range(f"servo.kp {where}", self.servo.kp, 0.0, inertia / dt**2, lo_open=True, unit="N m/rad")
        check_range(f"ballast.kp {where}", self.ballast.kp, 0.0, m_min / dt**2, lo_open=True, unit="N/m")
        if integ in ("Euler", "RK4"):
            check_range(f"servo.kd {where}", self.servo.kd, 0.0, 1.5 * inertia / dt, unit="N m s/rad")
            check_range(f"ballast.kv {where}", self.ballast.kv, 0.0, 0.5 * m_min / dt, unit="N s/m")
        if integ == "RK4":  # Euler integrates joint damping implicitly; RK4 does not
            check_range(f"servo.joint_damping {where}", self.servo.joint_damping, 0.0, 1.5 * inertia / dt,
                        unit="N m s/rad")
            check_range(f"fin.damping {where}", self.fin.damping, 0.0, 1.5 * 6e-6 / dt, unit="N m s/rad")

    def replace(self, **sections: Any) -> "FishParams":
        """Return a copy with whole sections or ``section__field`` entries replaced.

        Example: ``p.replace(gait__frequency=2.0, fluid__inflow="fixed")``.
        """
        top: dict[str, Any] = {}
        nested: dict[str, dict[str, Any]] = {}
        for key, value in sections.items():
            if "__" in key:
                sec, fld = key.split("__", 1)
                if sec not in {f.name for f in dataclasses.fields(self)}:
                    raise ValueError(f"unknown parameter section {sec!r}")
                nested.setdefault(sec, {})[fld] = value
            else:
                top[key] = value
        for sec, kw in nested.items():
            base = top.get(sec, getattr(self, sec))
            known = {f.name for f in dataclasses.fields(base)}
            for k in kw:
                if k not in known:
                    raise ValueError(f"unknown parameter {sec}.{k}; known: {', '.join(sorted(known))}")
            top[sec] = dataclasses.replace(base, **kw)
        return dataclasses.replace(self, **top)


DEFAULT = FishParams()
