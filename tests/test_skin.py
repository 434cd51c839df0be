"""robofish_mj.skin: the carp skin compiles, is physics-inert, closes the joints, and shows in frames."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robofish_mj import render  # noqa: I001  (sets MUJOCO_GL before mujoco)

import mujoco

from robofish_mj import cli, hydro, skin
from robofish_mj import model as fishmodel
from robofish_mj.params import DEFAULT
from robofish_mj.openloop import open_loop_controls


@pytest.fixture(scope="module")
def models():
    return {True: fishmodel.load(), False: fishmodel.load(skin=False)}


def _name(m, i):
    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i) or ""


def _skin_geoms(m):
    return [i for i in range(m.ngeom) if _name(m, i).startswith(("skin_", "fins_"))]


def _mesh_vertices(m, name):
    """Vertices of mesh geom ``name`` in its body's frame (m), (n, 3)."""
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
    mid = m.geom_dataid[g]
    v = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[g])
    return v @ rot.reshape(3, 3).T + m.geom_pos[g]


def test_skin_is_massless_and_contact_free(models):
    m, bare = models[True], models[False]
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_subtreemass"):
        assert np.array_equal(getattr(m, field), getattr(bare, field)), field
    assert m.nv == bare.nv and m.nbody == bare.nbody
    added = _skin_geoms(m)
    # four hull pieces, the fins on the links they sit over, the caudal fin, the eyes and the pupils
    assert len(added) >= 4 + 1 + 4 and m.ngeom == bare.ngeom + len(added)
    assert {f"skin_{b}" for b in fishmodel.HULL_BODIES} <= {_name(m, i) for i in added}
    for i in added:
        assert m.geom_group[i] == skin.SKIN_GROUP
        assert m.geom_contype[i] == 0 and m.geom_conaffinity[i] == 0
        assert m.geom_fluid[i, 0] == 0.0, f"{_name(m, i)} would feel MuJoCo's fluid forces"
    # the physics geometry is kept, hidden in its own group
    ids = fishmodel.ids(m)
    assert all(m.geom_group[g] == skin.HYDRO_GROUP for g in ids.buoyant_geoms)
    bare_ids = list(fishmodel.ids(bare).buoyant_geoms)
    assert all(bare.geom_group[g] == skin.SKIN_GROUP for g in bare_ids)
    np.testing.assert_array_equal(m.geom_fluid[list(ids.buoyant_geoms)], bare.geom_fluid[bare_ids])


def test_same_trajectory_with_and_without_skin(models):
    """The swim with the hydrodynamics installed is the same to the bit, skin or not."""
    nstep = 400
    servo, _ = open_loop_controls(DEFAULT, "ccw", (np.arange(nstep) + 1) * DEFAULT.timestep)
    out = {}
    for with_skin, m in models.items():
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        servos = list(fishmodel.ids(m).servos)
        qs = []
        with hydro.installed(m, DEFAULT):
            for k in range(nstep):
                d.ctrl[servos] = servo[k]
                mujoco.mj_step(m, d)
                qs.append(np.concatenate([d.qpos, d.qvel]))
        out[with_skin] = np.array(qs)
    assert np.abs(out[True][-1, :3] - out[True][0, :3]).max() > 1e-4, "the fish did not move"
    np.testing.assert_array_equal(out[True], out[False])


def test_caps_are_yaw_invariant_and_close_every_joint(models):
    """Each piece ends in the half-ellipsoid about its joint axis that a yaw rotation maps onto itself."""
    m = models[True]
    lay = skin._layout(DEFAULT)
    bodies = fishmodel.HULL_BODIES
    for j, x_joint in enumerate(lay.joints[:3]):
        zc, w, h = (float(v) for v in skin.body_section(lay.xi(x_joint), depth_m=lay.depth, width_m=lay.width))
        front = _mesh_vertices(m, f"skin_{bodies[j]}") - [x_joint - ([0.0, *lay.joints][j]), 0, 0]
        rear = _mesh_vertices(m, f"skin_{bodies[j + 1]}")  # its frame's origin is the joint
        for verts, behind in ((front, True), (rear, False)):
            cap = verts[verts[:, 0] < -1e-6] if behind else verts[verts[:, 0] > 1e-6]
            level = (cap[:, 0] ** 2 + cap[:, 1] ** 2) / w**2 + (cap[:, 2] - zc) ** 2 / h**2
            assert len(cap) > skin._RING
            # the cap's vertices lie on the joint's ellipsoid (only cap vertices reach past the joint)
            np.testing.assert_allclose(level, 1.0, atol=1e-4)
            reach = -cap[:, 0].min() if behind else cap[:, 0].max()
            assert reach == pytest.approx(w, rel=1e-4)
        # a yaw of the rear piece by any angle keeps its cap on the same ellipsoid: no gap opens
        for angle in np.radians([-60.0, -25.0, 25.0, 60.0]):
            c, s = np.cos(angle), np.sin(angle)
            cap = rear[rear[:, 0] > 1e-6]
            turned = cap @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
            level = (turned[:, 0] ** 2 + turned[:, 1] ** 2) / w**2 + (turned[:, 2] - zc) ** 2 / h**2
            np.testing.assert_allclose(level, 1.0, atol=1e-4)


def test_link_lengths_reshape_the_skin():
    longer = DEFAULT.replace(geometry__link_lengths=(0.05, 0.05, 0.04, 0.012, 0.06))
    m = fishmodel.load(longer)
    head = _mesh_vertices(m, "skin_head")
    assert head[:, 0].max() == pytest.approx(0.05 / 2, abs=2e-6)  # the nose at the head's front
    tail = _mesh_vertices(m, "skin_link4")
    lay = skin._layout(longer)
    _, w, _ = skin.body_section(1.0, depth_m=lay.depth, width_m=lay.width)
    assert tail[:, 0].min() == pytest.approx(-0.012 - float(w), abs=2e-6)  # to the fin joint, plus its cap
    fin = _mesh_vertices(m, "skin_caudal_fin")
    assert fin[:, 0].min() == pytest.approx(-0.06, abs=2e-6)  # lobe tips at the fin plate's trailing edge
    assert fin[:, 2].max() == pytest.approx(skin.CARP.lobe_span * longer.fin.span / 2, rel=1e-4)


def test_section_is_a_carp():
    """Deepest at deepest_at, peduncle at its ratio, compressed, blunt nose."""
    xi = np.linspace(0.0, 1.0, 2001)
    zc, w, h = skin.body_section(xi, depth_m=0.054, width_m=0.033)
    assert xi[np.argmax(h)] == pytest.approx(skin.CARP.deepest_at, abs=0.005)
    assert 2 * h.max() == pytest.approx(0.054, rel=0.01)
    assert h[-1] / h.max() == pytest.approx(skin.CARP.peduncle_depth, rel=0.02)
    assert np.all(w <= h + 1e-12) and np.all(w <= 0.033 / 2 + 1e-12)
    assert h[0] == 0.0 and h[20] > 0.15 * h.max()  # sqrt-like blunt snout: 15 % of the depth at 1 % of the length


def test_body_without_explicit_inertial_is_refused():
    spec = mujoco.MjSpec.from_file(str(fishmodel.xml_path(True)))
    spec.body("link3").explicitinertial = False
    with pytest.raises(ValueError, match="link3.*inertial"):
        skin.add(spec, bodies=fishmodel.HULL_BODIES + ("fin",), hidden=())


# --- frames -------------------------------------------------------------------------------
def _posed(m):
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    for q, a in zip(fishmodel.ids(m).chain_qpos, (0.2, 0.3, 0.3, 0.3)):
        d.qpos[q] = a
    mujoco.mj_forward(m, d)
    return d


def test_frame_differs_from_skinless(models):
    imgs = {}
    for with_skin, m in models.items():
        with render.FrameRenderer(m, camera="tracking", width=320, height=240) as fr:
            imgs[with_skin] = fr.render(_posed(m)).astype(int)
    changed = np.abs(imgs[True] - imgs[False]).sum(axis=2) > 40
    assert changed.mean() > 0.01, f"only {changed.mean():.3%} of the pixels changed"


def test_light_meshes_draw_what_a_fine_skin_draws(models, monkeypatch):
    """The skin's meshes are coarse (their triangle count is what a frame costs on llvmpipe); a skin
    built 3.7x as finely, with eyes as finely divided as MuJoCo's spheres, draws nearly the same
    640x480 frames: mean |difference| under 0.1 of 255 and under 0.1 % of the pixels off by more
    than 24 (only silhouette pixels move), and the pupils still show."""
    m = models[True]
    monkeypatch.setattr(skin, "_RING", 40)
    monkeypatch.setattr(skin, "_STATION_M", 0.0025)
    monkeypatch.setattr(skin, "_CAP_RINGS", 8)
    monkeypatch.setattr(skin, "_FIN_ROWS", {k: 2 * v - 1 for k, v in skin._FIN_ROWS.items()})
    monkeypatch.setattr(skin, "_EYE_SEGMENTS", (28, 8))
    fine = fishmodel.load()
    assert sum(fine.mesh_facenum) > 3 * sum(m.mesh_facenum)
    for cam in ("tracking", "portrait"):
        img = {}
        for key, mm in (("coarse", m), ("fine", fine)):
            with render.FrameRenderer(mm, camera=cam) as fr:
                img[key] = fr.render(_posed(mm)).astype(int)
        diff = np.abs(img["coarse"] - img["fine"])
        off = (diff.max(axis=2) > 24).mean()
        assert diff.mean() < 0.1 and off < 0.001, f"{cam}: mean {diff.mean():.3f}, {off:.3%} of the pixels off by > 24"
        pupil = {k: int((v.max(axis=2) < 40).sum()) for k, v in img.items()}  # near-black: only the pupils are
        assert pupil["fine"] >= 4 and pupil["coarse"] >= 0.6 * pupil["fine"], f"{cam}: pupil pixels {pupil}"


def test_show_hydro_draws_the_ellipsoids_inside_a_see_through_skin(models):
    m = models[True]
    d = _posed(m)
    hull = set(fishmodel.ids(m).buoyant_geoms)
    drawn, imgs = {}, {}
    for show in (False, True):
        with render.FrameRenderer(m, camera="tracking", width=320, height=240, show_hydro=show) as fr:
            imgs[show] = fr.render(d).astype(int)
            scn = fr.scene
            geoms = [scn.geoms[i] for i in range(scn.ngeom) if scn.geoms[i].objtype == mujoco.mjtObj.mjOBJ_GEOM]
            drawn[show] = {int(g.objid) for g in geoms}
            skin_alpha = [float(g.rgba[3]) for g in geoms if _name(m, g.objid).startswith("skin_")]
        if show:
            assert max(skin_alpha) <= render.SEE_THROUGH_ALPHA + 1e-6
    assert not hull & drawn[False], "the ellipsoids are drawn without --show-hydro"
    assert hull <= drawn[True]
    assert (np.abs(imgs[True] - imgs[False]).sum(axis=2) > 40).mean() > 0.005
    # a skinless model draws its ellipsoids opaque either way: show_hydro changes nothing
    bare = models[False]
    plain = []
    for show in (False, True):
        with render.FrameRenderer(bare, camera="tracking", width=320, height=240, show_hydro=show) as fr:
            plain.append(fr.render(_posed(bare)))
    np.testing.assert_array_equal(plain[0], plain[1])


def test_render_command_show_hydro(tmp_path, capsys):
    out = tmp_path / "still.png"
    assert cli.main(["render", "forward", "--out", str(out), "--duration", "0.05", "--width", "160",
                     "--height", "120", "--show-hydro", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["show_hydro"] is True and out.stat().st_size > 1000
