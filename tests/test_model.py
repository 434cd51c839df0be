"""The MJCF model: structure, names, parameters applied, stability under noise."""


import mujoco
import numpy as np
import pytest

from robofish_mj import hydro, model
from robofish_mj.params import DEFAULT

OBJ = mujoco.mjtObj


@pytest.fixture(scope="module")
def m():
    return model.load()


def test_raw_xml_and_scene_compile():
    for scene in (False, True):
        raw = mujoco.MjModel.from_xml_path(str(model.xml_path(scene)))
        assert raw.nbody >= 8


def test_joint_inventory(m):
    types = [int(t) for t in m.jnt_type]
    assert types.count(mujoco.mjtJoint.mjJNT_FREE) == 1
    assert types.count(mujoco.mjtJoint.mjJNT_HINGE) == 4
    assert types.count(mujoco.mjtJoint.mjJNT_SLIDE) == 2
    # three driven hinges, one passive fin hinge
    driven = {int(m.actuator_trnid[a, 0]) for a in range(m.nu)}
    hinge_names = [mujoco.mj_id2name(m, OBJ.mjOBJ_JOINT, j) for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert sorted(hinge_names) == ["fin", "joint2", "joint3", "joint4"]
    fin = mujoco.mj_name2id(m, OBJ.mjOBJ_JOINT, "fin")
    assert fin not in driven
    assert m.jnt_stiffness[fin] == pytest.approx(DEFAULT.fin.stiffness)
    for name in ("joint2", "joint3", "joint4", "ballast_x", "ballast_y"):
        assert mujoco.mj_name2id(m, OBJ.mjOBJ_JOINT, name) in driven


@pytest.mark.parametrize(
    "kind,count",
    [("body", "nbody"), ("geom", "ngeom"), ("joint", "njnt"), ("actuator", "nu"), ("site", "nsite"),
     ("sensor", "nsensor"), ("camera", "ncam"), ("light", "nlight"), ("material", "nmat"), ("texture", "ntex")],
)
def test_every_element_named(m, kind, count):
    objtype = getattr(OBJ, f"mjOBJ_{kind.upper()}")
    start = 1 if kind == "body" else 0  # the world body is implicit
    names = [mujoco.mj_id2name(m, objtype, i) for i in range(start, getattr(m, count))]
    assert all(names), f"unnamed {kind}: {names}"
    assert len(set(names)) == len(names)


def test_rest_keyframe(m):
    k = mujoco.mj_name2id(m, OBJ.mjOBJ_KEY, "rest")
    assert k == 0
    assert np.allclose(m.key_qpos[k][3:7], [1, 0, 0, 0])


def test_mjcf_numbers_match_default_params():
    """robofish.xml as written equals load(DEFAULT): the MJCF documents the defaults (the skin is generated)."""
    raw = mujoco.MjModel.from_xml_path(str(model.xml_path(False)))
    built = model.load(DEFAULT, scene=False, skin=False)
    for field in ("body_mass", "body_inertia", "body_ipos", "body_pos", "geom_size", "geom_pos", "site_pos",
                  "jnt_stiffness", "dof_damping", "jnt_range", "actuator_gainprm", "actuator_biasprm",
                  "actuator_ctrlrange", "geom_fluid"):
        np.testing.assert_allclose(getattr(raw, field), getattr(built, field), rtol=2e-3, atol=1e-9, err_msg=field)
    assert raw.opt.timestep == built.opt.timestep


def test_neutral_buoyancy_and_cg_below_cb():
    d = model.derive(DEFAULT)
    m = model.load(DEFAULT, scene=False)
    rho = DEFAULT.fluid.density
    assert m.body_mass.sum() == pytest.approx(rho * d.total_volume, rel=1e-12)
    # the masses 0.027/0.040/0.015/0.0015/0.003 kg of docs/model.md, "Parameters", within 1 %
    np.testing.assert_allclose(d.masses, [0.027, 0.040, 0.015, 0.0015, 0.003], rtol=0.01)
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    cg = data.subtree_com[m.body_rootid[1]]
    cb = np.zeros(3)
    for g, v in zip(model.BUOYANT_GEOMS, d.volumes):
        cb += v * data.geom(g).xpos
    cb /= d.total_volume
    assert cb[0] - cg[0] == pytest.approx(0.0, abs=1e-9)
    assert cb[2] - cg[2] == pytest.approx(DEFAULT.masses.cg_below_cb, rel=1e-9)
    # yaw inertias m l^2 / 12 of links 2..4 (docs/model.md, "Parameters"; head: shell + ballasts)
    for i, body in enumerate(("link2", "link3", "link4"), start=1):
        li = DEFAULT.geometry.link_lengths[i]
        assert m.body(body).inertia[2] == pytest.approx(d.masses[i] * li**2 / 12, rel=1e-9)


def test_params_are_applied():
    p = DEFAULT.replace(geometry__link_lengths=(0.05, 0.05, 0.04, 0.01, 0.06), servo__kp=3.0, fluid__density=1020.0,
                        servo__drive="torque")
    m = model.load(p, scene=False)
    assert m.body("link3").pos[0] == pytest.approx(-0.05)
    assert m.actuator("servo2").gainprm[0] == 3.0
    assert m.opt.density == 1020.0
    assert m.jnt_stiffness[m.joint("joint2").id] == pytest.approx(p.servo.spring_stiffness)
    assert m.opt.disableactuator == 1 << model.SERVO_GROUP
    with pytest.raises(ValueError, match="FishParams"):
        model.load({"servo": 1})


def test_fin_geom_is_off_the_builtin_fluid_model(m):
    assert m.geom_fluid[m.geom("fin").id][0] == 0  # fluidshape="none": forces from the callback
    for g in ("hull_head", "hull_link2", "hull_link3", "hull_link4"):
        assert m.geom_fluid[m.geom(g).id][0] == 1


@pytest.mark.parametrize("native, seconds", [(False, 2), (True, 10)], ids=["python", "native"])
def test_random_actuator_noise_10s_no_warning_no_nan(m, native, seconds):
    """Full-range random controls every 20 ms: violent, but stable (the fin-force limiter).

    The compiled callback runs the whole 10 s; the Python callback, the same forces to round-off
    (tests/test_native.py: random states and a 1 s rollout agree), runs the first 2 s of the same
    controls, where it took ~70 s for 10 on a loaded machine."""
    rng = np.random.default_rng(0)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    with hydro.installed(m, native=native) as h:
        for i in range(seconds * 1000):
            if i % 20 == 0:
                d.ctrl[:] = rng.uniform(lo, hi)
            mujoco.mj_step(m, d)
        h.check()
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
    assert sum(w.number for w in d.warning) == 0
    assert d.time == pytest.approx(seconds)


def test_model_dir_is_found():
    assert (model.model_dir() / "robofish.xml").is_file()
    assert (model.model_dir() / "README.md").is_file()
