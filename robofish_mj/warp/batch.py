"""Many open-loop swims at once on MuJoCo Warp: the GPU twin of :func:`robofish_mj.openloop.simulate_batch`.

Every fish is one world of one batched ``mujoco_warp`` model, stepped together
on ``cuda`` when Warp finds a GPU, else on Warp's ``cpu`` device. Inputs,
validation and outputs are those of ``batch.simulate`` (the reference):
``params``/``gaits``/``amplitude_scales`` broadcast to the batch, the controls
are ``batch.open_loop_controls`` (held over each step, evaluated at its end) and
each fish comes back as a :class:`robofish_mj.openloop.FishRun` with the same
Trajectory, power and summary. Hydrodynamics: :class:`robofish_mj.warp.hydro_kernel.WarpHydro`,
installed as the model's passive callback.

Per-world parameters. Fish with different params compile to different MjModels;
their MuJoCo Warp fields must differ only in arrays MuJoCo Warp batches per world
(its ``array("*", ...)`` fields: masses, inertias, positions, sizes, gains, opt
arrays). Others (e.g. ``geom_fluid``, the ellipsoid fluid coefficients, which
change with the hull's shape) cannot vary within one model: :func:`simulate`
runs such fish as consecutive batches (:func:`partition`). Fluid, fin and added-mass
parameters of the callback are per world always. All fish share the time step and integrator.

Sampling. After ``mujoco_warp.step`` the Data holds what C MuJoCo's does after
``mj_step``: poses and velocities of the step's forward pass, qpos/qvel of the
state after it; a record kernel copies the read-outs of ``plant.FishState`` every
``record_every`` steps, so the trajectories follow the same one-step lag
convention as ``batch`` and ``swim``. On CUDA the ``record_every`` steps between
samples are captured once as a CUDA graph and replayed.

Precision: MuJoCo Warp integrates in float32 (C MuJoCo in float64); the tests
state how closely the two agree. The closed loop is not ported: open loop only.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import warp as wp
import mujoco_warp as mjw
from mujoco_warp._src import types as mjw_types
from mujoco_warp._src import warp_util

from .. import openloop
from .. import model as fishmodel
from ..model import NED_FLIP
from ..plant import MAX_QVEL, DivergenceError
from ..trajectory import Trajectory
from .hydro_kernel import WarpHydro

__all__ = ["simulate", "put_fish", "partition", "default_device", "FishBatch"]

NREC = 32  # floats recorded per world and sample (layout in _record)
# Fields MuJoCo Warp does not batch but only reads for sleeping (off in robofish models).
_UNUSED_UNBATCHED = {"dof_length"}
# Mesh data: read only for collisions and rendering; ignored where no mesh geom collides
# (the carp skin, robofish_mj.skin, is visual: contype = conaffinity = 0).
_VISUAL_PREFIXES = ("mesh_", "oct_")
_CHUNK_STEPS = 2000  # controls uploaded to the device at most this many steps at a time
_CHUNK_BYTES = 64 << 20  # and the device's sample buffer kept below this


def default_device() -> str:
    """``"cuda"`` if Warp finds a GPU, else ``"cpu"``."""
    wp.init()
    return "cuda" if wp.is_cuda_available() else "cpu"


def _batched(spec) -> bool:
    return warp_util.is_array_spec(spec) and getattr(spec, "shape", ())[:1] == ("*",)


def _ignored(name: str, visual_meshes: bool) -> bool:
    return name in _UNUSED_UNBATCHED or (visual_meshes and name.startswith(_VISUAL_PREFIXES))


def _visual_meshes(mjmodel) -> bool:
    """True if no mesh geom of the model can collide (its meshes are for looks only)."""
    import mujoco

    mesh = mjmodel.geom_type == mujoco.mjtGeom.mjGEOM_MESH
    return not np.any((mjmodel.geom_contype[mesh] | mjmodel.geom_conaffinity[mesh]) != 0)


def _per_world_fields(obj, others, world_of, fields, prefix: str, visual_meshes: bool) -> None:
    """Set the arrays of ``obj`` (a mjw Model or Option) that differ across ``others`` to one row per world."""
    for f in fields:
        ref = getattr(obj, f.name)
        if f.name == "opt" or dataclasses.is_dataclass(ref) or not isinstance(ref, wp.array):
            continue
        vals = [getattr(o, f.name).numpy() for o in others]
        if all(v.shape == vals[0].shape and np.array_equal(v, vals[0]) for v in vals[1:]):
            continue
        if not _batched(f.type):
            if _ignored(f.name, visual_meshes):
                continue
            raise ValueError(
                f"these fish differ in MuJoCo Warp's {prefix}{f.name}, which it cannot vary per world; "
                "simulate fish that differ in it in separate calls (e.g. hull shapes: geom_fluid)"
            )
        rows = np.stack([vals[k][0] for k in world_of])
        setattr(obj, f.name, wp.array(rows, dtype=ref.dtype, device=ref.device))


def _compile(params, device) -> dict:
    """{params: (MjModel, mujoco_warp.Model)} for the distinct params of a list."""
    out = {}
    with wp.ScopedDevice(device):
        for p in params:
            if p not in out:
                m = fishmodel.load(p)
                out[p] = (m, mjw.put_model(m))
    return out


def _unbatched_key(mjmodel, wm) -> bytes:
    """The fields of a MuJoCo Warp model that cannot vary per world, as bytes (equal bytes = one batch)."""
    parts = [repr((wm.opt.integrator, wm.opt.timestep.numpy().tolist())).encode()]
    visual = _visual_meshes(mjmodel)
    for obj, fields in ((wm, dataclasses.fields(mjw_types.Model)), (wm.opt, dataclasses.fields(type(wm.opt)))):
        for f in fields:
            a = getattr(obj, f.name)
            if isinstance(a, wp.array) and not _batched(f.type) and not _ignored(f.name, visual):
                parts += [f.name.encode(), a.numpy().tobytes()]
    return b"".join(parts)


def partition(params, *, device=None, compiled=None) -> list[list[int]]:
    """Indices of ``params`` grouped into batches that can share one MuJoCo Warp model (input order kept).

    Fish that differ only in per-world fields (masses, gains, fin and fluid parameters, ...)
    share a group; e.g. other hull shapes (MuJoCo Warp's unbatched ``geom_fluid``) or another
    ``fluid.hull_forces`` start a new one.
    """
    compiled = compiled or _compile(params, device or default_device())
    groups: dict = {}
    for i, p in enumerate(params):
        groups.setdefault((p.fluid.hull_forces, _unbatched_key(*compiled[p])), []).append(i)
    return list(groups.values())


def put_fish(params, *, device=None, compiled=None):
    """One batched MuJoCo Warp model for a list of fish (one world each) with the hydrodynamics installed.

    Args:
        params: FishParams per world, length nworld (equal params share one compiled model).
        device: Warp device (default :func:`default_device`).
        compiled: ``{params: (MjModel, mujoco_warp.Model)}`` already built (else built here).

    Returns:
        (mjmodels, world_of, wmodel, hydro): the distinct compiled MjModels, the index of
        each world's MjModel in them, the batched ``mujoco_warp.Model`` and its installed
        :class:`WarpHydro` (``wmodel.callback.passive``).

    Raises:
        ValueError: the fish differ in a field MuJoCo Warp cannot batch (see :func:`partition`),
            or in time step or integrator.
    """
    device = device or default_device()
    keys: dict = {}
    world_of = [keys.setdefault(p, len(keys)) for p in params]
    distinct = list(keys)
    for p in distinct:
        if (p.timestep, p.integrator) != (distinct[0].timestep, distinct[0].integrator):
            raise ValueError("all fish of a Warp batch need the same timestep and integrator")
    compiled = dict(compiled or {})
    compiled.update(_compile([p for p in distinct if p not in compiled], device))
    mjmodels = [compiled[p][0] for p in distinct]
    with wp.ScopedDevice(device):
        # a fresh model for the batch (the compiled ones stay as they are), with per-world rows where fish differ
        wm = mjw.put_model(mjmodels[0])
        wms = [compiled[p][1] for p in distinct]
        if len(wms) > 1:
            visual = all(_visual_meshes(m) for m in mjmodels)
            _per_world_fields(wm, wms, world_of, dataclasses.fields(mjw_types.Model), "", visual)
            _per_world_fields(wm.opt, [w.opt for w in wms], world_of, dataclasses.fields(type(wm.opt)), "opt.", visual)
        hyd = WarpHydro(mjmodels, distinct, world_of, device=device)
    if hyd.hull_forces == "callback":
        wm.has_fluid = False  # the callback computes the hull's fluid forces: MuJoCo Warp's fluid step (and its derivative) off
    wm.callback.passive = hyd
    return mjmodels, world_of, wm, hyd


@wp.kernel
def _set_ctrl(table: wp.array3d[float], which: wp.array[int], clock: wp.array[int], ctrl: wp.array2d[float]):
    """ctrl of every world = its row of the control table at the chunk's current step."""
    worldid, u = wp.tid()
    ctrl[worldid, u] = table[clock[0], which[worldid], u]


@wp.kernel
def _tick(clock: wp.array[int]):
    clock[0] += 1


@wp.kernel
def _record(
    site_xpos: wp.array2d[wp.vec3],
    site_xmat: wp.array2d[wp.mat33],
    xmat: wp.array2d[wp.mat33],
    cvel: wp.array2d[wp.spatial_vector],
    subtree_com: wp.array2d[wp.vec3],
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    actuator_force: wp.array2d[float],
    actuator_velocity: wp.array2d[float],
    readout: wp.array2d[float],
    site_bodyid: wp.array[int],
    body_rootid: wp.array[int],
    cb: int,
    fin_te: int,
    head: int,
    chain_qpos: wp.array[int],
    ballast_qpos: wp.array[int],
    acts: wp.array[int],
    clock: wp.array[int],
    rec: wp.array3d[float],
):
    """One sample of ``plant.FishState``'s read-outs (MuJoCo frames; NED on the host).

    Layout: [0:3] cb position, [3:12] head xmat (row-major), [12:15] angular and
    [15:18] linear velocity of the cb site in its own axes (mj_objectVelocity, local),
    [18:22] chain joint angles, [22:25] trailing-edge position, [25:27] ballast
    displacements, [27] fin thrust (N), [28] net tail-actuator power (W), [29] max |qvel|
    (inf if not finite).
    """
    worldid = wp.tid()
    k = clock[1]
    pc = site_xpos[worldid, cb]
    for i in range(3):
        rec[k, worldid, i] = pc[i]
    H = xmat[worldid, head]
    for i in range(3):
        for j in range(3):
            rec[k, worldid, 3 + 3 * i + j] = H[i, j]
    body = site_bodyid[cb]
    v = cvel[worldid, body]
    w_world = wp.spatial_top(v)
    v_world = wp.spatial_bottom(v) + wp.cross(w_world, pc - subtree_com[worldid, body_rootid[body]])
    Rt = wp.transpose(site_xmat[worldid, cb])
    w_loc = Rt * w_world
    v_loc = Rt * v_world
    for i in range(3):
        rec[k, worldid, 12 + i] = w_loc[i]
        rec[k, worldid, 15 + i] = v_loc[i]
    for i in range(4):
        rec[k, worldid, 18 + i] = qpos[worldid, chain_qpos[i]]
    pt = site_xpos[worldid, fin_te]
    for i in range(3):
        rec[k, worldid, 22 + i] = pt[i]
    for i in range(2):
        rec[k, worldid, 25 + i] = qpos[worldid, ballast_qpos[i]]
    rec[k, worldid, 27] = readout[worldid, 6]
    power = float(0.0)
    for i in range(acts.shape[0]):
        power += actuator_force[worldid, acts[i]] * actuator_velocity[worldid, acts[i]]
    rec[k, worldid, 28] = power
    vmax = float(0.0)
    for j in range(qvel.shape[1]):
        x = qvel[worldid, j]
        if not (x == x):
            vmax = wp.inf
        else:
            vmax = wp.max(vmax, wp.abs(x))
    rec[k, worldid, 29] = vmax


class FishBatch:
    """A batch of fish on MuJoCo Warp, its control table and its recorder.

    Built by :func:`simulate`; exposed for benchmarks and checks that step it themselves.

    Args:
        params: FishParams per world.
        controls: distinct control sequences (K, nstep, nu) (batch.open_loop_controls) and
            ``which`` (nworld,), the sequence of each world.
        record_every: steps between samples.
        device: Warp device.
        compiled: as for :func:`put_fish`.
    """

    def __init__(self, params, controls, which, *, record_every: int, device=None, compiled=None):
        self.device = device = device or default_device()
        self.params = list(params)
        self.nworld = len(self.params)
        self.mjmodels, self.world_of, self.wm, self.hydro = put_fish(self.params, device=device, compiled=compiled)
        m0 = self.mjmodels[0]
        self.ids = ids = fishmodel.ids(m0)
        self.every = int(record_every)
        self.controls = np.ascontiguousarray(np.transpose(controls, (1, 0, 2)), dtype=np.float32)  # (nstep, K, nu)
        self.nstep = self.controls.shape[0]
        self.nsample = self.nstep // self.every
        samples = min(_CHUNK_STEPS // self.every, _CHUNK_BYTES // (4 * NREC * self.nworld))
        self.chunk = max(1, samples) * self.every
        with wp.ScopedDevice(device):
            d0 = _rest_data(m0)
            self.wd = mjw.put_data(m0, d0, nworld=self.nworld)
            if len(self.mjmodels) > 1:
                self.wd.qpos.assign(np.stack([_rest_data(self.mjmodels[k]).qpos for k in self.world_of]))
            # the rest state every run starts from
            self._rest = {name: wp.clone(getattr(self.wd, name)) for name in ("qpos", "qvel", "act", "time", "qacc_warmstart")}
            self.which = wp.array(np.asarray(which, dtype=np.int32), dtype=int)
            self.table = wp.zeros((self.chunk, self.controls.shape[1], m0.nu), dtype=float)
            self.clock = wp.zeros(2, dtype=int)  # [step within the chunk, sample within the chunk]
            self.rec = wp.zeros((self.chunk // self.every + 1, self.nworld, NREC), dtype=float)
            self.site_bodyid = wp.array(np.asarray(m0.site_bodyid, dtype=np.int32), dtype=int)
            self.chain_qpos = wp.array(np.asarray(ids.chain_qpos, dtype=np.int32), dtype=int)
            self.ballast_qpos = wp.array(np.asarray(ids.ballast_qpos, dtype=np.int32), dtype=int)
            self.acts = wp.array(np.asarray(list(ids.servos) + list(ids.motors), dtype=np.int32), dtype=int)
        self._graph = None

    def _record_sample(self) -> None:
        m, d, ids = self.wm, self.wd, self.ids
        wp.launch(
            _record,
            dim=self.nworld,
            inputs=[d.site_xpos, d.site_xmat, d.xmat, d.cvel, d.subtree_com, d.qpos, d.qvel, d.actuator_force,
                    d.actuator_velocity, self.hydro.readout, self.site_bodyid, m.body_rootid, ids.cb_site, ids.fin_te,
                    ids.head, self.chain_qpos, self.ballast_qpos, self.acts, self.clock],
            outputs=[self.rec],
        )
        wp.launch(_tick_sample, dim=1, inputs=[self.clock])

    def _block(self) -> None:
        """``record_every`` steps with the table's controls, then one sample."""
        for _ in range(self.every):
            wp.launch(_set_ctrl, dim=(self.nworld, self.wm.nu), inputs=[self.table, self.which, self.clock],
                      outputs=[self.wd.ctrl])
            mjw.step(self.wm, self.wd)
            wp.launch(_tick, dim=1, inputs=[self.clock])
        self._record_sample()

    def run(self, progress=None) -> np.ndarray:
        """Swim the whole run from rest; returns the samples (nsample + 1, nworld, NREC) float32, sample 0 at rest."""
        out = np.zeros((self.nsample + 1, self.nworld, NREC), dtype=np.float32)
        with wp.ScopedDevice(self.device):
            for name, rest in self._rest.items():
                wp.copy(getattr(self.wd, name), rest)
            self.wd.ctrl.zero_()
            self.clock.zero_()
            self.hydro.reset_limiter_count()
            mjw.forward(self.wm, self.wd)  # the state at rest, as swim's first mj_forward
            self._record_sample()
            out[0] = self.rec.numpy()[0]
            done = 0
            while done < self.nsample * self.every:
                n = min(self.chunk, self.nsample * self.every - done)
                self.table.assign(_pad(self.controls[done:done + n], self.chunk))
                self.clock.zero_()
                for _ in range(n // self.every):
                    self._run_block()
                k0 = done // self.every
                out[1 + k0:1 + k0 + n // self.every] = self.rec.numpy()[: n // self.every]
                done += n
                if progress is not None:
                    progress(done)
        return out

    def _run_block(self) -> None:
        if not wp.get_device(self.device).is_cuda:
            self._block()
            return
        if self._graph is None:
            with wp.ScopedCapture() as cap:
                self._block()
            self._graph = cap.graph
        wp.capture_launch(self._graph)


@wp.kernel
def _tick_sample(clock: wp.array[int]):
    clock[1] += 1


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    if a.shape[0] == n:
        return a
    out = np.zeros((n,) + a.shape[1:], dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


def _rest_data(m):
    import mujoco

    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.ctrl[:] = 0.0
    return d


def _euler_zyx(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) (rad) of rotation matrices (..., 3, 3): ``model.euler_zyx`` on arrays."""
    return np.stack([np.arctan2(R[..., 2, 1], R[..., 2, 2]), -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0)),
                     np.arctan2(R[..., 1, 0], R[..., 0, 0])], axis=-1)


def _trajectory(rec: np.ndarray, t: np.ndarray, p) -> tuple[Trajectory, np.ndarray]:
    """Trajectory (NED) and power (W) of one world from its samples (n, NREC) (see ``_record``)."""
    r = rec.astype(np.float64)
    flip = np.diag(NED_FLIP)
    R = NED_FLIP @ r[:, 3:12].reshape(-1, 3, 3) @ NED_FLIP
    eul = _euler_zyx(R)
    eul[:, 2] = np.unwrap(eul[:, 2])
    w, v = r[:, 12:15], r[:, 15:18]
    vel = np.concatenate([v * flip, w * flip], axis=1)
    power = r[:, 28].copy()
    traj = Trajectory(
        t=t, position_ned=r[:, 0:3] * flip, euler_ned=eul, velocity_body=vel, joint_angles=r[:, 18:22],
        fin_thrust=r[:, 27].copy(), tail_tip_ned=r[:, 22:25] * flip, frequency=p.gait.frequency, model="mujoco",
        extra={"ballast": r[:, 25:27], "power_W": power}, **fishmodel.snout_geometry(p),
    )
    return traj, power


def _check(rec: np.ndarray, t: np.ndarray) -> None:
    """DivergenceError at the first sample whose state is not finite or whose |qvel| > plant.MAX_QVEL."""
    bad = ~np.all(np.isfinite(rec[:, :29]), axis=1) | ~np.isfinite(rec[:, 29])
    if bad.any():
        k = int(np.argmax(bad))
        raise DivergenceError(f"simulation diverged at t = {t[k]:.3f} s: state is NaN/inf")
    big = rec[:, 29] > MAX_QVEL
    if big.any():
        k = int(np.argmax(big))
        raise DivergenceError(f"simulation diverged at t = {t[k]:.3f} s: |qvel| = {rec[k, 29]:.3g} > {MAX_QVEL:g}")


def simulate(
    params=None,
    *,
    gaits="forward",
    amplitude_scales=1.0,
    duration: float = 20.0,
    record_every: int = 1,
    errors: str = "raise",
    device: str | None = None,
    progress=None,
) -> list:
    """Swim a batch of fish open loop from rest on MuJoCo Warp (one world per fish).

    Arguments as :func:`robofish_mj.openloop.simulate_batch` (``nthread``/``native`` have no
    meaning here), plus the two below. Fish that cannot share one MuJoCo Warp model
    (:func:`partition`) run as consecutive batches.

    Args:
        device: Warp device, "cuda", "cuda:N" or "cpu" (default: cuda if present, else cpu).
        progress: called with the number of steps done now and then.

    Returns:
        nbatch :class:`robofish_mj.openloop.FishRun`, in input order; trajectories have
        ``model="mujoco-warp"`` and ``wall_time_s`` = the batch's stepping time / nbatch.

    Raises:
        ValueError: bad sizes, gaits or ranges.
        DivergenceError: a fish blew up (errors="raise").
    """
    plist, glist, alist, duration = openloop.batch_inputs(params, gaits, amplitude_scales, duration, record_every, errors)
    device = device or default_device()
    compiled = _compile(plist, device)
    nstep = int(round(duration / plist[0].timestep))
    seq: dict = {}
    which = []
    for p, g, a in zip(plist, glist, alist):
        key = (p, g, a)
        if key not in seq:
            seq[key] = (len(seq), openloop.control_rows(compiled[p][0], p, g, nstep, amplitude_scale=a))
        which.append(seq[key][0])
    controls = np.stack([c for _, c in seq.values()])
    which = np.asarray(which)
    rec = None
    wall = 0.0
    limiter = np.full(len(plist), np.nan)
    for group in partition(plist, compiled=compiled):
        fb = FishBatch([plist[i] for i in group], controls, which[group], record_every=record_every, device=device,
                       compiled=compiled)
        wall0 = time.perf_counter()
        part = fb.run(progress)
        wall += time.perf_counter() - wall0
        if rec is None:
            rec = np.zeros((part.shape[0], len(plist), part.shape[2]), dtype=part.dtype)
        rec[:, group] = part
        limiter[group] = fb.hydro.limiter_active_fraction()
    t = np.arange(rec.shape[0]) * (record_every * plist[0].timestep)
    runs = []
    for i, (p, g, a) in enumerate(zip(plist, glist, alist)):
        run = openloop.FishRun(params=p, gait=g, amplitude_scale=a)
        try:
            _check(rec[:, i], t)
            traj, power = _trajectory(rec[:, i], t, p)
            traj.extra["limiter_active_fraction"] = float(limiter[i])
            traj.wall_time_s = wall / len(plist)
            run.trajectory, run.power = traj, power
            run.summary = openloop._summary(traj, power, p)
        except DivergenceError as exc:
            if errors == "raise":
                raise DivergenceError(f"fish {i} (gait {g}, amplitude x{a:g}): {exc}") from None
            run.error = str(exc)
            run.summary = openloop.failed_summary()
        runs.append(run)
    return runs
