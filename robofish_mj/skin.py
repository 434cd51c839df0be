"""The robofish's visual skin: a carp-shaped body cut per link, its fins and eyes.

Physics-inert by construction: every geom added here is in ``SKIN_GROUP``,
``contype = conaffinity = 0``, ``fluidshape = none`` and massless, on bodies
whose inertials the MJCF states explicitly (so MuJoCo never derives mass or
inertia from geoms); the step is bit-identical with and without the skin
(``tests/test_skin.py``). The physics geometry (hull ellipsoids, fin plate,
ballasts) moves to ``HYDRO_GROUP``, hidden unless a renderer asks for it
(``FrameRenderer(show_hydro=True)``, ``robofish render --show-hydro``).

Shape: one smooth body of revolution with elliptic cross-sections, from the nose
to the caudal base (the fin joint), then cut at the tail joints. Its length
comes from ``params.geometry.link_lengths`` and its depth and width from the
hull ellipsoids (``hull_half_heights``, ``hull_half_widths``), so fitted link
lengths reshape the skin too. The outline's proportions are a common carp's
(:class:`CarpOutline` says which number comes from where). Each piece ends in
a half-ellipsoid cap about its joint's axis that is invariant under the joint's
yaw rotation, so the pieces meet without gaps however the tail bends.

Frames: each piece is built in the straight fish's head frame (x forward,
y port, z up, m) and shifted into its own body's frame (origin at its joint).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .params import DEFAULT, FishParams

__all__ = ["CarpOutline", "CARP", "HYDRO_GROUP", "SKIN_GROUP", "add", "body_section", "sand_texture", "skin_texture"]

SKIN_GROUP = 2  # visible by default (menagerie's "visual" group)
HYDRO_GROUP = 3  # the physics geometry: hidden by default, shown on request
# Mesh density. On llvmpipe the skin's cost is mostly per triangle, not per pixel (the fish covers
# ~6 000 pixels of a 640x480 frame, yet at 160x120 it costs 0.6x as much): these are about half the
# triangles of a smooth-looking skin, still smooth in the close "portrait" view (benchmarks/README.md).
_RING = 20  # vertices around a cross-section
_STATION_M = 0.005  # spacing of cross-sections along the body (m)
_CAP_RINGS = 4  # rings of each joint cap
_FIN_ROWS = {"dorsal": 16, "anal": 8, "paired": 8, "caudal": 25}  # outline rows of each fin's plate
_EYE_SEGMENTS = (12, 3)  # an eye's dome: segments around, rings from its pole to its rim
_TEXTURE_PX = (256, 128)  # skin texture, along the body x around it (pixels)


@dataclass(frozen=True)
class CarpOutline:
    """Side-view proportions of a common carp (Cyprinus carpio), relative to the robot's own sizes.

    Coordinates along the body are xi = distance from the nose / body length
    (nose to caudal base, i.e. links 1-4); depths are fractions of the maximum
    depth. Sources: FishBase's species summary of *Cyprinus carpio*
    (https://fishbase.se/summary/Cyprinus-carpio.html, "Morphology": fusiform,
    laterally compressed body, body depth 1:3.2-4.8 in standard length, caudal fin
    deeply emarginate; colours: brownish-green back, golden flanks, yellowish
    belly) and the body measurements of farmed common carp by Mohammed, Fadhil and
    Aytekin, "Some phenotypic parameters of marketable common carp ... in Kirkuk
    province of Iraq", Selcuk J. Agric. Food Sci.
    (http://sjafs.selcuk.edu.tr/sjafs/article/view/1119; total length 45.8 cm,
    fork length 38.0 cm, body depth 14.4 cm). The outline itself is a closed-form
    smooth profile (a NACA 4-digit thickness law with a peduncle), not a digitised
    silhouette; values marked "by eye" are chosen to resemble a carp's side view
    and are not measured. The robot's own hull sets the scale: its tallest section
    (54 mm of 200 mm, 0.27 of the total length) lies between the wild carp above
    (depth >= 1/4.8 of the standard length) and the farmed one (0.31 of the total).
    """

    # xi of the deepest section: a carp is deepest just ahead of the dorsal fin. By eye (0.3-0.4).
    deepest_at: float = 0.36
    # Caudal-peduncle depth / maximum depth. By eye (carp peduncle ~ 0.4 of the body depth).
    peduncle_depth: float = 0.36
    # Back arched, belly flatter: centre-line rise / half the maximum depth at mid-body. By eye.
    back_arch: float = 0.12
    # Width / depth of the section at the nose and at the caudal base ("compressed", FishBase).
    width_ratio_nose: float = 0.8
    width_ratio_tail: float = 0.35
    # Depth of the caudal fork / fin length: (TL - FL) / TL = 0.17 of a 0.2 m fish = 34 mm of the
    # 63 mm fin (Mohammed et al.), i.e. 0.54.
    fork_depth: float = 0.54
    # Lobe tips above and below the axis / half the fin plate's span. By eye (lobes reach past the plate).
    lobe_span: float = 1.1
    # Dorsal fin base (xi from, to) and height / maximum depth: carp's long dorsal (17-22 rays),
    # outline concave behind a tall front. By eye.
    dorsal: tuple = (0.40, 0.80, 0.36)
    # Anal fin base (xi from, to) and height / maximum depth. By eye.
    anal: tuple = (0.72, 0.84, 0.32)
    # Pectoral and pelvic fins: xi of the root, length / maximum depth. By eye.
    pectoral: tuple = (0.25, 0.55)
    pelvic: tuple = (0.50, 0.40)
    # Eye: xi of the centre, diameter / maximum depth (a carp's eye is small). By eye.
    eye: tuple = (0.085, 0.13)
    # Fin thickness (m): visual only.
    fin_thickness: float = 0.0008


CARP = CarpOutline()


def _naca(s: np.ndarray) -> np.ndarray:
    """NACA 4-digit thickness law normalised to a maximum of 1 (at s = 0.3), s in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    y = 0.2969 * np.sqrt(s) - 0.1260 * s - 0.3516 * s**2 + 0.2843 * s**3 - 0.1015 * s**4
    return y / 0.10015


def body_section(xi, *, depth_m: float, width_m: float, outline: CarpOutline = CARP):
    """Elliptic cross-section of the carp body at xi (0 nose .. 1 caudal base).

    Args:
        xi: positions along the body, any shape.
        depth_m, width_m: maximum depth and width of the body (m).
        outline: the carp's proportions.

    Returns:
        (centre_z, half_width, half_height), each like xi (m); the section is the
        ellipse (y / half_width)^2 + ((z - centre_z) / half_height)^2 = 1.
    """
    xi = np.clip(np.asarray(xi, dtype=float), 0.0, 1.0)
    # the blunt-nosed NACA law, stretched so its maximum sits at deepest_at
    k = math.log(0.3) / math.log(outline.deepest_at)
    f = _naca(xi**k)
    p = outline.peduncle_depth
    tail = xi**6
    h = 0.5 * depth_m * (f * (1.0 - tail) + p * tail)
    ratio = outline.width_ratio_nose + (outline.width_ratio_tail - outline.width_ratio_nose) * xi
    w = np.minimum(h * ratio, 0.5 * width_m * np.maximum(f, p))
    zc = 0.5 * depth_m * outline.back_arch * np.sin(np.pi * xi) ** 1.5 - 0.05 * depth_m * (1.0 - xi) ** 6
    return zc, w, h


# --- meshes -------------------------------------------------------------------------------------
class _Mesh:
    """Vertices (n, 3), faces (m, 3) and texture coordinates (n, 2) being assembled."""

    def __init__(self) -> None:
        self.verts: list[np.ndarray] = []
        self.faces: list[np.ndarray] = []
        self.uv: list[np.ndarray] = []
        self.n = 0

    def add(self, verts: np.ndarray, faces: np.ndarray, uv: np.ndarray | None = None) -> None:
        self.verts.append(np.asarray(verts, float))
        self.faces.append(np.asarray(faces, int) + self.n)
        self.uv.append(np.zeros((len(verts), 2)) if uv is None else np.asarray(uv, float))
        self.n += len(verts)

    def arrays(self):
        return np.concatenate(self.verts), np.concatenate(self.faces), np.concatenate(self.uv)


def _tube(rings: np.ndarray, u: np.ndarray, front_apex: np.ndarray, back_apex: np.ndarray):
    """Closed tube through elliptic rings, closed by an apex point at each end.

    Args:
        rings: (k, 4) of (x, centre_z, half_width, half_height) (m), ordered nose to tail.
        u: (k,) texture coordinate along the body of each ring.
        front_apex, back_apex: (3,) end points (m).

    Returns:
        vertices (k (RING + 1) + 2, 3), faces (counter-clockwise seen from outside), uv.
    """
    k = len(rings)
    phi = -0.5 * np.pi + 2.0 * np.pi * np.arange(_RING + 1) / _RING  # seam along the belly
    x, zc, w, h = (rings[:, i : i + 1] for i in range(4))
    verts = np.stack(
        [np.broadcast_to(x, (k, _RING + 1)), w * np.cos(phi), zc + h * np.sin(phi)], axis=-1
    ).reshape(-1, 3)
    uv = np.stack(
        [np.broadcast_to(u[:, None], (k, _RING + 1)), np.broadcast_to(np.arange(_RING + 1) / _RING, (k, _RING + 1))],
        axis=-1,
    ).reshape(-1, 2)
    idx = np.arange(k * (_RING + 1)).reshape(k, _RING + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[:-1, 1:], idx[1:, 1:]
    faces = [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([b, d, c], -1).reshape(-1, 3)]
    fa, ba = k * (_RING + 1), k * (_RING + 1) + 1
    j = np.arange(_RING)
    faces.append(np.stack([np.full(_RING, fa), idx[0, j], idx[0, j + 1]], -1))
    faces.append(np.stack([np.full(_RING, ba), idx[-1, j + 1], idx[-1, j]], -1))
    verts = np.vstack([verts, front_apex, back_apex])
    uv = np.vstack([uv, [[u[0], 0.5], [u[-1], 0.5]]])
    return verts, np.concatenate(faces), uv


def _cap(x_joint: float, section, forward: bool) -> np.ndarray:
    """Rings (CAP_RINGS, 4) of a half-ellipsoid cap about a joint's z axis, joint end first.

    The cap's solid is (dx^2 + y^2) / w^2 + (z - zc)^2 / h^2 <= 1 with the joint's
    section (zc, w, h): a yaw rotation about the joint maps it onto itself.
    """
    zc, w, h = section
    beta = np.linspace(0.0, 0.5 * np.pi, _CAP_RINGS + 1)[1:-1]
    sign = 1.0 if forward else -1.0
    return np.column_stack([x_joint + sign * w * np.sin(beta), np.full_like(beta, zc), w * np.cos(beta), h * np.cos(beta)])


def _slab(rows: np.ndarray, thickness: float, frame: np.ndarray, origin) -> tuple:
    """A thin plate of a 2-D outline, rows (r, 3) of (s, q_lo, q_hi), thickness (m) along n.

    The outline is the union of segments q_lo..q_hi at each s (s increasing);
    ``frame`` (3, 3) has the world directions of s, q, n as columns, ``origin`` (3,)
    is the world point of s = q = n = 0.

    Returns:
        vertices (4 r, 3) and faces (outward, counter-clockwise).
    """
    r = len(rows)
    s, lo, hi = rows[:, 0], rows[:, 1], np.maximum(rows[:, 2], rows[:, 1] + 1e-5)
    t = 0.5 * thickness
    local = np.stack(
        [np.column_stack([s, lo, np.full(r, t)]), np.column_stack([s, hi, np.full(r, t)]),
         np.column_stack([s, lo, np.full(r, -t)]), np.column_stack([s, hi, np.full(r, -t)])],
        axis=1,
    ).reshape(-1, 3)  # per row: A+, B+, A-, B-
    verts = local @ frame.T + np.asarray(origin, float)
    i = 4 * np.arange(r - 1)
    ap, bp, am, bm = i, i + 1, i + 2, i + 3
    ap1, bp1, am1, bm1 = i + 4, i + 5, i + 6, i + 7
    faces = [
        np.stack([ap, ap1, bp], -1), np.stack([ap1, bp1, bp], -1),  # +n side
        np.stack([am, bm, am1], -1), np.stack([am1, bm, bm1], -1),  # -n side
        np.stack([ap, am, ap1], -1), np.stack([am, am1, ap1], -1),  # q_lo edge
        np.stack([bp, bp1, bm], -1), np.stack([bm, bp1, bm1], -1),  # q_hi edge
        np.array([[0, 1, 2], [1, 3, 2]]),  # first row
        np.array([[4 * r - 4, 4 * r - 2, 4 * r - 3], [4 * r - 3, 4 * r - 2, 4 * r - 1]]),  # last row
    ]
    faces = np.concatenate(faces)
    if np.linalg.det(frame) < 0:
        faces = faces[:, ::-1]
    return verts, faces


def skin_texture(width: int = _TEXTURE_PX[0], height: int = _TEXTURE_PX[1]) -> np.ndarray:
    """RGB skin texture (height, width, 3) uint8: u along the body (nose left), v around from the belly.

    A common carp's colours (brownish-green back shading to golden flanks and a
    yellowish belly, FishBase) with large scales (33-39 along the lateral line)
    behind the gill cover and a lateral line.
    """
    u = ((np.arange(width) + 0.5) / width).astype(np.float32)
    v = ((np.arange(height) + 0.5) / height).astype(np.float32)
    uu, vv = np.meshgrid(u, v)
    up = -np.cos(2.0 * np.pi * vv)  # +1 on the back (v = 0.5), -1 on the belly
    back = np.array([0.36, 0.30, 0.14])
    flank = np.array([0.86, 0.62, 0.24])
    belly = np.array([0.95, 0.88, 0.66])
    t_back = np.clip((up - 0.2) / 0.75, 0.0, 1.0)[..., None] ** 0.7
    t_belly = np.clip((-up - 0.3) / 0.7, 0.0, 1.0)[..., None]
    rgb = flank * (1 - t_back) + back * t_back
    rgb = rgb * (1 - t_belly) + belly * t_belly
    # scales: staggered rows; each scale lighter at its exposed centre, a soft darker rear rim
    n_along, n_around = 36, 30
    su = (uu - 0.25) / 0.75 * n_along
    sv = vv * n_around
    row = np.floor(sv)
    su = su + 0.5 * (row % 2)
    fu, fv = su - np.floor(su), sv - row
    rim = np.sqrt(((fu - 0.3) / 0.8) ** 2 + ((fv - 0.5) / 0.65) ** 2)
    shade = 1.04 - 0.12 * np.clip((rim - 0.5) / 0.35, 0.0, 1.0) ** 2
    scaled = uu > 0.25
    rgb = np.where(scaled[..., None], rgb * shade[..., None], rgb)
    # gill cover: an arc bowed backwards on each flank; the lateral line along each flank
    side = np.minimum(np.abs(vv - 0.25), np.abs(vv - 0.75))  # 0 at mid-flank (port v = 0.25, starboard 0.75)
    gill = (np.abs(uu - (0.19 + 0.05 * np.cos(np.pi * np.clip(side / 0.22, 0, 1)))) < 0.005) & (side < 0.2)
    lateral = (side < 0.004) & scaled
    rgb = np.where(gill[..., None], rgb * 0.55, rgb)
    rgb = np.where(lateral[..., None], rgb * 0.75, rgb)
    return (np.clip(rgb, 0.0, 1.0) * 255).astype(np.uint8)


def sand_texture(size: int = 128, seed: int = 7) -> np.ndarray:
    """RGB sand texture (size, size, 3) uint8, tileable: wave ripples over fine grain."""
    rng = np.random.default_rng(seed)
    t = np.arange(size, dtype=np.float32) / size
    x, y = np.meshgrid(t, t)
    # ripples: integer frequencies keep the texture tileable; a slow wobble bends their crests
    wobble = 0.45 * np.sin(2 * np.pi * (y + x)) + 0.25 * np.sin(2 * np.pi * (3 * y - x)) + 0.1 * np.sin(2 * np.pi * 5 * y)
    ripple = 0.5 + 0.5 * np.sin(2 * np.pi * (4 * x + wobble)) ** 3
    ripple *= 0.6 + 0.4 * np.sin(2 * np.pi * (2 * y + 0.3 * np.sin(2 * np.pi * x))) ** 2  # crests fade in and out
    grain = rng.random((size, size), dtype=np.float32)
    light = 0.72 + 0.3 * ripple + 0.12 * (grain - 0.5)
    base = np.array([0.70, 0.63, 0.47], dtype=np.float32)
    return (np.clip(light[..., None] * base, 0.0, 1.0) * 255).astype(np.uint8)


@functools.cache
def _texture(kind: str) -> np.ndarray:
    """The default skin or sand texture, made once per process (they do not depend on params); read-only."""
    img = skin_texture() if kind == "skin" else sand_texture()
    img.flags.writeable = False
    return img


def _set_texture(tex, img: np.ndarray) -> None:
    """Fill a 2-D MjSpec texture with an RGB image (height, width, 3) uint8."""
    import mujoco

    tex.type = mujoco.mjtTexture.mjTEXTURE_2D
    tex.builtin = mujoco.mjtBuiltin.mjBUILTIN_NONE
    tex.width, tex.height, tex.nchannel = img.shape[1], img.shape[0], 3
    tex.data = img.tobytes()


@dataclass(frozen=True)
class _Layout:
    """Where the links sit along the straight fish (head frame, m)."""

    x_nose: float
    joints: tuple  # x of joints 2, 3, 4 and the fin joint
    length: float  # nose to caudal base (m)
    depth: float
    width: float
    outline: CarpOutline

    def xi(self, x):
        return (self.x_nose - np.asarray(x, float)) / self.length

    def x(self, xi):
        return self.x_nose - np.asarray(xi, float) * self.length

    def section(self, x):
        """(centre_z, half_width, half_height) of the body at head-frame x (m), see :func:`body_section`."""
        return body_section(self.xi(x), depth_m=self.depth, width_m=self.width, outline=self.outline)


def _layout(p: FishParams, outline: CarpOutline = CARP) -> _Layout:
    g = p.geometry
    lengths = g.link_lengths
    joints = [-lengths[0] / 2]
    for li in lengths[1:4]:
        joints.append(joints[-1] - li)
    return _Layout(
        x_nose=lengths[0] / 2,
        joints=tuple(joints),
        length=float(sum(lengths[:4])),
        depth=2.0 * max(g.hull_half_heights),
        width=2.0 * max(g.hull_half_widths),
        outline=outline,
    )


def _body_piece(lay: _Layout, i: int):
    """Mesh of hull piece i (0 head .. 3 link4) in the head frame, with joint caps.

    Returns:
        vertices (n, 3), faces (m, 3), texture coordinates (n, 2), unit normals (n, 3).
    """
    sec = lay.section
    front = lay.x_nose if i == 0 else lay.joints[i - 1]
    back = lay.joints[i]
    n = max(int(math.ceil((front - back) / _STATION_M)), 3)
    xs = np.linspace(front, back, n + 1)
    if i == 0:  # the nose: stations crowd towards the tip, where the section grows like sqrt(xi)
        near = front - (front - back) * np.geomspace(2e-4, 0.04, 6)
        xs = np.concatenate([near, xs[xs < near[-1] - 0.5 * _STATION_M]])
    section = np.column_stack([xs, *sec(xs)])
    eps = 1e-5
    slope = (np.column_stack(sec(xs + eps)) - np.column_stack(sec(xs - eps))) / (2 * eps)  # d(zc, w, h)/dx
    caps = []  # (rings, joint x, joint section)
    if i > 0:
        caps.append((_cap(front, [float(v) for v in sec(front)], forward=True)[::-1], front))
    caps.append((_cap(back, [float(v) for v in sec(back)], forward=False), back))
    rings = np.concatenate(([caps[0][0]] if i > 0 else []) + [section, caps[-1][0]])
    u = np.clip(lay.xi(rings[:, 0]), 0.0, 1.0)
    fz = float(sec(front)[0])
    front_apex = [lay.x_nose, 0.0, fz] if i == 0 else [front + float(sec(front)[1]), 0.0, fz]
    bz, bw = (float(v) for v in sec(back)[:2])
    verts, faces, uv = _tube(rings, u, np.array(front_apex), np.array([back - bw, 0.0, bz]))

    # normals: the body surface's own on the tube, the ellipsoid's on the caps (no dark seams at joints)
    k = len(rings)
    grid = verts[:-2].reshape(k, _RING + 1, 3)
    phi = -0.5 * np.pi + 2.0 * np.pi * np.arange(_RING + 1) / _RING
    sp, cp = np.sin(phi)[None, :], np.cos(phi)[None, :]
    normals = np.empty_like(grid)
    n_front = len(caps[0][0]) if i > 0 else 0
    tube = slice(n_front, n_front + len(section))
    zc, w, h = (section[:, j][:, None] for j in (1, 2, 3))
    dzc, dw, dh = (slope[:, j][:, None] for j in range(3))
    # (dP/dphi) x (dP/dx) for P = (x, w cos phi, zc + h sin phi): outward
    shape = (len(section), _RING + 1)
    normals[tube] = np.stack(
        [-w * sp * (dzc + dh * sp) - h * dw * cp**2, np.broadcast_to(h * cp, shape), np.broadcast_to(w * sp, shape)],
        axis=-1,
    )
    for rows, xj in caps:
        zcj, wj, hj = (float(v) for v in sec(xj))
        where = slice(0, n_front) if xj == front and i > 0 else slice(n_front + len(section), k)
        g = grid[where]
        normals[where] = np.stack([(g[..., 0] - xj) / wj**2, g[..., 1] / wj**2, (g[..., 2] - zcj) / hj**2], axis=-1)
    normals = normals.reshape(-1, 3)
    normals = np.vstack([normals, [[1.0, 0, 0], [-1.0, 0, 0]]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return verts, faces, uv, normals


def _median_fin_rows(lay: _Layout, outline: CarpOutline) -> list:
    """Outlines of the dorsal and anal fins in the head frame's x-z plane: rows (r, 3) of (x, z_lo, z_hi)."""
    sec = lay.section
    out = []
    # dorsal: tall front ray, outline concave behind it; rooted inside the back
    a, b, hgt = outline.dorsal
    x0, x1 = float(lay.x(b)), float(lay.x(a))  # rows from the rear end forward (s = x increasing)
    x = np.linspace(x0, x1, _FIN_ROWS["dorsal"])
    t = (x - x0) / (x1 - x0)  # 0 rear, 1 front
    height = lay.depth * hgt * (0.16 + 0.84 * t**2.5) * np.where(t > 0.9, np.sqrt(np.clip((1.0 - t) / 0.1, 0.05, 1.0)), 1.0)
    zc, _, h = sec(x)
    base = zc + 0.75 * h
    out.append(np.column_stack([x, base, base + 0.25 * h + height]))
    # anal: short, hanging below the belly
    a, b, hgt = outline.anal
    x0, x1 = float(lay.x(b)), float(lay.x(a))
    x = np.linspace(x0, x1, _FIN_ROWS["anal"])
    t = (x - x0) / (x1 - x0)
    height = lay.depth * hgt * (0.25 + 0.75 * t**1.5) * np.where(t > 0.85, np.sqrt(np.clip((1.0 - t) / 0.15, 0.05, 1.0)), 1.0)
    zc, _, h = sec(x)
    base = zc - 0.75 * h
    out.append(np.column_stack([x, base - 0.25 * h - height, base]))
    return out


def _split_rows(rows: np.ndarray, x_lo: float, x_hi: float):
    """The part of an outline (rows sorted by s) with x_lo <= s <= x_hi, ends interpolated; None if empty."""
    s = rows[:, 0]
    lo, hi = max(x_lo, s[0]), min(x_hi, s[-1])
    if hi - lo < 1e-4:
        return None
    inner = rows[(s > lo) & (s < hi)]
    ends = [np.array([e, np.interp(e, s, rows[:, 1]), np.interp(e, s, rows[:, 2])]) for e in (lo, hi)]
    return np.vstack([ends[0], inner, ends[1]])


def _paired_fins(lay: _Layout, outline: CarpOutline) -> list:
    """Pectoral and pelvic fins, both sides, as (vertices, faces, root x) in the head frame."""
    sec = lay.section
    out = []
    # (xi of the root, length / depth), droop and spread of the fin's axis, root depth below the centre line / h
    for (xi_root, length), droop, spread, low in ((outline.pectoral, 0.3, 0.9, 0.55), (outline.pelvic, 0.4, 0.55, 0.8)):
        x = float(lay.x(xi_root))
        zc, w, h = (float(v) for v in sec(x))
        chord_len = length * lay.depth
        root_z = zc - low * h
        for side in (1.0, -1.0):
            root_y = side * w * math.sqrt(max(1.0 - ((root_z - zc) / h) ** 2, 0.0)) * 0.85
            # s along the fin (back, out and down), q across it, n its normal
            sdir = np.array([-1.0, side * spread, -droop])
            sdir /= np.linalg.norm(sdir)
            qdir = np.array([0.4, side * 0.5, 1.0])
            qdir -= sdir * (qdir @ sdir)
            qdir /= np.linalg.norm(qdir)
            ndir = np.cross(sdir, qdir)
            s = np.linspace(0.0, chord_len, _FIN_ROWS["paired"])
            t = s / chord_len
            # a fan: narrow at the root, widest two thirds out, rounded tip
            half = 0.42 * chord_len * (0.12 + t**0.7) * np.sqrt(np.clip(1.0 - t**3, 0.0, 1.0)) + 1e-4
            rows = np.column_stack([s, -0.45 * half, half])
            verts, faces = _slab(rows, outline.fin_thickness, np.column_stack([sdir, qdir, ndir]), [x, root_y, root_z])
            out.append((verts, faces, x))
    return out


def _dome(centre: np.ndarray, radius: float, axis: np.ndarray):
    """A low-poly spherical dome about ``axis`` (unit), a little more than a hemisphere, closed at its rim.

    Stands in for a sphere that is half inside the head (an eye): only the outer side shows, and
    MuJoCo draws a sphere with its ``quality`` facets (28 x 16 by default) however small it is.

    Returns:
        vertices (n, 3), faces (outward, counter-clockwise) and unit normals (n, 3) (m).
    """
    around, rings = _EYE_SEGMENTS
    e1 = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    polar = np.linspace(0.0, 0.6 * np.pi, rings + 1)[1:]  # down to 108 deg from the pole
    az = 2.0 * np.pi * np.arange(around) / around
    dirs = (np.cos(polar)[:, None, None] * axis
            + np.sin(polar)[:, None, None] * (np.cos(az)[None, :, None] * e1 + np.sin(az)[None, :, None] * e2))
    dirs = np.vstack([axis[None], dirs.reshape(-1, 3), -axis[None]])  # pole, rings, inner point
    verts = centre + radius * dirs
    verts[-1] = centre  # the rim is closed by a fan to the centre, inside the head
    j, j1 = np.arange(around), (np.arange(around) + 1) % around
    ring = lambda k: 1 + k * around  # noqa: E731 - first vertex of ring k
    faces = [np.stack([np.zeros(around, int), ring(0) + j, ring(0) + j1], -1)]
    for k in range(rings - 1):
        a, b, c, d = ring(k) + j, ring(k) + j1, ring(k + 1) + j, ring(k + 1) + j1
        faces += [np.stack([a, c, b], -1), np.stack([b, c, d], -1)]
    last = len(verts) - 1
    faces.append(np.stack([np.full(around, last), ring(rings - 1) + j1, ring(rings - 1) + j], -1))
    faces = np.concatenate(faces)
    # counter-clockwise seen from outside: flip if the first face's normal points inwards
    a, b, c = verts[faces[0]]
    if np.cross(b - a, c - a) @ (a - centre) < 0:
        faces = faces[:, ::-1]
    return verts, faces, dirs


def _caudal_fin(lay: _Layout, p: FishParams, outline: CarpOutline):
    """Forked caudal fin over the fin plate, (vertices, faces) in the fin body's frame."""
    length = p.geometry.link_lengths[4]
    tip = outline.lobe_span * 0.5 * p.fin.span
    zc, _, h = (float(v) for v in lay.section(lay.x(1.0)))
    root = 0.9 * h
    notch = outline.fork_depth * length
    z = np.linspace(-tip, tip, _FIN_ROWS["caudal"])
    t = np.abs(z) / tip
    # trailing edge: from the notch out to the lobe tips, concave like a carp's deeply forked tail
    x_te = -(notch + (length - notch) * t**1.6)
    # leading edge: the peduncle, then the lobes' outer edges sweeping back to the tips
    outer = np.clip((np.abs(z) - root) / (tip - root), 0.0, 1.0)
    x_le = 0.006 - 0.9 * length * outer**1.7
    x_le = np.maximum(x_le, x_te + 0.08 * length * (1.0 - t) + 0.002)
    rows = np.column_stack([z + zc * (1 - t), x_te, np.maximum(x_le, x_te + 1e-4)])
    frame = np.array([[0, 0, 1.0], [1.0, 0, 0], [0, 1.0, 0]]).T  # s = z, q = x, n = y
    return _slab(rows, outline.fin_thickness, frame, [0, 0, 0])


def _add_mesh_geom(spec, body, name: str, verts, faces, uv, material: str, offset, normals=None) -> None:
    import mujoco

    mesh = spec.add_mesh(name=name)
    mesh.uservert = (np.asarray(verts) - np.asarray(offset)).ravel().tolist()
    mesh.userface = np.asarray(faces).ravel().tolist()
    if uv is not None:
        mesh.usertexcoord = np.asarray(uv).ravel().tolist()
    if normals is not None:
        mesh.usernormal = np.asarray(normals).ravel().tolist()
    _inert(body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, material=material))


def _inert(geom) -> None:
    """Make a geom visual only: no contacts, no fluid forces, no mass (SKIN_GROUP)."""
    geom.group = SKIN_GROUP
    geom.contype = 0
    geom.conaffinity = 0
    geom.fluid_ellipsoid = 0
    geom.mass = 0.0
    geom.density = 0.0


def add(spec, params: FishParams | None = None, *, bodies, hidden, outline: CarpOutline = CARP) -> None:
    """Add the skin to a robofish ``mujoco.MjSpec`` (in place) and hide the physics geometry.

    Args:
        spec: the spec ``robofish_mj.model.load`` builds, parameters already applied.
        params: the fish (default DEFAULT): link lengths and hull sizes shape the skin.
        bodies: names of the head, links 2-4 and the fin body, (5,).
        hidden: names of the geoms to move to ``HYDRO_GROUP``.
        outline: the carp's proportions.

    A texture named "sand" (scene.xml's floor) is replaced by :func:`sand_texture`.

    Raises:
        ValueError: a body in ``bodies`` declares no explicit inertial (the skin
            would then change its mass).
    """
    import mujoco

    p = params or DEFAULT
    lay = _layout(p, outline)
    handles = [spec.body(name) for name in bodies]
    for name, body in zip(bodies, handles):
        if body is None or not body.explicitinertial:
            raise ValueError(f"body {name!r} must exist and state its inertial explicitly so that the skin is massless")
    for name in hidden:
        spec.geom(name).group = HYDRO_GROUP

    _set_texture(spec.add_texture(name="carp_skin"), _texture("skin"))
    sand = spec.texture("sand")  # scene.xml's floor
    if sand is not None:
        _set_texture(sand, _texture("sand"))
    skin = spec.add_material(name="carp_skin", specular=0.5, shininess=0.6, emission=0.15)
    skin.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "carp_skin"
    # opaque: translucent fins hardly showed (max 21/255 on a fin pixel) yet MuJoCo sorts and blends them
    spec.add_material(name="carp_fin", rgba=[0.80, 0.42, 0.20, 1.0], specular=0.3, shininess=0.4)
    spec.add_material(name="carp_eye", rgba=[0.78, 0.62, 0.25, 1.0], specular=0.8, shininess=0.9)
    spec.add_material(name="carp_pupil", rgba=[0.02, 0.02, 0.03, 1.0], specular=1.0, shininess=1.0)

    origins = [0.0, *lay.joints]  # x of each body's frame origin in the straight head frame
    for i in range(4):
        verts, faces, uv, normals = _body_piece(lay, i)
        _add_mesh_geom(spec, handles[i], f"skin_{bodies[i]}", verts, faces, uv, "carp_skin", [origins[i], 0, 0], normals)

    # fins: each piece on the link it sits over, the median fins cut at the joints
    frame = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]).T  # s = x, q = z, n = -y
    cuts = [lay.x_nose + 1.0, *lay.joints]
    per_link: list[list] = [[] for _ in range(4)]
    for rows in _median_fin_rows(lay, outline):
        for i in range(4):
            part = _split_rows(rows, cuts[i + 1], cuts[i])
            if part is not None:
                per_link[i].append(_slab(part, outline.fin_thickness, frame, [0.0, 0.0, 0.0]))
    for verts, faces, root_x in _paired_fins(lay, outline):
        i = int(np.searchsorted(-np.asarray(lay.joints), -root_x))
        per_link[i].append((verts, faces))
    for i, parts in enumerate(per_link):
        if parts:
            mesh = _Mesh()
            for v, f in parts:
                mesh.add(v, f)
            v, f, _ = mesh.arrays()
            _add_mesh_geom(spec, handles[i], f"fins_{bodies[i]}", v, f, None, "carp_fin", [origins[i], 0, 0])
    v, f = _caudal_fin(lay, p, outline)
    _add_mesh_geom(spec, handles[4], "skin_caudal_fin", v, f, None, "carp_fin", [0, 0, 0])

    # eyes: a golden iris and a black pupil on each side of the head
    xi_eye, diameter = outline.eye
    x = float(lay.x(xi_eye))
    zc, w, h = (float(v) for v in lay.section(x))
    r = 0.5 * diameter * lay.depth
    ez = zc + 0.3 * h
    ey = w * math.sqrt(1.0 - 0.09) - 0.45 * r
    # both eyes' irises in one mesh, both pupils in another (one draw call per material)
    iris, pupil = _Mesh(), _Mesh()
    iris_n, pupil_n = [], []
    for side in (1.0, -1.0):
        for mesh, normals, centre, radius in ((iris, iris_n, [x, side * ey, ez], r),
                                              (pupil, pupil_n, [x, side * (ey + 0.55 * r), ez], 0.55 * r)):
            v, f, n = _dome(np.array(centre), radius, np.array([0.0, side, 0.0]))
            mesh.add(v, f)
            normals.append(n)
    for mesh, normals, name, material in ((iris, iris_n, "skin_eyes", "carp_eye"),
                                          (pupil, pupil_n, "skin_pupils", "carp_pupil")):
        v, f, _ = mesh.arrays()
        _add_mesh_geom(spec, handles[0], name, v, f, None, material, [0, 0, 0], np.concatenate(normals))
