"""robofish_mj.plant: the one reset, the one stepping call, the read-outs and the divergence check."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from robofish_mj import model as fishmodel
from robofish_mj import plant
from robofish_mj.model import NED_FLIP
from robofish_mj.params import DEFAULT


@pytest.fixture(scope="module")
def fish_model():
    return fishmodel.load(DEFAULT, scene=False, skin=False)


@pytest.mark.parametrize("yaw, pitch, speed", [(0.0, 0.0, 0.0), (0.7, -0.3, 0.25), (-2.9, 0.4, 0.1)])
def test_place_puts_the_fish_at_the_pose(fish_model, yaw, pitch, speed):
    """The centre of buoyancy lands on the NED position, the zyx angles are (0, pitch, yaw) and the
    velocity is the surge speed along the body x axis only."""
    m = fish_model
    d = mujoco.MjData(m)
    d.qvel[:] = 1.0  # whatever was there before is reset
    st = plant.FishState(m)
    pos = np.array([0.3, -1.2, 0.45])
    plant.place(m, d, st.ids, pos, yaw, pitch, speed)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(st.position_ned(d), pos, atol=1e-12)
    np.testing.assert_allclose(st.euler_ned(d), (0.0, pitch, yaw), atol=1e-12)
    np.testing.assert_allclose(st.velocity_body(d), [speed, 0, 0, 0, 0, 0], atol=1e-12)
    np.testing.assert_array_equal(st.joint_angles(d), np.zeros(4))
    assert d.time == 0.0


def test_readout_is_the_named_readers(fish_model):
    """FishState.read gives the same values as the one-at-a-time readers, in NED (a flip of MuJoCo's)."""
    m = fish_model
    d = mujoco.MjData(m)
    st = plant.FishState(m)
    plant.place(m, d, st.ids, (0.1, 0.2, 0.3), 0.5, 0.1, 0.2)
    d.qpos[list(st.ids.chain_qpos)] = (0.1, -0.2, 0.3, 0.05)
    mujoco.mj_forward(m, d)
    r = st.read(d, fin_thrust=0.125)
    np.testing.assert_array_equal(r.position, NED_FLIP @ d.site_xpos[st.ids.cb_site])
    np.testing.assert_array_equal(r.rotation, NED_FLIP @ d.xmat[st.ids.head].reshape(3, 3) @ NED_FLIP)
    np.testing.assert_array_equal(r.euler, st.euler_ned(d))
    np.testing.assert_array_equal(r.velocity, st.velocity_body(d))
    np.testing.assert_array_equal(r.joint_angles, (0.1, -0.2, 0.3, 0.05))
    assert r.fin_thrust == 0.125


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sensors_read_what_the_readers_compute(fish_model, seed):
    """The MJCF sensors (cb_pos, head_quat, head_vel, head_gyro, tail_tip) read out in NED equal the
    kinematic readers to the bit, at a random tilted, moving, bent pose, one row or many at once. The
    angles agree to 1e-15 rad: from_sensors rebuilds the rotation from head_quat in mju_quat2Mat's order,
    but MuJoCo's own build of it may fuse multiply-adds on some CPUs (an AMD EPYC gives xmat[8] one ulp
    off the plain order, 5.6e-17 rad in roll)."""
    m = fish_model
    d = mujoco.MjData(m)
    st = plant.FishState(m)
    rng = np.random.default_rng(seed)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    q = rng.normal(size=4)
    d.qpos[3:7] = q / np.linalg.norm(q)
    d.qpos[list(st.ids.chain_qpos)] = rng.uniform(-0.5, 0.5, 4)
    d.qvel[:] = rng.normal(scale=0.3, size=m.nv)
    mujoco.mj_forward(m, d)
    s = st.from_sensors(np.stack([d.sensordata, d.sensordata]))
    assert s.position.shape == (2, 3) and s.velocity.shape == (2, 6)
    np.testing.assert_array_equal(s.position[1], st.position_ned(d))
    np.testing.assert_allclose(s.euler[1], st.euler_ned(d), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(s.velocity[1], st.velocity_body(d))
    np.testing.assert_array_equal(s.tail_tip[1], st.tail_tip_ned(d))
    assert abs(s.euler[1, 0]) > 1e-3 and abs(s.euler[1, 1]) > 1e-3  # a tilted pose: every angle is exercised


def test_a_model_without_the_sensors_is_refused():
    spec = mujoco.MjSpec.from_file(str(fishmodel.xml_path(scene=False)))
    spec.delete(spec.sensor("tail_tip"))
    with pytest.raises(ValueError, match=r"lacks the sensor\(s\) 'tail_tip' \(robofish.xml has"):
        plant.FishState(spec.compile())


@pytest.mark.parametrize("nstep", [1, 2, 5])
def test_advance_split_is_mj_step(fish_model, nstep):
    """dm_control's legacy order (mj_step2, then mj_step1 of the new state) gives mj_step's states to the bit."""
    m = fish_model
    a, b = mujoco.MjData(m), mujoco.MjData(m)
    for d in (a, b):
        plant.place(m, d, plant.FishState(m).ids, (0, 0, 0.2), 0.3, 0.0, 0.2)
        d.ctrl[:3] = (0.2, -0.1, 0.3)
    mujoco.mj_forward(m, b)  # the mj_step1 part the split order expects to have run
    plant.advance(m, a, nstep)
    plant.advance(m, b, nstep, split=True)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.qvel, b.qvel)
    assert a.time == b.time == pytest.approx(nstep * m.opt.timestep)
    c = mujoco.MjData(m)
    mujoco.mj_copyData(c, m, a)
    plant.advance(m, c, 0, split=True)  # mj_step1 only: positions up to date, the state unchanged
    np.testing.assert_array_equal(c.qpos, a.qpos)
    np.testing.assert_allclose(c.site_xpos, b.site_xpos, atol=0)


def test_plant_steps_with_the_hydrodynamics_and_checks():
    """Inside the block the fish floats near neutral (buoyancy acts); a NaN state is a DivergenceError
    naming the step's time and MuJoCo's warning; outside the block there is no hydrodynamics."""
    fish = plant.Plant(DEFAULT)
    assert fish.hydro is None
    with fish:
        fish.place((0.0, 0.0, 0.5))
        fish.forward()
        fish.step(200)
        assert abs(fish.state.position_ned(fish.data)[2] - 0.5) < 0.01  # buoyancy ~ weight: hardly sinks
        assert fish.hydro.native in (True, False)
        fish.data.qvel[2] = math.nan
        with pytest.raises(plant.DivergenceError, match=r"simulation diverged at t = 0\.201 s: MuJoCo warning mjWARN_BADQ"):
            fish.step()
    with fish:
        fish.place((0.0, 0.0, 0.5))
        fish.data.qvel[0] = 5e3
        with pytest.raises(plant.DivergenceError, match=r"\|qvel\| = 5e\+03 > 1000"):
            fish.check()
    bare = plant.Plant(DEFAULT)
    bare.place((0.0, 0.0, 0.5))
    bare.step(200)  # no buoyancy outside the block: the fish sinks, slower than free fall (MuJoCo's own drag)
    assert 0.55 < bare.state.position_ned(bare.data)[2] < 0.5 + 0.5 * 9.81 * 0.2 ** 2


def _stepping_places() -> set[tuple[str, str]]:
    """(module, enclosing function) of every call into MuJoCo's stepper in the library outside
    commands/: mj_step, mj_step1, mj_step2 and rollout calls, and mj_step's address taken for
    compiled code (``lib.mj_step``)."""
    import ast
    from pathlib import Path

    root = Path(plant.__file__).resolve().parent
    names = {"mj_step", "mj_step1", "mj_step2", "rollout"}
    places = set()
    for path in root.rglob("*.py"):
        rel = path.relative_to(root)
        if rel.parts[0] == "commands":
            continue
        tree = ast.parse(path.read_text())

        def visit(node, where):
            for child in ast.iter_child_nodes(node):
                here = f"{where}.{child.name}" if isinstance(child, (ast.FunctionDef, ast.ClassDef)) else where
                if isinstance(child, ast.Attribute) and child.attr in names:
                    if isinstance(node, ast.Call) and node.func is child or child.attr == "mj_step":
                        places.add((".".join(rel.with_suffix("").parts), where.lstrip(".")))
                visit(child, here)

        visit(tree, "")
    return places


def test_stepping_lives_in_three_places():
    """Everything that steps the fish goes through plant.advance, the batch path's rollout or the
    compiled closed loop (which calls mj_step from machine code): no other module steps MuJoCo."""
    places = _stepping_places()
    assert len(places) <= 3, sorted(places)
    assert ("plant", "advance") in places
