"""Headless frames and videos of the robofish, with path and trail overlays.

Import this module **before mujoco** (or set ``MUJOCO_GL`` at the very top of
your script): MuJoCo picks its OpenGL backend once, when ``mujoco`` is first
imported. On import this module sets ``MUJOCO_GL`` if the user has not:
``egl`` when libEGL can be loaded, else ``osmesa`` when libOSMesa can, else
``egl`` (the error then names the packages to install). A ``MUJOCO_GL`` the
user set is always kept. If mujoco was imported earlier with another backend,
a ``RuntimeWarning`` says so, and a failing context names the fix.

Frames: overlay points are given in the paper's NED earth frame (x forward,
y starboard, z down, m), as ``Trajectory.position_ned``; MuJoCo's world is
(x, -y, -z) of that (``robofish_mj.model.NED_FLIP``).

Look: the fish is drawn with its carp skin (``robofish_mj.skin``, geom group 2);
``show_hydro=True`` also draws the hull ellipsoids, fin plate and ballasts the
physics uses (group 3, hidden by default) inside a see-through skin.

Cost: on llvmpipe (software OpenGL on the CPU) a frame's time is almost all
per-pixel work, so with fog on, the water behind the fish is not MuJoCo's skybox
(a cube-map texture drawn over the whole frame first, then fogged or hazed to the
fog colour anyway) but a fog-coloured backdrop drawn only above the floor, and
floor textures are minified without mipmaps (the sand is minified only where the
fog hides it); both are invisible at 640x480 (see :class:`FrameRenderer`); no shadows or MSAA
(scene.xml). ``benchmarks/frame_time.py`` measures it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import shutil
import sys
import warnings
from contextlib import ExitStack
from typing import Callable

_GL_PACKAGES = {
    "egl": "libegl1 libopengl0 libgl1-mesa-dri",
    "osmesa": "libosmesa6",
    "glfw": "libglfw3 (and a display)",
}
_GL_LIBRARIES = {"egl": ("EGL", "libEGL.so.1"), "osmesa": ("OSMesa", "libOSMesa.so.8")}


def _loadable(names: tuple[str, ...]) -> bool:
    """True if any of the shared libraries (find_library name or soname) loads."""
    for name in names:
        path = ctypes.util.find_library(name) if "." not in name else name
        if not path:
            continue
        try:
            ctypes.CDLL(path)
        except OSError:
            continue
        return True
    return False


def choose_gl_backend(environ=None, *, loadable: Callable[[tuple[str, ...]], bool] = _loadable) -> str:
    """The MUJOCO_GL value to use: the user's if set, else egl, else osmesa (fallback).

    Args:
        environ: mapping to read (default ``os.environ``); not modified.
        loadable: probe for a shared library (for tests).

    Returns:
        "egl", "osmesa", or whatever the user set (lower case).
    """
    env = os.environ if environ is None else environ
    user = env.get("MUJOCO_GL", "").strip().lower()
    if user:
        return user
    if loadable(_GL_LIBRARIES["egl"]):
        return "egl"
    if loadable(_GL_LIBRARIES["osmesa"]):
        return "osmesa"
    return "egl"


def _imported_backend(mj) -> str:
    """The backend an imported mujoco module uses: egl, osmesa, glfw, cgl, missing or none."""
    cls = getattr(mj, "GLContext", None)
    if cls is None:
        return "none"
    module = getattr(cls, "__module__", "") or ""
    for name in ("egl", "osmesa", "glfw", "cgl", "wgl"):
        if module.startswith(f"mujoco.{name}"):
            return name
    return "missing"  # mujoco's placeholder: the backend failed to import


_MUJOCO_WAS_IMPORTED = "mujoco" in sys.modules
if not _MUJOCO_WAS_IMPORTED:
    os.environ["MUJOCO_GL"] = choose_gl_backend()
# The backend asked for (user's MUJOCO_GL or our choice); a str, not mutated after import.
GL_BACKEND = choose_gl_backend()

import mujoco  # noqa: E402  (after MUJOCO_GL on purpose)
import numpy as np  # noqa: E402

from .model import NED_FLIP  # noqa: E402
from .outputs import check_output_path, write_atomic  # noqa: E402,F401 - re-exported (robofish_mj.outputs)
from .params import DEFAULT, FishParams, check_range  # noqa: E402
from .skin import HYDRO_GROUP, SKIN_GROUP  # noqa: E402

if _MUJOCO_WAS_IMPORTED and _imported_backend(mujoco) not in (GL_BACKEND, "missing", "none"):
    warnings.warn(
        f"mujoco was imported before robofish_mj.render and uses the {_imported_backend(mujoco)!r} OpenGL "
        f"backend, not MUJOCO_GL={GL_BACKEND!r}; set MUJOCO_GL at the very top of your script, before "
        "importing mujoco (or import robofish_mj.render first)",
        RuntimeWarning,
        stacklevel=2,
    )

__all__ = [
    "CAMERAS",
    "FFmpegNotFoundError",
    "FrameRenderer",
    "GLUnavailableError",
    "GL_BACKEND",
    "RenderError",
    "VIDEO_SUFFIXES",
    "check_output_path",
    "choose_gl_backend",
    "ensure_ffmpeg",
    "pose",
    "record_video",
    "render_swim",
    "render_track",
    "write_atomic",
]

# Cameras of scene.xml: tracking follows the fish's COM from its port side and above;
# overview is fixed on the world; top follows from straight above (best for paths);
# chase follows from behind, to port and above (shows the tail beat); path follows from farther
# back and higher, framing the fish with the path around it (P1, P2); portrait follows close up,
# three-quarter front view (stills).
CAMERAS = ("tracking", "overview", "top", "chase", "path", "portrait")
VIDEO_SUFFIXES = (".mp4",)
IMAGE_SUFFIXES = (".png",)
MAX_PIXELS = 4096  # per side; MuJoCo's offscreen buffer is grown to fit

# Overlay look: RGBA and width (pixels) of the polylines; segments per polyline at most
# (each is a geom: 150 + 150 cost ~4 ms of CPU a frame on llvmpipe).
PATH_RGBA = (1.0, 0.95, 0.2, 1.0)
TRAIL_RGBA = (0.2, 1.0, 0.6, 1.0)
LINE_WIDTH = 3.0
MAX_SEGMENTS = 150
SEE_THROUGH_ALPHA = 0.3  # opacity of the skin when the physics geometry is shown
# The backdrop that stands in for the skybox when fog is on: a camera-facing rectangle at this
# multiple of the fog's end (eye depth; fog paints everything there the pure fog colour, so the
# frame is the same to the bit), its bottom edge where it meets the floor plane, drawn first so
# the floor behind it is not shaded.
BACKDROP_DEPTH_OF_FOGEND = 1.05


class RenderError(RuntimeError):
    """Rendering or video output failed for a reason the user can fix."""


class GLUnavailableError(RenderError):
    """No OpenGL context: a GL library is missing or MUJOCO_GL names a backend that cannot work."""


class FFmpegNotFoundError(RenderError):
    """No ffmpeg program to encode the video."""


def _gl_error(backend: str, cause: BaseException | None) -> GLUnavailableError:
    pkg = _GL_PACKAGES.get(backend)
    alt = "osmesa" if backend != "osmesa" else "egl"
    active = _imported_backend(mujoco)
    lines = [f"cannot create an OpenGL context for rendering (MUJOCO_GL={backend})"]
    if cause is not None:
        lines[0] += f": {type(cause).__name__}: {cause}"
    if active not in (backend, "missing", "none"):
        lines.append(
            f"mujoco was imported with the {active!r} backend before MUJOCO_GL={backend} took effect: set "
            "MUJOCO_GL at the very top of the script, before importing mujoco"
        )
    if pkg:
        lines.append(f"install the {backend.upper()} libraries: sudo apt-get install {pkg}")
    else:
        lines.append(f"MUJOCO_GL={backend!r} is not a headless backend; use MUJOCO_GL=egl or MUJOCO_GL=osmesa")
    lines.append(f"or use software rendering: sudo apt-get install {_GL_PACKAGES[alt]} and set MUJOCO_GL={alt}")
    return GLUnavailableError("; ".join(lines))


def ensure_ffmpeg() -> str:
    """Make mediapy find an ffmpeg: the one on PATH, else imageio-ffmpeg's binary.

    Returns:
        The ffmpeg path mediapy will use.

    Raises:
        FFmpegNotFoundError: naming ``apt-get install ffmpeg`` (or ``pip install imageio-ffmpeg``).
    """
    import mediapy

    found = shutil.which("ffmpeg")
    if not mediapy.video_is_available():
        if found is None:
            try:
                import imageio_ffmpeg

                found = imageio_ffmpeg.get_ffmpeg_exe()
            except (ImportError, RuntimeError, OSError):
                found = None
        if found is None or not os.access(found, os.X_OK):
            raise FFmpegNotFoundError(
                "no ffmpeg program to write the video: install it with sudo apt-get install ffmpeg "
                "(or pip install imageio-ffmpeg)"
            )
        mediapy.set_ffmpeg(found)
    return found or "ffmpeg"


def _as_world(points_ned, name: str) -> np.ndarray:
    """NED points (n, 3), or (n, 2) at depth 0, as MuJoCo world points (n, 3)."""
    pts = np.asarray(points_ned, dtype=float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (n, 2) or (n, 3) (NED, m), got {pts.shape}")
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.zeros(len(pts))])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    return pts @ NED_FLIP.T


def _decimate(pts: np.ndarray, max_segments: int) -> np.ndarray:
    """At most max_segments + 1 points of a polyline, evenly spaced in arc length, ends kept.

    Each segment is one scene geom (about 15 us of CPU rendering each on llvmpipe).
    """
    if len(pts) <= max_segments + 1:
        return pts
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    if s[-1] <= 0.0:
        return pts[[0, -1]]
    idx = np.searchsorted(s, np.linspace(0.0, s[-1], max_segments + 1))
    idx = np.unique(np.clip(np.concatenate([[0], idx, [len(pts) - 1]]), 0, len(pts) - 1))
    return pts[idx]


def _copy_geom(src, dst) -> None:
    """Copy one mujoco.MjvGeom of a scene onto another, field by field."""
    for f in _GEOM_FIELDS:
        setattr(dst, f, getattr(src, f))


_GEOM_FIELDS = tuple(f for f in dir(mujoco.MjvGeom) if not f.startswith("_"))


class FrameRenderer:
    """Offscreen frames of a robofish model with an underwater look and overlays.

    Args:
        model: compiled MjModel (``robofish_mj.model.load(params)``; scene.xml gives
            the water, floor, lights and cameras).
        width, height: image size (pixels), 1..4096; the model's offscreen buffer
            (``vis.global_.offwidth/offheight``) is enlarged if needed.
        camera: a camera name of the model ("tracking", "overview", "top", "chase"), an id,
            or -1 for MuJoCo's free camera.
        fog: MuJoCo fog (``<map fogstart/fogend>``, ``<rgba fog>`` of scene.xml). With fog the
            skybox is replaced by a fog-coloured backdrop (``backdrop`` attribute; what the
            skybox showed through the fog, at a fraction of its cost on llvmpipe).
        show_hydro: also draw the physics geometry (hull ellipsoids, fin plate, ballasts;
            ``robofish_mj.skin.HYDRO_GROUP``) with the skin made see-through.

    Raises:
        ValueError: bad size or unknown camera.
        GLUnavailableError: no OpenGL context (names the apt package to install).

    Use as a context manager or call ``close()``.
    """

    def __init__(
        self, model, *, width: int = 640, height: int = 480, camera="tracking", fog: bool = True, show_hydro: bool = False
    ):
        for name, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= MAX_PIXELS:
                raise ValueError(f"{name} must be an integer in [1, {MAX_PIXELS}] pixels, got {v!r}")
        self.model = model
        self.width, self.height = int(width), int(height)
        self.camera = self._camera_id(model, camera)
        vis = model.vis.global_
        vis.offwidth = max(vis.offwidth, self.width)
        vis.offheight = max(vis.offheight, self.height)
        backend = os.environ.get("MUJOCO_GL", GL_BACKEND).strip().lower() or GL_BACKEND
        self._renderer = None
        try:
            self._renderer = mujoco.Renderer(model, self.height, self.width)
        except (ImportError, OSError, RuntimeError, AttributeError, mujoco.FatalError) as exc:
            raise _gl_error(backend, exc) from exc
        except Exception as exc:  # OpenGL.error.Error and friends: not a ValueError of ours
            if type(exc).__module__.startswith("OpenGL"):
                raise _gl_error(backend, exc) from exc
            raise
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_FOG] = bool(fog)
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        # With fog, the skybox is seen only through it (the fog colour), yet costs a full-frame cube-map
        # pass on llvmpipe: a fog-coloured backdrop above the floor replaces it (see _add_backdrop).
        vmap = model.vis.map
        self.backdrop = bool(fog) and vmap.fogstart < vmap.fogend and BACKDROP_DEPTH_OF_FOGEND * vmap.fogend < 0.95 * vmap.zfar
        if self.backdrop:
            flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        self._floor_z = self._floor_height(model)
        self._nearest_floor_textures()
        self.show_hydro = bool(show_hydro)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[HYDRO_GROUP] = self.show_hydro
        # see-through skin only where there is hidden physics geometry to see (a skinless model has none)
        hidden = self.show_hydro and bool(np.any(model.geom_group == HYDRO_GROUP))
        self._skin_geoms = np.flatnonzero(model.geom_group == SKIN_GROUP) if hidden else np.zeros(0, int)

    @staticmethod
    def _camera_id(model, camera) -> int:
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
        if isinstance(camera, str):
            cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
            if cid < 0:
                raise ValueError(f"camera must be one of {', '.join(map(str, names)) or '(none)'}, got {camera!r}")
            return cid
        if isinstance(camera, (int, np.integer)) and not isinstance(camera, bool) and -1 <= camera < model.ncam:
            return int(camera)
        raise ValueError(f"camera must be a name ({', '.join(map(str, names))}) or an id in [-1, {model.ncam - 1}], got {camera!r}")

    @staticmethod
    def _floor_height(model) -> float | None:
        """World z (m) of the highest upward-facing plane geom (the floor), None if there is none.

        Planes are static (world body), so model.geom_pos/quat are their world pose.
        """
        z = None
        for i in np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE):
            if model.geom_bodyid[i] != 0:
                continue
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, model.geom_quat[i])
            if mat[8] > 0.99:  # local z (the plane's normal) points up
                z = float(model.geom_pos[i, 2]) if z is None else max(z, float(model.geom_pos[i, 2]))
        return z

    def _nearest_floor_textures(self) -> None:
        """Minify the planes' textures with GL_NEAREST (magnification stays bilinear).

        MuJoCo makes every texture trilinear (GL_LINEAR_MIPMAP_LINEAR); on llvmpipe that is most
        of the floor's cost. The sand is minified only far off, where the fog hides it: with
        GL_NEAREST the six cameras' frames differ from trilinear by 0.15-0.23 of 255 on average
        (at most 7) at 640x480 (GL_NEAREST_MIPMAP_NEAREST: 0.13-0.18, and slower). The skin keeps
        its trilinear filter. A GL error leaves MuJoCo's filter in place (only slower).
        """
        try:
            from OpenGL import GL

            self.floor_min_filter(GL.GL_NEAREST)
        except Exception:  # noqa: BLE001 - an optimisation only: any GL/PyOpenGL failure keeps MuJoCo's filter
            pass

    def floor_min_filter(self, gl_filter: int) -> None:
        """Set the GL minification filter (e.g. ``GL_NEAREST``, MuJoCo's ``GL_LINEAR_MIPMAP_LINEAR``) of
        the planes' 2-D textures (the floor's sand) in this renderer's context."""
        from OpenGL import GL

        m = self.model
        planes = np.flatnonzero(m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
        mats = {int(m.geom_matid[i]) for i in planes if m.geom_matid[i] >= 0}
        tex = {int(t) for j in mats for t in m.mat_texid[j] if t >= 0 and m.tex_type[t] == mujoco.mjtTexture.mjTEXTURE_2D}
        if not tex:
            return
        con = self._renderer._mjr_context
        if self._renderer._gl_context is not None:
            self._renderer._gl_context.make_current()
        for t in sorted(tex):
            GL.glBindTexture(GL.GL_TEXTURE_2D, int(con.texture[t]))
            GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, gl_filter)
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)

    def _add_backdrop(self) -> None:
        """A fog-coloured rectangle facing the camera where the floor is not (the sky's part of the frame).

        It stands at eye depth BACKDROP_DEPTH_OF_FOGEND of the fog's end, so fog paints it the fog
        colour, as it did the skybox and the floor beyond it. Its bottom edge is where it meets the
        floor plane, so it is not drawn over the nearer floor (llvmpipe shades hidden pixels too), and
        it goes first in the scene, so the farther floor fails the depth test before it is shaded. A
        camera looking straight down at the floor gets none.
        """
        scn = self._renderer.scene
        if scn.ngeom >= scn.maxgeom:
            return
        cam = scn.camera[0]
        pos = np.asarray(cam.pos, float)
        fwd = np.asarray(cam.forward, float)
        up = np.asarray(cam.up, float)
        depth_m = BACKDROP_DEPTH_OF_FOGEND * self.model.vis.map.fogend * self.model.stat.extent
        right = np.cross(fwd, up)
        norm = np.linalg.norm(right)
        if not norm > 1e-9:
            return  # no camera frame yet (data without mj_forward): nothing sensible to draw
        right /= norm
        y = np.cross(-fwd, right)  # rectangle's up axis; (right, y, -fwd) is right-handed
        half_m = 2.0 * depth_m  # beyond any view frustum of fovy < 120 deg
        lo, hi = -half_m, half_m
        if self._floor_z is not None and pos[2] > self._floor_z:
            if y[2] <= 1e-6:
                return  # looking straight down (or up-side down): the floor fills the view
            lo = max(lo, (self._floor_z - (pos[2] + depth_m * fwd[2])) / y[2])
            if lo >= hi:
                return
        centre = pos + depth_m * fwd + 0.5 * (lo + hi) * y
        if scn.ngeom:  # the backdrop goes first: move the first geom to the end
            _copy_geom(scn.geoms[0], scn.geoms[scn.ngeom])
        scn.ngeom += 1
        g = scn.geoms[0]
        mat = np.column_stack([right, y, -fwd])
        rgba = np.array([*self.model.vis.rgba.fog[:3], 1.0], dtype=np.float32)
        size = np.array([half_m, 0.5 * (hi - lo), half_m])  # grid spacing (3rd) = half-size: 2 x 2 quads
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_PLANE, size, centre, mat.ravel(), rgba)
        g.category = mujoco.mjtCatBit.mjCAT_DECOR
        g.specular = 0.0

    @property
    def scene(self):
        """The mujoco.MjvScene of the last frame (add geoms after ``update_scene``)."""
        return self._renderer.scene

    def _add_polyline(self, pts_world: np.ndarray, rgba) -> None:
        scn = self._renderer.scene
        pts = _decimate(pts_world, MAX_SEGMENTS)
        n = min(len(pts) - 1, scn.maxgeom - scn.ngeom)
        rgba = np.asarray(rgba, dtype=np.float32)
        for i in range(max(n, 0)):
            g = scn.geoms[scn.ngeom]
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, LINE_WIDTH, pts[i], pts[i + 1])
            g.emission = 1.0
            g.category = mujoco.mjtCatBit.mjCAT_DECOR
            scn.ngeom += 1

    def render(self, data, *, path_ned=None, trail_ned=None) -> np.ndarray:
        """One frame of ``data`` (run ``mj_forward`` or a step first).

        Args:
            data: MjData of ``self.model``.
            path_ned: reference path to overlay, NED (m), (n, 3) or (n, 2) at depth 0.
            trail_ned: the fish's past positions to overlay, NED (m), same shapes.

        Returns:
            RGB image, (height, width, 3) uint8.
        """
        if self._renderer is None:
            raise RuntimeError("FrameRenderer is closed")
        r = self._renderer
        r.update_scene(data, camera=self.camera, scene_option=self._option)
        if self.backdrop:
            self._add_backdrop()
        if len(self._skin_geoms):
            self._see_through_skin()
        if path_ned is not None:
            self._add_polyline(_as_world(path_ned, "path_ned"), PATH_RGBA)
        if trail_ned is not None:
            self._add_polyline(_as_world(trail_ned, "trail_ned"), TRAIL_RGBA)
        return r.render()

    def _see_through_skin(self) -> None:
        """Make the skin's scene geoms translucent so the physics geometry shows inside."""
        scn = self._renderer.scene
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in self._skin_geoms:
                g.rgba[3] = min(float(g.rgba[3]), SEE_THROUGH_ALPHA)

    def close(self) -> None:
        """Free the GL context (idempotent)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> "FrameRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


def pose(model, data, qpos, time: float | None = None):
    """Put ``data`` in a recorded state, ``qpos`` (and ``time``, s), with its kinematics computed
    (``mj_forward``; the hydrodynamics are not needed to draw it); returns ``data``."""
    data.qpos[:] = qpos
    if time is not None:
        data.time = time
    mujoco.mj_forward(model, data)
    return data


def record_video(
    model,
    trajectory,
    out_path,
    *,
    duration: float | None = None,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    camera="tracking",
    path_ned=None,
    trail: bool = True,
    overwrite: bool = True,
    progress: Callable[[float], None] | None = None,
    show_hydro: bool = False,
    renderer: "FrameRenderer | None" = None,
) -> int:
    """Replay a recorded run into an mp4 (written atomically): the states of record, not a rerun.

    Frame k shows the recorded sample nearest to t0 + k/fps, k = 0 .. round(duration * fps) - 1,
    t0 = ``trajectory.t[0]``: its ``qpos`` set on an MjData of ``model`` and the kinematics
    computed (``mj_forward``; no hydrodynamics is needed to draw). A run recorded every
    ``record_every`` steps places each frame within half that interval of its time.

    Args:
        model: the MjModel the run was recorded on (or one with the same qpos layout).
        trajectory: a :class:`~robofish_mj.trajectory.Trajectory` with ``qpos`` (``openloop.simulate``,
            ``ClosedLoop.run``, ``experiments.run_track``'s ``trajectory``).
        out_path: the .mp4 to write.
        duration: simulated seconds to show, 0 < duration <= 3600 (default: the record's span).
        fps: frames per simulated second, 1..240.
        width, height, camera: as :class:`FrameRenderer`.
        path_ned: reference path to overlay, NED (m), (n, 3) or (n, 2).
        trail: overlay the fish's trail (its recorded positions at the frames so far).
        overwrite: False: an existing ``out_path`` is an error.
        progress: called with the simulated time done (s) after each frame.
        show_hydro: draw the physics geometry inside a see-through skin (:class:`FrameRenderer`).
        renderer: an open FrameRenderer to draw with (its size, camera and show_hydro are used);
            default: one made here and closed after.

    Returns:
        The number of frames written.

    Raises:
        ValueError, PermissionError: bad output path or options, or a trajectory without qpos.
        FFmpegNotFoundError, GLUnavailableError: missing programs or libraries.
    """
    import mediapy

    out = check_output_path(out_path, force=overwrite, suffixes=VIDEO_SUFFIXES)
    qpos = getattr(trajectory, "qpos", None)
    if qpos is None or qpos.ndim != 2 or qpos.shape[1] != model.nq or qpos.shape[0] != trajectory.t.shape[0]:
        raise ValueError(f"record_video replays a Trajectory's qpos (n, {model.nq}) recorded on this model; "
                         f"got {None if qpos is None else qpos.shape}")
    t = trajectory.t
    span = float(t[-1] - t[0])
    duration = check_range("duration", span if duration is None else duration, 0.0, 3600.0, lo_open=span > 0,
                           unit="s")
    fps = check_range("fps", fps, 1.0, 240.0, unit="frames/s")
    spacing = float(np.max(np.diff(t))) if t.size > 1 else 0.0  # a run's last sample can fall short of its end
    if duration > span + 0.5 / fps + spacing + 1e-9:
        raise ValueError(f"duration {duration:g} s is longer than the record ({span:g} s); give at most {span:g} s "
                         "or record a longer run")
    w, h = (renderer.width, renderer.height) if renderer is not None else (width, height)
    if w % 2 or h % 2:
        raise ValueError(f"video width and height must be even (H.264 4:2:0), got {w}x{h}")
    ensure_ffmpeg()
    nframe = max(int(round(duration * fps)), 1)
    frame_t = t[0] + np.arange(nframe) / fps
    pick = trajectory.nearest(frame_t)
    trail_ned = trajectory.position_ned[pick] if trail else None
    d = mujoco.MjData(model)
    with ExitStack() as stack:
        fr = renderer if renderer is not None else stack.enter_context(
            FrameRenderer(model, width=width, height=height, camera=camera, show_hydro=show_hydro))
        tmp = stack.enter_context(write_atomic(out))
        with mediapy.VideoWriter(tmp, (fr.height, fr.width), fps=fps) as writer:
            for k, i in enumerate(pick):
                pose(model, d, qpos[i], t[i])
                shown = trail_ned[:k + 1] if trail_ned is not None and k > 0 else None
                writer.add_image(fr.render(d, path_ned=path_ned, trail_ned=shown))
                if progress is not None:
                    progress(float(frame_t[k] - t[0]))
    return nframe


def _two_stages(progress: Callable[[float], None] | None, duration: float):
    """Callbacks (simulation, frames) that fill one progress bar of ``duration`` s: the first half
    follows the simulated time of the run, the second the frames replayed (each gets 0..duration)."""
    if progress is None:
        return None, None
    return (lambda t: progress(0.5 * min(t, duration))), (lambda t: progress(0.5 * (duration + min(t, duration))))


def render_swim(
    params: FishParams | None = None,
    gait: str = "forward",
    duration: float = 10.0,
    out_path="robofish.mp4",
    *,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    camera="tracking",
    path_ned=None,
    trail: bool = True,
    overwrite: bool = True,
    progress: Callable[[float], None] | None = None,
    record_every: int = 10,
    show_hydro: bool = False,
) -> dict:
    """Swim open loop from rest with the hydrodynamics installed and write an mp4.

    One run of ``robofish_mj.openloop.simulate``, then its record replayed
    (:func:`record_video`): the frames are the returned trajectory's states. An
    ``out_path`` ending in .png writes the last state only.

    Args:
        params: the fish (default DEFAULT).
        gait: "forward", "ccw", "cw", "paper" or "none".
        duration: simulated time (s), 0 < duration <= 3600.
        out_path: .mp4 (video) or .png (last frame).
        fps, width, height, camera, path_ned, trail, overwrite, progress, show_hydro: as :func:`record_video`
            (``progress``: the bar's first half follows the simulation, the second the frames).
        record_every: physics steps per recorded sample (a frame shows the nearest one).

    Returns:
        {"path": str, "frames": int, "duration_s": float, "fps": float,
         "final_position_ned": [x, y, z] (m), "trajectory": Trajectory of the run}.

    Raises:
        ValueError, PermissionError: bad options or output path (before simulating).
        GLUnavailableError, FFmpegNotFoundError: missing libraries or programs.
        robofish_mj.openloop.DivergenceError: the simulation blew up.
    """
    from . import model as fishmodel
    from .openloop import GAITS, simulate

    p = params or DEFAULT
    if gait not in GAITS:
        raise ValueError(f"gait must be one of {', '.join(GAITS)}; got {gait!r}")
    duration = check_range("duration", duration, 0.0, 3600.0, lo_open=True, unit="s")
    still = str(out_path).lower().endswith(IMAGE_SUFFIXES)
    out = check_output_path(out_path, force=overwrite, suffixes=VIDEO_SUFFIXES + IMAGE_SUFFIXES)
    if not still:
        ensure_ffmpeg()
    m = fishmodel.load(p)
    # the renderer first: a missing GL library is reported before the swim is simulated
    with FrameRenderer(m, width=width, height=height, camera=camera, show_hydro=show_hydro) as fr:
        sim_progress, frame_progress = _two_stages(progress, duration)
        traj = simulate(p, gait=gait, duration=duration, record_every=record_every, progress=sim_progress)
        if still:
            import mediapy

            d = pose(m, mujoco.MjData(m), traj.qpos[-1], traj.t[-1])
            with write_atomic(out) as tmp:
                mediapy.write_image(tmp, fr.render(d, path_ned=path_ned))
            frames = 1
        else:
            frames = record_video(m, traj, out, duration=duration, fps=fps, path_ned=path_ned, trail=trail,
                                  overwrite=True, progress=frame_progress, renderer=fr)
    return {
        "path": str(out),
        "frames": frames,
        "duration_s": duration,
        "fps": fps,
        "final_position_ned": traj.position_ned[-1].tolist(),
        "trajectory": traj,
    }


def render_track(
    path,
    out_path,
    *,
    duration: float | None = None,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    camera="tracking",
    overwrite: bool = True,
    progress: Callable[[float], None] | None = None,
    show_hydro: bool = False,
    params: FishParams | None = None,
    guidance: str | None = None,
    record_every: int = 10,
) -> dict:
    """Track a path closed loop (``robofish_mj.experiments.run_track``) and write an mp4 of it.

    One run, then its record replayed (:func:`record_video`): the video shows exactly the
    tracking whose RMSE is returned. The reference path is drawn as an overlay, the fish's
    trail behind it.

    Args:
        path: "p1", "p2", a CSV file or a ``robofish_mj.control.paths.Path``.
        out_path: the .mp4 to write (atomically).
        duration: simulated seconds (default: the path's).
        fps, width, height, camera, overwrite, progress, show_hydro: as :func:`record_video`
            (``progress``: the bar's first half follows the simulation, the second the frames).
        params: the fish (default DEFAULT). guidance: as for ``run_track`` (default "ours").
        record_every: physics steps per recorded sample.

    Returns:
        {"path": str, "frames": int, "duration_s": float, "fps": float, "track": TrackResult}.
    """
    from .experiments import run_track
    from .control.paths import get_path

    pth = get_path(path)
    dur = pth.duration if duration is None else check_range("duration", duration, 0.0, 3600.0, lo_open=True, unit="s")
    out = check_output_path(out_path, force=overwrite, suffixes=VIDEO_SUFFIXES)
    ensure_ffmpeg()
    reference = pth.position(np.linspace(0.0, dur, 400))
    from . import model as fishmodel

    m = fishmodel.load((params or DEFAULT).replace(gait__ramp_time=0.0))
    with FrameRenderer(m, width=width, height=height, camera=camera, show_hydro=show_hydro) as fr:
        sim_progress, frame_progress = _two_stages(progress, dur)
        result = run_track(pth, duration=dur, params=params, guidance=guidance, record_every=record_every,
                           progress=sim_progress)
        frames = record_video(m, result.trajectory, out, duration=dur, fps=fps, path_ned=reference, trail=True,
                              overwrite=True, progress=frame_progress, renderer=fr)
    return {"path": str(out), "frames": frames, "duration_s": dur, "fps": fps, "track": result}
