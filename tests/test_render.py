"""robofish_mj.render and ``robofish render``: frames, overlays, videos, and the errors that name the fix."""

from __future__ import annotations

import argparse
import os

import numpy as np
import pytest

from robofish_mj import render  # noqa: I001  (sets MUJOCO_GL before mujoco; conftest sets it too)

import mujoco

from robofish_mj import cli
from robofish_mj import model as fishmodel
from robofish_mj.commands import render as render_cmd
from robofish_mj.params import DEFAULT

EGL_PACKAGES = "libegl1 libopengl0 libgl1-mesa-dri"


@pytest.fixture(scope="module")
def scene():
    m = fishmodel.load()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    return m, d


@pytest.fixture(scope="module")
def frames(scene):
    """One renderer per camera, shared by the frame tests (GL contexts are slow to make)."""
    m, _ = scene
    out = {cam: render.FrameRenderer(m, camera=cam) for cam in render.CAMERAS}
    yield out
    for fr in out.values():
        fr.close()


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail the test if anything builds a model (errors must come before simulation work)."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the model was built before the error")

    from robofish_mj import model as fishmodel

    monkeypatch.setattr(fishmodel, "load", forbidden)


def orange_pixels(img: np.ndarray) -> int:
    """Pixels of the fish's orange (scales, fin) against the blue-green water."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return int(np.sum((r > b + 60) & (r > 120)))


# --- frames -------------------------------------------------------------------------
@pytest.mark.parametrize("camera", render.CAMERAS)
def test_frame_is_not_blank(frames, scene, camera):
    img = frames[camera].render(scene[1])
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    assert img.reshape(-1, 3).std(axis=0).max() > 5.0, "frame is (nearly) one colour"


def test_fish_visible_in_tracking_view_and_water_coloured(frames, scene):
    img = frames["tracking"].render(scene[1])
    assert orange_pixels(img) > 2000  # the fish fills a good part of the view
    top = img[:40].reshape(-1, 3).mean(axis=0)
    assert top[2] > top[0] and top[1] > top[0], f"background is not blue-green water: {top}"


@pytest.mark.parametrize("x_m", [0.0, 23.0])  # the start and P1's far end (23 m out)
def test_backdrop_draws_what_the_skybox_showed(frames, scene, x_m):
    """The fog-coloured backdrop (drawn instead of the skybox) and the nearest-minified sand give
    the frame MuJoCo's own skybox and trilinear sand give, from every camera; a gap between the
    floor and the backdrop, or a backdrop nearer than the fog's end, would show as black or
    unfogged pixels."""
    from OpenGL import GL

    m, d0 = scene
    d = mujoco.MjData(m)
    d.qpos[:] = d0.qpos
    d.qpos[0] = x_m
    mujoco.mj_forward(m, d)
    floor_tex = int(m.mat_texid[m.geom_matid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")], 1])
    for cam, fr in frames.items():
        assert fr.backdrop and not fr.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX]
        new = fr.render(d).astype(int)
        con = fr._renderer._mjr_context
        try:
            fr.backdrop = False
            fr.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 1
            GL.glBindTexture(GL.GL_TEXTURE_2D, int(con.texture[floor_tex]))
            assert GL.glGetTexParameteriv(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER) == GL.GL_NEAREST
            GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR_MIPMAP_LINEAR)
            old = fr.render(d).astype(int)
        finally:
            fr.backdrop = True
            fr.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
            GL.glBindTexture(GL.GL_TEXTURE_2D, int(con.texture[floor_tex]))
            GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_NEAREST)
        diff = np.abs(new - old)
        assert diff.mean() < 0.5 and diff.max() <= 12, f"{cam} at x={x_m} m: mean {diff.mean():.2f}, max {diff.max()}"


def test_path_and_trail_overlays_show(frames, scene):
    fr, d = frames["top"], scene[1]
    th = np.linspace(0, 2 * np.pi, 100)
    path = np.column_stack([0.4 * np.sin(th), 0.4 * (1 - np.cos(th)), np.zeros_like(th)])
    plain = fr.render(d).astype(int)
    with_path = fr.render(d, path_ned=path).astype(int)
    changed = np.abs(with_path - plain).sum(axis=2) > 30
    assert changed.sum() > 300
    # the circle goes to starboard (NED +y): the lower half of the top view (world -y is image down)
    rows = np.nonzero(changed)[0]
    assert rows.mean() > 240
    trail = np.column_stack([np.linspace(-0.4, 0.0, 50), np.zeros(50)])  # (n, 2): depth 0
    with_trail = fr.render(d, trail_ned=trail).astype(int)
    assert (np.abs(with_trail - plain).sum(axis=2) > 30).sum() > 100
    assert np.array_equal(fr.render(d).astype(int), plain), "overlays must not persist between frames"


def test_long_path_is_decimated(frames, scene):
    fr = frames["overview"]
    path = np.column_stack([np.linspace(0, 5, 10_000), np.zeros(10_000), np.zeros(10_000)])
    fr.render(scene[1], path_ned=path)
    assert fr.scene.ngeom <= scene[0].ngeom + render.MAX_SEGMENTS + 10


def test_sizes_cameras_and_bad_options(scene):
    m, d = scene
    with render.FrameRenderer(m, width=320, height=240, camera=-1) as fr:
        assert fr.render(d).shape == (240, 320, 3)
    with pytest.raises(ValueError, match="camera must be one of .*tracking"):
        render.FrameRenderer(m, camera="nope")
    with pytest.raises(ValueError, match="width"):
        render.FrameRenderer(m, width=0)
    with pytest.raises(ValueError, match="path_ned must have shape"):
        with render.FrameRenderer(m, width=64, height=48) as fr:
            fr.render(d, path_ned=np.zeros((3, 4)))
    fr = render.FrameRenderer(m, width=64, height=48)
    fr.close()
    fr.close()
    with pytest.raises(RuntimeError, match="closed"):
        fr.render(d)


# --- videos -------------------------------------------------------------------------
@pytest.mark.parametrize("duration", [1.0, 0.5])
def test_video_has_fps_times_duration_frames(tmp_path, duration):
    import mediapy

    out = tmp_path / "swim.mp4"
    res = render.render_swim(gait="forward", duration=duration, out_path=out, width=160, height=120)
    assert res["frames"] == round(30 * duration)
    video = mediapy.read_video(out)
    assert abs(len(video) - 30 * duration) <= 1
    assert video.shape[1:] == (120, 160, 3)
    assert video.metadata.fps == pytest.approx(30.0)
    assert not [p for p in os.listdir(tmp_path) if p != "swim.mp4"], "temporary file left behind"


def test_record_video_replays_the_nearest_recorded_states(tmp_path, monkeypatch):
    """Each frame is the recorded sample nearest its time k/fps (qpos and time as recorded), and the trail
    is the recorded positions at the frames so far; a trajectory without qpos is refused."""
    import dataclasses

    import mediapy

    from robofish_mj import openloop

    traj = openloop.simulate(DEFAULT, gait="forward", duration=0.4, record_every=7)  # a sample every 7 ms
    m = fishmodel.load()
    shown = []
    draw = render.FrameRenderer.render

    def spy(self, data, **kw):
        shown.append((data.time, data.qpos.copy(), kw.get("trail_ned")))
        return draw(self, data, **kw)

    monkeypatch.setattr(render.FrameRenderer, "render", spy)
    n = render.record_video(m, traj, tmp_path / "v.mp4", fps=20, width=96, height=64)
    assert n == 8 == len(shown) and len(mediapy.read_video(tmp_path / "v.mp4")) == 8
    picks = []
    for k, (t, q, _) in enumerate(shown):
        i = int(np.argmin(np.abs(traj.t - k / 20)))
        picks.append(i)
        assert t == traj.t[i] and abs(t - k / 20) <= 3.5e-3 + 1e-12
        np.testing.assert_array_equal(q, traj.qpos[i])
    assert shown[0][2] is None
    np.testing.assert_array_equal(shown[-1][2], traj.position_ned[picks])
    with pytest.raises(ValueError, match="replays a Trajectory's qpos"):
        render.record_video(m, dataclasses.replace(traj, qpos=None), tmp_path / "w.mp4")
    with pytest.raises(ValueError, match=r"duration 1 s is longer than the record \(0.399 s\)"):
        render.record_video(m, traj, tmp_path / "w.mp4", duration=1.0)
    assert not (tmp_path / "w.mp4").exists()


def test_video_progress_follows_the_run_then_the_frames(tmp_path):
    """One bar for a video: its first half is the simulation's time, the second the frames'; it only goes
    forward and ends within a frame of the whole."""
    seen = []
    render.render_swim(gait="forward", duration=0.5, out_path=tmp_path / "s.mp4", width=96, height=64,
                       progress=seen.append)
    assert seen == sorted(seen) and seen[0] >= 0.0
    frames = seen[-15:]  # 15 frames: 0.5 x (0.5 s + k / 30 s)
    np.testing.assert_allclose(frames, 0.5 * (0.5 + np.arange(15) / 30), atol=1e-12)
    assert len(seen) > 15 and all(v <= 0.25 for v in seen[:-15])  # the simulation's half came first


def test_png_still(tmp_path):
    out = tmp_path / "still.png"
    res = render.render_swim(gait="ccw", duration=0.2, out_path=out, width=160, height=120)
    assert res["frames"] == 1 and out.stat().st_size > 1000


# --- errors that name the fix ---------------------------------------------------------
def _raise(exc):
    def f(*args, **kwargs):
        raise exc

    return f


def test_missing_gl_library_names_apt_package(monkeypatch, scene):
    monkeypatch.setattr(
        render.mujoco, "Renderer", _raise(ImportError("Failed to import OpenGL backend (MUJOCO_GL='egl')"))
    )
    monkeypatch.setenv("MUJOCO_GL", "egl")
    with pytest.raises(render.GLUnavailableError) as info:
        render.FrameRenderer(scene[0])
    msg = str(info.value)
    assert f"apt-get install {EGL_PACKAGES}" in msg and "libosmesa6" in msg and "MUJOCO_GL=osmesa" in msg
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    with pytest.raises(render.GLUnavailableError, match="apt-get install libosmesa6"):
        render.FrameRenderer(scene[0])
    monkeypatch.setattr(render.mujoco, "Renderer", _raise(mujoco.FatalError("gladLoadGL error")))
    with pytest.raises(render.GLUnavailableError, match="gladLoadGL"):
        render.FrameRenderer(scene[0])


def test_mujoco_imported_with_another_backend_is_named(monkeypatch, scene):
    monkeypatch.setattr(render, "_imported_backend", lambda mj: "glfw")
    monkeypatch.setattr(render.mujoco, "Renderer", _raise(RuntimeError("The GLFW library is not initialized")))
    monkeypatch.setenv("MUJOCO_GL", "egl")
    with pytest.raises(render.GLUnavailableError, match="before importing mujoco"):
        render.FrameRenderer(scene[0])


def test_imported_backend_reads_the_context_class():
    class Egl:
        __module__ = "mujoco.egl"

    class Fake:
        GLContext = Egl

    assert render._imported_backend(Fake) == "egl"
    assert render._imported_backend(object()) == "none"
    assert render._imported_backend(mujoco) == render.GL_BACKEND  # conftest: egl unless the user chose


def test_choose_gl_backend_respects_user_and_falls_back():
    assert render.choose_gl_backend({"MUJOCO_GL": "OSMesa"}, loadable=lambda n: True) == "osmesa"
    assert render.choose_gl_backend({}, loadable=lambda n: True) == "egl"
    assert render.choose_gl_backend({}, loadable=lambda n: "OSMesa" in n) == "osmesa"
    assert render.choose_gl_backend({}, loadable=lambda n: False) == "egl"


def test_missing_ffmpeg_names_apt_package(monkeypatch, tmp_path, no_simulation):
    import imageio_ffmpeg
    import mediapy

    monkeypatch.setattr(mediapy, "video_is_available", lambda: False)
    monkeypatch.setattr(render.shutil, "which", lambda name: None)
    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", _raise(RuntimeError("no binary")))
    with pytest.raises(render.FFmpegNotFoundError, match="apt-get install ffmpeg"):
        render.ensure_ffmpeg()
    with pytest.raises(render.FFmpegNotFoundError, match="apt-get install ffmpeg"):
        render.render_swim(duration=0.1, out_path=tmp_path / "a.mp4")
    assert not list(tmp_path.iterdir())


def test_ffmpeg_falls_back_to_imageio_binary(monkeypatch):
    import imageio_ffmpeg
    import mediapy

    calls = []
    monkeypatch.setattr(mediapy, "video_is_available", lambda: False)
    monkeypatch.setattr(mediapy, "set_ffmpeg", calls.append)
    monkeypatch.setattr(render.shutil, "which", lambda name: None)
    assert render.ensure_ffmpeg() == imageio_ffmpeg.get_ffmpeg_exe() == calls[0]


def test_bad_output_paths_fail_before_simulation(tmp_path, monkeypatch, no_simulation):
    with pytest.raises(ValueError, match="does not exist"):
        render.render_swim(duration=0.1, out_path=tmp_path / "missing" / "a.mp4")
    with pytest.raises(ValueError, match="must end with"):
        render.render_swim(duration=0.1, out_path=tmp_path / "a.avi")
    (tmp_path / "dir.mp4").mkdir()
    with pytest.raises(ValueError, match="is a directory"):
        render.render_swim(duration=0.1, out_path=tmp_path / "dir.mp4")
    (tmp_path / "old.mp4").write_bytes(b"keep")
    with pytest.raises(ValueError, match="exists"):
        render.render_swim(duration=0.1, out_path=tmp_path / "old.mp4", overwrite=False)
    assert (tmp_path / "old.mp4").read_bytes() == b"keep"
    with pytest.raises(ValueError, match="gait"):
        render.render_swim(gait="backflip", duration=0.1, out_path=tmp_path / "a.mp4")
    with pytest.raises(ValueError, match="duration"):
        render.render_swim(duration=-1, out_path=tmp_path / "a.mp4")
    monkeypatch.setattr(render.os, "access", lambda path, mode: False)  # root can write anywhere
    with pytest.raises(PermissionError, match="not writable"):
        render.render_swim(duration=0.1, out_path=tmp_path / "a.mp4")


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "v.mp4"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with render.write_atomic(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("encoder died")
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["v.mp4"]
    with render.write_atomic(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".mp4"
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new" and [p.name for p in tmp_path.iterdir()] == ["v.mp4"]


# --- CLI -----------------------------------------------------------------------------
def test_cli_render_writes_video_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "f.mp4"
    argv = ["render", "forward", "--out", str(out), "--duration", "0.2", "--width", "96", "--height", "64"]
    assert cli.main(argv) == 0
    assert out.stat().st_size > 0 and "6 frame(s)" in capsys.readouterr().out
    assert cli.main(argv) == 2
    assert "exists" in capsys.readouterr().err
    assert cli.main(argv + ["--force", "--camera", "overview"]) == 0


def test_cli_render_errors_are_one_line(tmp_path, capsys, monkeypatch):
    base = ["render", "cw", "--duration", "0.1", "--width", "96", "--height", "64"]
    assert cli.main(base + ["--out", str(tmp_path / "no" / "x.mp4")]) == 2
    assert "does not exist" in capsys.readouterr().err
    monkeypatch.setattr(render.mujoco, "Renderer", _raise(ImportError("libEGL.so.1: cannot open shared object file")))
    assert cli.main(base + ["--out", str(tmp_path / "x.mp4")]) == 2
    err = capsys.readouterr().err
    assert EGL_PACKAGES in err and len(err.strip().splitlines()) == 1
    with pytest.raises(SystemExit):
        cli.main(["render", "backflip", "--out", str(tmp_path / "x.mp4")])
    with pytest.raises(SystemExit):
        cli.main(base + ["--out", str(tmp_path / "x.mp4"), "--width", "97"])


def test_tasks_dict_is_the_single_lookup():
    assert {"forward", "ccw", "cw", "paper"} <= set(render_cmd.TASKS)
    for task in render_cmd.TASKS.values():
        assert task.duration > 0 and callable(task.run) and task.help


def test_video_argument(tmp_path):
    parser = argparse.ArgumentParser()
    render_cmd.add_video_argument(parser)
    args = parser.parse_args([])
    assert args.video is None
    with pytest.raises(SystemExit):
        parser.parse_args(["--video", str(tmp_path / "x.avi")])
    with pytest.raises(SystemExit):
        parser.parse_args(["--video", str(tmp_path / "missing" / "x.mp4")])


def test_swim_and_track_video_one_run(tmp_path, capsys):
    """--video on swim and track: one run gives both the numbers and the mp4 (~30 frames a second)."""
    import json

    import mediapy

    from robofish_mj import cli

    for argv, name in ((["swim", "--duration", "0.5"], "s.mp4"), (["track", "p2", "--duration", "0.5"], "t.mp4"),
                       (["track", "p2", "--duration", "0.5", "--guidance", "paper"], "tp.mp4")):
        out = tmp_path / name
        assert cli.main([*argv, "--json", "--video", str(out), "--video-camera", "top"]) == 0
        summary = json.loads(capsys.readouterr().out)
        assert summary["video"] == str(out)
        if "--guidance" in argv:  # the video's run is the guidance asked for
            assert summary["guidance"] == "paper"
        assert abs(len(mediapy.read_video(str(out))) - 15) <= 1
        assert cli.main([*argv, "--video", str(out)]) == 2  # exists, no --force
        assert "--force" in capsys.readouterr().err

