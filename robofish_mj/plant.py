"""The fish in MuJoCo: model, data, hydrodynamics, named read-outs, one reset, one step, one check.

Everything that steps the carp stands on this module: the open-loop swims, one or a
batch (``robofish_mj.openloop``, whose rollout states and sensors are read back with
:class:`FishState`), the closed loop (``robofish_mj.closedloop``) and the dm-control
``Physics`` (``robofish_mj.tasks``), which
resets with :func:`place`, steps with :func:`advance` and checks with
:func:`check_finite`.

Frames (docs/model.md, "Frames and states"): earth NED (x north, y east, z down),
body x forward, y starboard, z down; Euler angles zyx (roll, pitch, yaw), rad.
MuJoCo's own world is z up, y port: ``robofish_mj.model.NED_FLIP`` maps one to
the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import hydro
from . import model as fishmodel
from .model import NED_FLIP, euler_zyx
from .params import DEFAULT, FishParams

__all__ = [
    "Plant",
    "FishState",
    "SensorReadout",
    "SENSORS",
    "Readout",
    "place",
    "advance",
    "step_times",
    "DivergenceError",
    "check_finite",
    "check_advanced",
    "warning_names",
    "describe_warnings",
    "MAX_QVEL",
    "CHECK_EVERY",
]

_FLIP = np.diag(NED_FLIP).copy()  # NED_FLIP is diagonal with entries +-1: x * _FLIP == NED_FLIP @ x exactly
_FLIP2 = np.outer(_FLIP, _FLIP)
CHECK_EVERY = 1000  # physics steps between two full divergence checks of a long run


class DivergenceError(RuntimeError):
    """The simulation blew up (NaN, huge state or a MuJoCo warning)."""


# MuJoCo warnings (mjtWarning) and what they mean here. BADQPOS / BADQVEL / BADQACC:
# MuJoCo found a NaN, inf or |value| > 1e10 and reset the state (mj_resetData).
WARNING_CAUSES = {
    "mjWARN_INERTIA": "a body's inertia is not positive definite",
    "mjWARN_CONTACTFULL": "the contact buffer is full",
    "mjWARN_CNSTRFULL": "the constraint buffer is full",
    "mjWARN_BADQPOS": "NaN, inf or huge value in qpos (MuJoCo reset the state)",
    "mjWARN_BADQVEL": "NaN, inf or huge value in qvel (MuJoCo reset the state)",
    "mjWARN_BADQACC": "NaN, inf or huge value in qacc, e.g. from NaN forces (MuJoCo reset the state)",
    "mjWARN_BADCTRL": "NaN, inf or huge control (MuJoCo zeroed ctrl)",
}
MAX_QVEL = 1e3  # m/s, rad/s: |qvel| above this is a blow-up (the fish swims at ~0.2 m/s)


def warning_names(data, before=None) -> list[str]:
    """Names of the MuJoCo warnings raised in ``data`` (since the counts ``before``, (mjNWARNING,), if given)."""
    import mujoco

    n = np.asarray(data.warning.number)
    base = np.zeros_like(n) if before is None else np.asarray(before)
    return [mujoco.mjtWarning(i).name for i in np.flatnonzero(n > base)]


def describe_warnings(data, names) -> str:
    """One phrase per warning: name, cause and the index MuJoCo logged (e.g. the DOF)."""
    import mujoco

    out = []
    for name in names:
        info = data.warning[int(getattr(mujoco.mjtWarning, name))].lastinfo
        where = f" at index {int(info)}" if name in ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL") else ""
        out.append(f"MuJoCo warning {name}{where}: {WARNING_CAUSES.get(name, 'see the MuJoCo docs')}")
    return "; ".join(out)


def check_finite(data, time_s: float, *, before=None) -> None:
    """Raise DivergenceError if the state is not finite or huge, or MuJoCo warned.

    Args:
        data: the MjData.
        time_s: simulated time (s) to report: the step's time, since MuJoCo's
            reset after a bad state sets ``data.time`` back to 0.
        before: warning counts (mjNWARNING,) to compare with; None = any warning counts.

    Raises:
        DivergenceError: "simulation diverged at t = T s: CAUSE".
    """
    names = warning_names(data, before)
    if names:
        raise DivergenceError(f"simulation diverged at t = {time_s:.3f} s: {describe_warnings(data, names)}")
    if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
        raise DivergenceError(f"simulation diverged at t = {time_s:.3f} s: state is NaN/inf")
    vmax = float(np.max(np.abs(data.qvel))) if data.qvel.size else 0.0
    if vmax > MAX_QVEL:
        raise DivergenceError(f"simulation diverged at t = {time_s:.3f} s: |qvel| = {vmax:.3g} > {MAX_QVEL:g}")


def check_advanced(data, t_expected: float, dt: float) -> None:
    """Raise DivergenceError if the steps did not bring ``data.time`` to t_expected (s).

    MuJoCo resets a state that went bad (NaN, huge values) and carries on from
    t = 0; the caller's expected time is then the one to report.
    """
    if data.time < t_expected - 0.5 * dt:
        check_finite(data, t_expected)
        raise DivergenceError(f"simulation diverged at t = {t_expected:.3f} s: MuJoCo reset the state")


def advance(model, data, nstep: int = 1, *, split: bool = False) -> None:
    """``nstep`` physics steps of ``data``: the library's one call into MuJoCo's stepper.

    Args:
        nstep: steps to take (>= 1; 0 with ``split``: ``mj_step1`` of the present state only).
        split: dm_control's ``legacy_step`` order: ``mj_step1`` of the present state has
            run already (at the end of the previous call or a forward pass), so each step is
            ``mj_step2`` then ``mj_step1`` of the new state. The same arithmetic as
            ``mj_step`` per step (mj_step = mj_step1 + mj_step2), so ``nstep`` of them run as
            ``mj_step2``, ``mj_step(nstep - 1)``, ``mj_step1``.
    """
    import mujoco

    if not split:
        mujoco.mj_step(model, data, nstep)
        return
    if nstep > 0:
        mujoco.mj_step2(model, data)
    if nstep > 1:
        mujoco.mj_step(model, data, nstep - 1)
    mujoco.mj_step1(model, data)


def step_times(t_abs0: float, dt: float, nstep: int) -> np.ndarray:
    """d.time after 0..nstep steps from t_abs0 (s), (nstep + 1,): MuJoCo adds dt once per step, in this order."""
    return np.add.accumulate(np.concatenate(([float(t_abs0)], np.full(int(nstep), float(dt)))))


class Readout:
    """The common read-outs of one state, computed at once (:meth:`FishState.read`).

    Attributes: position (3,) NED m (centre of buoyancy); rotation (3, 3) body-to-earth NED;
    euler (3,) rad; velocity (6,) body NED [u, v, w, p, q, r]; joint_angles (4,) rad;
    ballast (2,) m; fin_thrust (N).
    """

    __slots__ = ("position", "rotation", "euler", "velocity", "joint_angles", "ballast", "fin_thrust")

    @classmethod
    def from_flat(cls, flat: np.ndarray, fin_thrust: float) -> "Readout":
        """Views of one (27,) array: position (3), rotation (9, row-major), euler (3), velocity (6),
        joint angles (4), ballast (2), the layout of ``robofish_mj.native.block.read_state``."""
        r = cls()
        r.position, r.rotation, r.euler = flat[0:3], flat[3:12].reshape(3, 3), flat[12:15]
        r.velocity, r.joint_angles, r.ballast = flat[15:21], flat[21:25], flat[25:27]
        r.fin_thrust = float(fin_thrust)
        return r


SENSORS = ("cb_pos", "head_quat", "head_vel", "head_gyro", "tail_tip")  # robofish.xml's sensors, read in NED


@dataclass(frozen=True)
class SensorReadout:
    """Sensor rows in NED (:meth:`FishState.from_sensors`): position (n, 3) m of the centre of buoyancy,
    euler (n, 3) rad (roll, pitch, yaw; yaw wrapped), velocity (n, 6) [u, v, w, p, q, r] in the body
    frame (m/s, rad/s) and tail_tip (n, 3) m, the fin's trailing edge."""

    position: np.ndarray
    euler: np.ndarray
    velocity: np.ndarray
    tail_tip: np.ndarray


class FishState:
    """Named read-outs of a robofish MjData in NED (no state of its own besides scratch).

    Args:
        model: the compiled robofish MjModel the data belong to.
    """

    def __init__(self, model):
        import mujoco

        self.model = model
        self.ids = ids = fishmodel.ids(model)
        self._cb, self._head, self._te = int(ids.cb_site), int(ids.head), int(ids.fin_te)
        self._chain = np.array(ids.chain_qpos, dtype=np.intp)
        self._ballast = np.array(ids.ballast_qpos, dtype=np.intp)
        self._vel = np.zeros(6)
        self._objvel = mujoco.mj_objectVelocity
        self._site = mujoco.mjtObj.mjOBJ_SITE
        have = {model.sensor(i).name: model.sensor(i) for i in range(model.nsensor)}
        missing = [name for name in SENSORS if name not in have]
        if missing:
            raise ValueError(f"not a robofish model: it lacks the sensor(s) {', '.join(map(repr, missing))} "
                             f"(robofish.xml has {', '.join(SENSORS)})")
        self._sensor_columns = {name: slice(int(have[name].adr[0]), int(have[name].adr[0] + have[name].dim[0]))
                                for name in SENSORS}

    def from_sensors(self, sensordata: np.ndarray) -> SensorReadout:
        """The model's sensors read out in NED, from rows of ``MjData.sensordata`` (n, nsensordata).

        The sensors (robofish.xml) are MuJoCo's own read-outs of what the methods below compute from
        the kinematics: ``cb_pos`` (= :meth:`position_ned`), ``head_quat`` (:meth:`euler_ned`, through
        the rotation matrix MuJoCo makes of it), ``head_vel`` and ``head_gyro`` (:meth:`velocity_body`)
        and ``tail_tip`` (:meth:`tail_tip_ned`). ``mujoco.rollout`` returns them for every step.
        """
        sd = np.atleast_2d(np.asarray(sensordata, dtype=float))
        col = self._sensor_columns
        q = sd[:, col["head_quat"]]
        # mju_quat2Mat's entries, in its order of operations, of the rows the zyx angles need (equal to
        # MuJoCo's xmat to an ulp: its build may fuse the multiply-adds on some CPUs)
        q00, q11, q22, q33 = q[:, 0] * q[:, 0], q[:, 1] * q[:, 1], q[:, 2] * q[:, 2], q[:, 3] * q[:, 3]
        r00 = q00 + q11 - q22 - q33
        r10 = 2 * (q[:, 1] * q[:, 2] + q[:, 0] * q[:, 3])
        r20 = 2 * (q[:, 1] * q[:, 3] - q[:, 0] * q[:, 2])
        r21 = 2 * (q[:, 2] * q[:, 3] + q[:, 0] * q[:, 1])
        r22 = q00 - q11 - q22 + q33
        # NED: R_ned = F R F, F = diag(1, -1, -1), so R_ned[1,0] = -R[1,0], R_ned[2,0] = -R[2,0]; then Eq. 12
        euler = np.column_stack([np.arctan2(r21, r22), -np.arcsin(np.clip(-r20, -1.0, 1.0)), np.arctan2(-r10, r00)])
        lin, ang = sd[:, col["head_vel"]], sd[:, col["head_gyro"]]
        velocity = np.column_stack([lin[:, 0], -lin[:, 1], -lin[:, 2], ang[:, 0], -ang[:, 1], -ang[:, 2]])
        return SensorReadout(sd[:, col["cb_pos"]] * _FLIP, euler, velocity, sd[:, col["tail_tip"]] * _FLIP)

    def position_ned(self, data) -> np.ndarray:
        """Centre of buoyancy (straight pose) in NED (m), (3,)."""
        return data.site_xpos[self._cb] * _FLIP

    def rotation_ned(self, data) -> np.ndarray:
        """Body-to-earth rotation in NED axes, (3, 3)."""
        return data.xmat[self._head].reshape(3, 3) * _FLIP2

    def euler_ned(self, data) -> tuple[float, float, float]:
        """roll, pitch, yaw (rad), zyx, NED."""
        return euler_zyx(self.rotation_ned(data))

    def velocity_body(self, data) -> np.ndarray:
        """[u, v, w, p, q, r] in the NED body frame at the centre of buoyancy (m/s, rad/s), (6,)."""
        vel = self._vel
        self._objvel(self.model, data, self._site, self._cb, vel, 1)
        return np.array([vel[3], -vel[4], -vel[5], vel[0], -vel[1], -vel[2]])

    def joint_angles(self, data) -> np.ndarray:
        """theta_2..theta_5 (rad), > 0 = toward starboard, (4,)."""
        return data.qpos[self._chain]

    def tail_tip_ned(self, data) -> np.ndarray:
        """Trailing-edge position in NED (m), (3,)."""
        return data.site_xpos[self._te] * _FLIP

    def ballast(self, data) -> np.ndarray:
        """Ballast displacements [dl_x (forward), dl_y (starboard)] (m), (2,)."""
        return data.qpos[self._ballast]

    def read(self, data, fin_thrust: float = 0.0) -> Readout:
        """All the common read-outs of the present state at once; ``fin_thrust`` (N) is passed through."""
        r = Readout()
        r.position = self.position_ned(data)
        r.rotation = self.rotation_ned(data)
        r.euler = np.array(euler_zyx(r.rotation))
        r.velocity = self.velocity_body(data)
        r.joint_angles = self.joint_angles(data)
        r.ballast = self.ballast(data)
        r.fin_thrust = float(fin_thrust)
        return r


def place(model, data, ids, position_ned=(0.0, 0.0, 0.0), yaw: float = 0.0, pitch: float = 0.0,
          speed: float = 0.0) -> None:
    """Reset ``data`` to the rest keyframe and put the fish at a pose: the one reset.

    Args:
        model, data: the MjModel and MjData.
        ids: ``robofish_mj.model.ids(model)``.
        position_ned: where the centre of buoyancy goes, NED (m), (3,).
        yaw, pitch: heading psi and pitch theta (rad), NED zyx; roll 0.
        speed: surge speed (m/s) along the body x axis; every other velocity 0.

    Controls are the keyframe's (0); kinematics are computed, no forward pass is run.
    """
    import mujoco

    mujoco.mj_resetDataKeyframe(model, data, 0)
    # NED -> MuJoCo (z up, y port): R_mj = F R_ned F with F = diag(1, -1, -1), so both angles flip sign.
    qz = np.array([math.cos(-yaw / 2), 0.0, 0.0, math.sin(-yaw / 2)])
    qy = np.array([math.cos(-pitch / 2), 0.0, math.sin(-pitch / 2), 0.0])
    a = ids.root_qpos
    mujoco.mju_mulQuat(data.qpos[a + 3:a + 7], qz, qy)
    mujoco.mj_kinematics(model, data)
    data.qpos[a:a + 3] += NED_FLIP @ np.asarray(position_ned, dtype=float) - data.site_xpos[ids.cb_site]
    mujoco.mj_kinematics(model, data)
    v = ids.root_dof
    data.qvel[v:v + 3] = data.xmat[ids.head].reshape(3, 3) @ np.array([speed, 0.0, 0.0])


class Plant:
    """One robofish in MuJoCo: model, data, hydrodynamics, read-outs, reset, step and check.

    Use as a context manager: inside the block the hydrodynamics (buoyancy, fin and
    added-mass forces, ``robofish_mj.hydro.installed``) act on the model.

    Args:
        params: the fish (default DEFAULT).
        model: a compiled model of ``params`` to use instead of building one.
        native: the hydrodynamics path (``hydro.installed``'s option): True = compiled where numba imports.

    Attributes:
        model, data: the MjModel and MjData.
        state: the :class:`FishState` read-outs; ``ids`` its name -> id lookups.
        dt: the physics time step (s).
        hydro: the installed :class:`robofish_mj.hydro.Hydro` inside the block, else None.
    """

    def __init__(self, params: FishParams | None = None, *, model=None, native: bool = True) -> None:
        import mujoco

        self.params = params or DEFAULT
        self.model = model if model is not None else fishmodel.load(self.params)
        self.data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, self.data, 0)
        self.state = FishState(self.model)
        self.ids = self.state.ids
        self.dt = float(self.model.opt.timestep)
        self.native = native
        self.hydro = None
        self._ctx = None
        self._steps = 0  # steps since the last full check

    def __enter__(self) -> "Plant":
        self._ctx = hydro.installed(self.model, self.params, native=self.native)
        self.hydro = self._ctx.__enter__()
        self.hydro.reset_limiter_count()
        return self

    def __exit__(self, *exc) -> None:
        ctx, self._ctx = self._ctx, None
        self.hydro = None
        ctx.__exit__(*exc)

    def place(self, position_ned=(0.0, 0.0, 0.0), yaw: float = 0.0, pitch: float = 0.0, *,
              speed: float = 0.0) -> None:
        """:func:`place` on this plant's data."""
        place(self.model, self.data, self.ids, position_ned, yaw, pitch, speed)
        self._steps = 0

    def forward(self) -> None:
        """``mj_forward``: derived quantities (poses, forces) of the present state."""
        import mujoco

        mujoco.mj_forward(self.model, self.data)

    def step(self, nstep: int = 1) -> None:
        """``nstep`` physics steps with the controls in ``data.ctrl`` (inside the block).

        Raises:
            DivergenceError: MuJoCo reset a bad state in these steps (the time of the last
                one is reported), or at a full check (every CHECK_EVERY steps) the state is
                not finite, huge or MuJoCo warned.
            RuntimeError: the Python hydrodynamics callback failed.
        """
        d, h = self.data, self.hydro
        t_end = d.time + nstep * self.dt
        advance(self.model, d, nstep)
        if h is not None and h.error is not None:
            h.check()
        check_advanced(d, t_end, self.dt)
        self.took(nstep)

    @property
    def steps_to_check(self) -> int:
        """Steps that may still be taken before the next full check is due (>= 1)."""
        return max(1, CHECK_EVERY - self._steps)

    def took(self, nstep: int) -> None:
        """Count ``nstep`` steps taken on this plant's data (by :meth:`step`, or by compiled code that
        steps it directly) and run the full check when CHECK_EVERY steps have passed since the last."""
        self._steps += nstep
        if self._steps >= CHECK_EVERY:
            self.check()

    def check(self) -> None:
        """The full divergence check of the present state (and the callback's swallowed error)."""
        if self.hydro is not None:
            self.hydro.check()
        check_finite(self.data, self.data.time)
        self._steps = 0
