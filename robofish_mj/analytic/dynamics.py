"""Right-hand side of the analytic fish: tail chain + caudal fin + Fossen body.

State y (20,) = [theta_2..theta_5 (rad), their rates (rad/s),
eta = x, y, z (m, NED), phi, theta, psi (rad), nu = u, v, w (m/s), p, q, r (rad/s)].

Structure (the paper's model, docs/model.md, "Overview"): the tail is a 4-DoF chain whose first
joint sits on the head (theta_1 = 0, D1) and whose base is treated as fixed
(Eq. 6's nose pivot): the body's motion does not feed back into the chain as
inertial loads (no recoil), and the chain's reactions do not act on the body.
The only coupling is the fin: its force drives the chain (corrected Eq. 8)
and, as tau_f, the rigid body (Eq. 21, D6); in the "relative" inflow mode
the body's velocity also sets the fin's inflow.

Options beyond the paper (``robofish compare`` turns them on):

* ``recoil=True``: body and tail as one Lagrangian system. Generalized
  velocities [nu (6), theta_dot (4)]; Kane's equations with the body-frame
  quasi-velocities give M(theta) [nu'; theta''] + h = Q, where the tail links'
  kinetic energy adds theta-dependent terms to the u, v, r rows and couples
  them to the chain (the Newton-Euler base reaction of the chain, -sum m_k a_k,
  and its yaw moment, is exactly what these rows carry). The tail moves in the
  body plane; w, p, q keep Fossen's straight-body M_RB. The unforced, undamped
  system conserves energy and world-frame linear momentum (tests).
* ``hull_model="ellipsoid"``: MuJoCo's ellipsoid fluid law (.ellipsoid) on the
  head and on each tail link at the link's own velocity, in place of D(nu):
  the sweeping tail links get their drag, and both models share one hull law.
* ``hull_added_mass``: the hull's added mass. ``"spheroid"`` (True): the paper's
  Eq. (15) M_A of one prolate spheroid on the rigid body. ``"links"`` (recoil
  only): Eq. (15)'s diagonal M_A per link, as MuJoCo's mass matrix carries it
  (:meth:`AnalyticFish.link_added_mass`). ``"none"`` (False): no M_A.

Fin force laws (``fin_model``), both built on robofish_mj.hydro's pure laws:

* ``"lighthill"`` (default): Lighthill's trailing-edge reactive force
  (``hydro.lighthill_reactive_force``) plus the quasi-steady lift F_J of
  Eq. (3) at the fin centre (``hydro.fin_normal_force``), scaled by
  ``params.fin.reactive_scale`` and ``lift_scale``. This is the "LJ" law the
  MuJoCo callback uses (docs/model.md, "Caudal-fin force in MuJoCo"), so ``robofish compare``
  measures the model structure, not a different force law.
* ``"paper"``: Eqs. (2)-(3), F_n = F_V + F_J along the plate normal (D4),
  with F_V's theta_ddot part moved into the mass matrix (D5):
  M_eff = M + m_a (J^T n)(n^T P J), P = diag(0, 1) for the paper's inflow
  w = [U_m, -u_f] (Eq. 6: only the lateral fin velocity; M_eff is then not symmetric: m_a n_y (J_p^T
  n) J_y) and P = I for the actual relative velocity (symmetric, positive semi-definite). The body's
  own acceleration is left out of d/dt(w.n): the hull's added mass M_A carries it.

Fin inflow (``params.fluid.inflow``, D3): ``"relative"`` = the water velocity
relative to the fin point, w = -(nu_1 + omega x r + tail velocity), the same
quantity the MuJoCo callback measures (not max(u, U_m): that choice ignores
sway and yaw at the fin); ``"fixed"`` = the paper's w = [U_m, -y_dot] in the
chain frame, U_m = ``params.fluid.inflow_speed`` (0.08 m/s), independent of
the body's speed.
"""

from __future__ import annotations

import math

import numpy as np

from .. import gait as gaitlib
from ..hydro import added_mass_table, fin_added_mass, fin_inflow, fin_normal_force, lighthill_reactive_force
from ..params import FishParams
from .body import BodyHydro, RigidBody
from .chain import _S, TailChain, link_inertials
from .ellipsoid import ellipsoid_fluid_force, ellipsoid_tow_drag, hull_ellipsoids
from .fossen import ballast_torques, coriolis_vector, gvect, rzyx, tzyx

__all__ = ["AnalyticFish", "ADDED_MASS_MODELS", "FIN_MODELS", "HULL_MODELS", "STATE_SIZE"]

FIN_MODELS = ("lighthill", "paper")
HULL_MODELS = ("fossen", "ellipsoid")
ADDED_MASS_MODELS = ("none", "spheroid", "links")
STATE_SIZE = 20
_I2 = np.eye(2)
_P_FIXED = np.diag([0.0, 1.0])
_NU_PLANAR = (0, 1, 5)  # u, v, r in the 10-vector [nu (6), theta_dot (4)]


def _cross(a, b) -> np.ndarray:
    """a x b over the last axis (broadcast), the same products and differences as np.cross (so the same
    numbers, bit for bit) without its axis bookkeeping, which took a quarter of link_added_mass's time."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack(np.broadcast_arrays(a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


class AnalyticFish:
    """The paper's fish model as an ODE y' = f(t, y) for one gait pattern at a time.

    Args:
        params: the fish (robofish_mj.params.FishParams).
        hydro: hull added mass and damping (BodyHydro); by default those of docs/model.md, "Parameters".
        fin_model: "lighthill" (LJ, as MuJoCo) or "paper" (Eqs. 2-3 with M_eff).
        lateral_force: apply the fin's lateral force F_C as body F_y and in the yaw
            moment (D6's switch). True (default) = the full fin force, as in MuJoCo;
            False = the paper's F_y = 0, N = -y_f F_F.
        ballast_offsets: (dl_x, dl_y) ballast displacements from neutral (m), held fixed.
        added_mass_coriolis: include C_A = m2c(M_A, nu) (Eq. 17, with the Munk moments);
            False keeps C_RB only.
        recoil: couple the tail to the body (default False = the paper's fixed-base
            chain). True: the planar body dofs u, v, r and the four tail angles form one
            Lagrangian system (Kane's equations with the body-frame quasi-velocities):
            M(theta) [nu'; theta''] + h(nu, theta, theta') = Q, where the tail links'
            kinetic energy 1/2 sum m_k |V_k|^2 + 1/2 I_k (r - phi_k')^2 adds
            theta-dependent mass terms to the u, v, r rows and couples them to the chain.
            Fossen's straight-body M_RB (with the tail straight) is kept; only the
            difference from the straight pose is added, so at theta = 0 the body block
            is exactly Eq. (14). w, p, q stay rigid-body (the tail moves in the body plane).
            The fin's lateral force is then always applied (lateral_force is forced True).
        hull_model: "fossen" (default): the body damping D(nu) of Eqs. (18)-(19), no drag
            on the tail links. "ellipsoid": MuJoCo's ellipsoid fluid law
            (robofish_mj.analytic.ellipsoid, the hull's ``fluidcoef``) on each hull
            ellipsoid (head, links 2-4) at its own velocity, replacing D(nu): drag,
            angular drag, Magnus lift and the added-mass velocity terms, as in MuJoCo.
        hull_added_mass: the added mass of the water around the fish, one of
            ADDED_MASS_MODELS (True = "spheroid", False = "none"):
            "spheroid" (default): the paper's Eq. (15), M_A of the equivalent prolate
            spheroid (``hydro``) on the rigid body. "links" (needs recoil=True): Eq. (15)'s
            diagonal M_A per link, from ``robofish_mj.hydro.added_mass_table`` (Lamb's
            coefficients of each hull ellipsoid, the fin plate's Eq. (2) m_a and pitch
            inertia), each at its link's centre in its link's axes: the numbers and the law
            of the MuJoCo model's mass matrix (:meth:`link_added_mass`). The body then has
            no body-level M_A, so ``added_mass_coriolis`` has nothing to act on; the
            velocity-product (Kirchhoff, C_A) terms are per link. Zero when
            ``params.fluid.added_mass`` is False, as in MuJoCo. With fin_model="paper" the
            fin's normal added mass is Eq. (2)'s F_V already and is not added again.
            "none": no M_A (MuJoCo with ``params.fluid.added_mass`` False).
        tow_drag: only with hull_model="ellipsoid": a measured straight-line tow
            coefficient c (kg/m, D = c U^2, e.g. MuJoCo's); the difference between c and
            the ellipsoid law's own straight tow drag is added as X_|u|u, so the
            analytic hull's tow curve is the measured one.
        forces: False drops the drive, fin, damping and fluid forces, leaving the
            unforced, undamped system (springs and restoring forces only) whose
            :meth:`energy` is conserved: for tests.
    """

    def __init__(
        self,
        params: FishParams,
        *,
        hydro: BodyHydro | None = None,
        fin_model: str = "lighthill",
        lateral_force: bool = True,
        ballast_offsets: tuple[float, float] = (0.0, 0.0),
        added_mass_coriolis: bool = True,
        recoil: bool = False,
        hull_model: str = "fossen",
        hull_added_mass: bool | str = True,
        tow_drag: float | None = None,
        forces: bool = True,
    ):
        if fin_model not in FIN_MODELS:
            raise ValueError(f"fin_model must be one of {', '.join(FIN_MODELS)}; got {fin_model!r}")
        if hull_model not in HULL_MODELS:
            raise ValueError(f"hull_model must be one of {', '.join(HULL_MODELS)}; got {hull_model!r}")
        added_mass = {True: "spheroid", False: "none"}.get(hull_added_mass, hull_added_mass)
        if added_mass not in ADDED_MASS_MODELS:
            raise ValueError(f"hull_added_mass must be True, False or one of {', '.join(ADDED_MASS_MODELS)}; "
                             f"got {hull_added_mass!r}")
        if added_mass == "links" and not recoil:
            raise ValueError("hull_added_mass='links' needs recoil=True: the fixed-base tail does not move the body, "
                             "so per-link added mass has no body to act on; use 'spheroid' (Eq. 15) there")
        if tow_drag is not None and hull_model != "ellipsoid":
            raise ValueError("tow_drag here is the ellipsoid hull's correction; for the Fossen hull use "
                             "BodyHydro.with_tow_drag (analytic.simulate(tow_drag=...) does that)")
        self.params = params
        self.hydro = hydro if hydro is not None else BodyHydro()
        self.fin_model = fin_model
        self.recoil = bool(recoil)
        self.lateral_force = bool(lateral_force) or self.recoil
        self.hull_model = hull_model
        self.added_mass = added_mass
        self.forces = bool(forces)
        self.chain = TailChain.from_params(params)
        self.body = RigidBody.from_params(params)
        rho = params.fluid.density
        self.rho = rho
        self.m_a = fin_added_mass(rho=rho, span=params.fin.span, half_chord=params.fin.half_chord)
        # Tail links 2..5 for the recoil coupling and the link drag: lever matrix of the
        # link centres, p_k = [l_1, 0] + sum_j lev[k, j] e(phi_j) in c' (lev = l_j, j < k; a_k, j = k).
        l = np.asarray(params.geometry.link_lengths, dtype=float)
        self._lev = np.tril(np.tile(l[1:], (4, 1)), -1) + np.diag(0.5 * l[1:])
        m_i, _, inert = link_inertials(params)
        self._m_tail = m_i[1:].copy()
        self._i_tail = inert[1:, 2].copy()
        self._x0 = self.body.x_nose - (l[0] + self._lev.sum(axis=1))  # straight-pose link centres, body x (m)
        k0 = np.zeros((10, 10))
        for mk, ik, xk in zip(self._m_tail, self._i_tail, self._x0):
            j0 = np.zeros((2, 10))
            j0[0, 0] = 1.0
            j0[1, 1] = 1.0
            j0[1, 5] = xk
            k0 += mk * j0.T @ j0
            k0[5, 5] += ik
        self._k0 = k0
        self._ell = hull_ellipsoids(params)
        self._x_head = self.body.x_nose - 0.5 * l[0]
        self._x_tow = 0.0
        if tow_drag is not None:
            u_ref = 0.2  # m/s, inside the swimming range; the law is quadratic there to < 0.5 %
            self._x_tow = float(tow_drag) - ellipsoid_tow_drag(params, u_ref) / u_ref**2
        # Per-link added mass (link_added_mass): head, links 2-4, fin; (5, 3) each, link axes.
        self._am_mass, self._am_inertia = added_mass_table(params) if added_mass == "links" else (np.zeros((5, 3)),) * 2
        if fin_model == "paper":
            self._am_mass = self._am_mass.copy()
            self._am_mass[4, 1] = 0.0  # Eq. (2)'s F_V is the fin's normal added mass already (D5)
        # Kirchhoff's velocity products: for hull links from the ellipsoid law when it applies
        # (as MuJoCo's ellipsoid model gives them there), else here; for the fin always here.
        ell_on = hull_model == "ellipsoid" and self.forces
        self._am_kirchhoff = np.array([0.0 if ell_on else 1.0] * 4 + [1.0])[:, None]
        # Eq. (13): M = M_RB + M_A (constant); C(nu) = m2c(M_RB) + m2c(M_A) = m2c(M) (linear in M).
        m_added = self.body.added_mass(self.hydro, rho=rho) if added_mass == "spheroid" else np.zeros((6, 6))
        self.m_total = self.body.m_rb + m_added
        self.m_inv = np.linalg.inv(self.m_total)
        # Matrix whose m2c gives C_RB + C_A (Eq. 17) or C_RB alone.
        self.m_coriolis = self.m_total if added_mass_coriolis else self.body.m_rb
        self.d_lin = np.asarray(self.hydro.linear_damping, dtype=float)
        self.d_quad = np.asarray(self.hydro.quadratic_damping, dtype=float)
        self.relative = params.fluid.inflow == "relative"
        self.ballast_offsets = (float(ballast_offsets[0]), float(ballast_offsets[1]))
        self.set_pattern("forward")

    # ------------------------------------------------------------------
    def set_pattern(self, pattern: str) -> None:
        """Select the gait pattern (robofish_mj.gait.PATTERNS) used by the drive."""
        self.pattern = pattern
        self.amplitude_scale, self.bias = gaitlib.pattern_drive(pattern, self.params.gait)

    def joint_torques(self, t: float, theta, theta_dot) -> np.ndarray:
        """Drive torques on joints 2-4 and 0 on the fin joint (N m), (4,)
        (docs/model.md, "Tail drive"; docs/decisions.md, "Servo drive").

        servo: T_j = clip(K_p (ref - theta) + K_d (ref' - theta'), +-torque_limit);
        torque: the paper's T_j = A sin(2 pi f t - (j-2) Delta), with the turning bias
        applied as a bias torque k_j beta so the sprung joints settle at beta.
        Joint springs and dampers are applied by the chain, not here.
        """
        sv, g = self.params.servo, self.params.gait
        tau = np.zeros(4)
        if sv.drive == "servo":
            ref, rate = gaitlib.servo_references(t, g, amplitude_scale=self.amplitude_scale, bias=self.bias)
            tau[:3] = np.clip(sv.kp * (ref - theta[:3]) + sv.kd * (rate - theta_dot[:3]), -sv.torque_limit, sv.torque_limit)
        else:
            tau[:3] = gaitlib.torque_commands(
                t, g, amplitude_scale=self.amplitude_scale, bias_torque=sv.spring_stiffness * self.bias
            )
        return tau

    # ------------------------------------------------------------------
    def _water_velocity(self, p, p_dot, nu):
        """Relative water velocity w at a chain point and its theta_ddot-free rate, in c' (m/s, m/s^2).

        relative: w = -[-(u - r y_b), v + r x_b] - p_dot with r_b = [x_nose - p_x, p_y];
        fixed: w = [U_m, -p_dot_y] (Eq. 6).
        """
        if self.relative:
            u, v, r = nu[0], nu[1], nu[5]
            xb = self.body.x_nose - p[0]
            yb = p[1]
            w = np.array([u - r * yb - p_dot[0], -(v + r * xb) - p_dot[1]])
            # d/dt of the body part at fixed nu (x_b' = -p_dot_x, y_b' = p_dot_y).
            w_rate_body = np.array([-r * p_dot[1], r * p_dot[0]])
            return w, w_rate_body
        return np.array([self.params.fluid.inflow_speed, -p_dot[1]]), None

    def tail_links(self, theta, theta_dot, nu) -> dict:
        """Kinematics of the tail links 2..5 in the body frame (planar), for recoil and link drag.

        Link k's centre r_k = [x_nose - p_x, p_y] (body frame, m), p in c'; its inertial
        velocity in body axes V_k = [u - r y_k, v + r x_k] + B_k theta_dot, its yaw rate
        r - phi_k'; its inertial acceleration J_k [nu'; theta''] + b_k with the
        velocity-product part b_k = [-r (y_k' + V_ky), r (x_k' + V_kx)] + (relative bias).

        Returns:
            dict: "x", "y" (4,) m; "B" (4, 2, 4) dr_k/dtheta (m); "rel" (4, 2) relative
            velocity (m/s); "V" (4, 2) inertial velocity (m/s); "b" (4, 2) (m/s^2), of
            which "rel_bias" (4, 2) is the relative motion's own theta_dot^2 part;
            "phi", "phid" (4,) (rad, rad/s); "J" (4, 2, 10) partial velocities in
            [nu, theta_dot].
        """
        phi = np.cumsum(theta)
        phid = np.cumsum(theta_dot)
        cph, sph = np.cos(phi), np.sin(phi)
        lev = self._lev
        x = self.body.x_nose - (self.chain.lengths[0] + lev @ cph)
        yk = lev @ sph
        B = np.empty((4, 2, 4))
        B[:, 0, :] = (lev * sph[None, :]) @ _S  # body x = -p_x
        B[:, 1, :] = (lev * cph[None, :]) @ _S
        rel = B @ np.asarray(theta_dot, dtype=float)
        w2 = phid * phid
        rel_bias = np.stack([lev @ (w2 * cph), -(lev @ (w2 * sph))], axis=1)
        u, v, r = float(nu[0]), float(nu[1]), float(nu[5])
        V = np.stack([u - r * yk + rel[:, 0], v + r * x + rel[:, 1]], axis=1)
        b = np.stack([-r * (rel[:, 1] + V[:, 1]), r * (rel[:, 0] + V[:, 0])], axis=1) + rel_bias
        J = np.zeros((4, 2, 10))
        J[:, 0, 0] = 1.0
        J[:, 0, 5] = -yk
        J[:, 1, 1] = 1.0
        J[:, 1, 5] = x
        J[:, :, 6:] = B
        return {"x": x, "y": yk, "B": B, "rel": rel, "V": V, "b": b, "phi": phi, "phid": phid, "J": J,
                "theta_dot": np.asarray(theta_dot, dtype=float), "rel_bias": rel_bias}

    def coupled_mass(self, links: dict, nu) -> tuple[np.ndarray, np.ndarray]:
        """Mass matrix (10, 10) and velocity-product forces (10,) of body + tail, recoil mode.

        M = blockdiag(M_RB + M_A, 0) + K(theta) - K(0) + diag(0, armature), with the tail
        links' K = sum_k m_k J_k^T J_k + I_k J_wk J_wk^T (J_wk: r -> 1, theta -> -S_k);
        h = [C(nu) nu, 0] + sum_k m_k J_k^T b_k - (the same for the straight rigid tail).
        With per-link added mass (hull_added_mass="links") M and h also carry
        :meth:`link_added_mass`'s A and -f. Order [u, v, w, p, q, r, theta_2..theta_5].
        """
        m, J = self._m_tail, links["J"]
        K = np.einsum("k,kai,kaj->ij", m, J, J)
        Jw = np.zeros((4, 10))
        Jw[:, 5] = 1.0
        Jw[:, 6:] = -_S
        K += (Jw.T * self._i_tail) @ Jw
        M = K - self._k0
        h = np.einsum("k,kai,ka->i", m, J, links["b"])
        u, v, w, p, q, r = (float(c) for c in nu)
        ms = float(m.sum())
        mx = float(m @ self._x0)
        h[0] -= ms * (-r * v) - r * r * mx
        h[1] -= ms * r * u
        h[5] -= mx * r * u
        # The planar terms above are Kirchhoff's equations with omega = r z and nu_1 = (u, v);
        # the out-of-plane rates add the gyroscopic terms nu_2 x P + nu_1 x P of the same
        # difference momentum P = (K - K0) qdot (planar: P_z = P_K = P_M = 0). They do no
        # work, and with them the world-frame linear momentum is conserved exactly.
        P = M @ np.concatenate([np.asarray(nu, dtype=float), links["theta_dot"]])
        h[2] += p * P[1] - q * P[0]
        h[3] += q * P[5] - w * P[1]
        h[4] += -p * P[5] + w * P[0]
        M[:6, :6] += self.m_total
        M[6:, 6:] += np.diag(self.chain.armature)
        h[:6] += coriolis_vector(self.m_coriolis, nu)
        if self.added_mass == "links":
            A, f = self.link_added_mass(links, nu)
            M += A
            h -= f
        return M, h

    def link_added_mass(self, links: dict, nu) -> tuple[np.ndarray, np.ndarray]:
        """Added mass of the head, links 2-4 and the fin, each at its centre in its own axes (Eq. 15 per link).

        The water's reaction on a link with added mass M_A and inertia I_A (diagonal,
        ``hydro.added_mass_table``) is Kirchhoff's (Lamb 1932, §124), in link axes:
            F = -M_A dv/dt - w x (M_A v),   T = -I_A dw/dt - v x (M_A v) - w x (I_A w),
        v, w the link's velocity and angular velocity through still water, d/dt in the link
        frame: dv/dt = R^T a - w x v with a the centre's inertial acceleration in body axes,
        a = J_p [nu'; theta''] + b_p, and dw/dt = R^T (J_r [nu'; theta''] + b_r). The
        acceleration terms go into the mass matrix, A = sum B_p^T M_A B_p + B_r^T I_A B_r
        (B = R^T J), the rest into f. The velocity products w x (M_A v), v x (M_A v),
        w x (I_A w) are left out on the hull links when MuJoCo's ellipsoid law applies
        (hull_model="ellipsoid"): it has them already. This is the MuJoCo model's law
        (``hydro.added_mass_core``) on the analytic kinematics: link centres in the body
        plane, R = Rz(-phi_k), link angular velocity (p, q, r - phi_k').

        Returns:
            (A (10, 10) kg, kg m, kg m^2; f (10,) N, N m), order [u, v, w, p, q, r, theta_2..theta_5].
        """
        nu = np.asarray(nu, dtype=float)
        qd = np.concatenate([nu, links["theta_dot"]])
        x = np.concatenate([[self._x_head], links["x"]])
        y = np.concatenate([[0.0], links["y"]])
        # Jacobians of the five centres (5, 3, 10), body axes: v = nu_1 + omega x r_k + r_k'.
        Jp = np.zeros((5, 3, 10))
        Jp[:, 0, 0] = Jp[:, 1, 1] = Jp[:, 2, 2] = 1.0
        Jp[:, 0, 5], Jp[:, 1, 5] = -y, x
        Jp[:, 2, 3], Jp[:, 2, 4] = y, -x
        Jp[1:, :2, 6:] = links["B"]
        Jr = np.zeros((5, 3, 10))
        Jr[:, 0, 3] = Jr[:, 1, 4] = Jr[:, 2, 5] = 1.0
        Jr[1:, 2, 6:] = -_S
        om = nu[3:]
        rel = np.zeros((5, 3))
        rel[1:, :2] = links["rel"]
        rel_bias = np.zeros((5, 3))
        rel_bias[1:, :2] = links["rel_bias"]
        bp = _cross(om, rel + Jp @ qd) + rel_bias  # omega x r' + omega x V + r''|theta'^2
        phid = np.concatenate([[0.0], links["phid"]])
        br = np.stack([-om[1] * phid, om[0] * phid, np.zeros(5)], axis=1)  # omega x (0, 0, -phi')
        # to link axes: R^T = Rz(phi) in the body plane
        c, s = np.cos(np.concatenate([[0.0], links["phi"]])), np.sin(np.concatenate([[0.0], links["phi"]]))
        Rt = np.zeros((5, 3, 3))
        Rt[:, 0, 0], Rt[:, 0, 1], Rt[:, 1, 0], Rt[:, 1, 1], Rt[:, 2, 2] = c, -s, s, c, 1.0
        Bp, Br = Rt @ Jp, Rt @ Jr
        v, w = Bp @ qd, Br @ qd
        ab = np.einsum("kij,kj->ki", Rt, bp)
        alb = np.einsum("kij,kj->ki", Rt, br)
        m, ia = self._am_mass, self._am_inertia
        A = np.einsum("ka,kai,kaj->ij", m, Bp, Bp) + np.einsum("ka,kai,kaj->ij", ia, Br, Br)
        P, L = m * v, ia * w
        kir = self._am_kirchhoff
        F = -m * (ab - _cross(w, v)) - kir * _cross(w, P)
        T = -ia * alb - kir * (_cross(v, P) + _cross(w, L))
        f = np.einsum("kai,ka->i", Bp, F) + np.einsum("kai,ka->i", Br, T)
        return A, f

    def hull_fluid_forces(self, links: dict, nu) -> tuple[np.ndarray, np.ndarray]:
        """Generalized forces of MuJoCo's ellipsoid law on the head and links 2-4 (hull_model="ellipsoid").

        Returns:
            (Q_nu (6,) [X, Y, Z, K, M, N] about CO, N and N m; Q_theta (4,) N m).
        """
        fl = self.params.fluid
        rho, mu = fl.density, fl.viscosity
        u, v, w_, p, q, r = (float(c) for c in nu)
        q_nu = np.zeros(6)
        q_th = np.zeros(4)
        # Head ellipsoid at r_h = [x_h, 0, 0]: v = nu_1 + omega x r_h; geom frame = body frame.
        xh = self._x_head
        F, T = ellipsoid_fluid_force(self._ell[0], (u, v + r * xh, w_ - q * xh), (p, q, r), rho=rho, viscosity=mu)
        q_nu[:3] += F
        q_nu[3:] += T + np.array([0.0, -xh * F[2], xh * F[1]])  # + r_h x F
        for k in range(3):
            c, s_ = math.cos(links["phi"][k]), math.sin(links["phi"][k])
            xk, yk = float(links["x"][k]), float(links["y"][k])
            # link frame -> body: R = Rz(-phi_k) = [[c, s, 0], [-s, c, 0], [0, 0, 1]]
            vbx = u - r * yk + links["rel"][k, 0]
            vby = v + r * xk + links["rel"][k, 1]
            vbz = w_ + p * yk - q * xk
            wbz = r - links["phid"][k]
            Fl, Tl = ellipsoid_fluid_force(
                self._ell[k + 1], (c * vbx - s_ * vby, s_ * vbx + c * vby, vbz), (c * p - s_ * q, s_ * p + c * q, wbz),
                rho=rho, viscosity=mu,
            )
            Fb = np.array([c * Fl[0] + s_ * Fl[1], -s_ * Fl[0] + c * Fl[1], Fl[2]])
            Tb = np.array([c * Tl[0] + s_ * Tl[1], -s_ * Tl[0] + c * Tl[1], Tl[2]])
            q_nu[:3] += Fb
            q_nu[3:] += Tb + np.array([yk * Fb[2], -xk * Fb[2], xk * Fb[1] - yk * Fb[0]])  # + r_k x F
            q_th += links["B"][k].T @ Fb[:2] - _S[k] * Tb[2]
        q_nu[0] -= self._x_tow * abs(u) * u
        return q_nu, q_th

    def energy(self, y) -> float:
        """Mechanical energy (J): kinetic (body + tail, with M_A; coupled in recoil mode),
        joint springs, and the restoring potential of W at r_G and B at r_B (Eq. 20).

        Conserved by the unforced, undamped system (``forces=False``). Without recoil the
        tail and body energies are summed separately (each is conserved on its own).
        """
        th, thd, nu = y[0:4], y[4:8], y[14:20]
        phi, theta = float(y[11]), float(y[12])
        zrow = np.array([-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi)])
        pot = -self.body.weight * float(zrow @ self.body.r_g) + self.body.buoyancy * float(zrow @ self.body.r_b)
        pot += 0.5 * float(np.sum(self.chain.stiffness * th**2))
        if self.recoil:
            M, _ = self.coupled_mass(self.tail_links(th, thd, nu), nu)
            qd = np.concatenate([nu, thd])
            return float(0.5 * qd @ M @ qd) + pot
        return float(0.5 * nu @ self.m_total @ nu + 0.5 * thd @ self.chain.mass_matrix(th) @ thd) + pot

    def evaluate(self, t: float, y) -> dict:
        """All forces and accelerations at (t, y).

        Returns:
            dict: "ydot" (20,); "fin_force_c" (2,) total fin force in c' (N);
            "fin_force_b" (2,) its body x, y components (N) (x = thrust F_F, Eq. 4);
            "yaw_moment" N of the fin about CO (N m); "tau" (4,) drive torques (N m);
            "theta_ddot" (4,) (rad/s^2); "F_V", "F_J": the normal forces of
            Eqs. (2)-(3) at the fin centre (N; F_V is nan for the Lighthill law).
        """
        fin = self.params.fin
        ch = self.chain
        th = y[0:4]
        thd = y[4:8]
        nu = y[14:20]

        k = ch.terms(th, thd)
        phi5, phid5 = k["phi5"], k["phid5"]
        c5, s5 = math.cos(phi5), math.sin(phi5)
        n = np.array([-s5, c5])  # plate normal e_perp(phi_5), c'
        tvec = np.array([c5, s5])  # chord, tailward e(phi_5), c'

        tau = self.joint_torques(t, th, thd) if self.forces else np.zeros(4)
        damp_j = ch.damping * thd if self.forces else 0.0
        q_th = tau - damp_j - ch.stiffness * th  # Eq. (1) generalized forces without Q^hyd and inertia
        m_fin = None  # D5's implicit fin term (col, row) for the paper law

        pc, pc_dot, Jc, ac = k["centre"]
        wc, wc_rate_body = self._water_velocity(pc, pc_dot, nu)
        U, alpha = fin_inflow(wc, n, tvec)

        if not self.forces:
            forces = ()
            F_V = F_J = 0.0
        elif self.fin_model == "lighthill":
            _, F_J = fin_normal_force(U, 0.0, alpha, 0.0, rho=self.rho, span=fin.span, half_chord=fin.half_chord)
            F_lift = (fin.lift_scale * F_J) * n
            pe, pe_dot, Je, _ = k["edge"]
            we, _ = self._water_velocity(pe, pe_dot, nu)
            # tau_h = -t: chord pointing headward (docs/model.md, "Caudal-fin force in MuJoCo");
            # v_te = -w through still water.
            F_L = fin.reactive_scale * lighthill_reactive_force(-we, n, -tvec, rho=self.rho, span=fin.span)
            # Corrected Eq. (8): Q = J^T F (fin centre: lever a_5; trailing edge: l_5).
            q_th = q_th + Jc.T @ F_lift + Je.T @ F_L
            forces = ((F_lift, pc), (F_L, pe))
            F_V, F_J = math.nan, float(fin.lift_scale * F_J)
        else:
            # Eq. (2): F_V = m_a d/dt(w.n); its explicit part (theta_ddot = 0) via U_dot, alpha_dot.
            P = _I2 if self.relative else _P_FIXED
            w_rate = -(P @ ac)
            if wc_rate_body is not None:
                w_rate = w_rate + wc_rate_body
            Us = max(float(U), 1e-9)
            wn, wt = float(wc @ n), float(wc @ tvec)
            n_dot, t_dot = -phid5 * tvec, phid5 * n
            U_dot = float(wc @ w_rate) / Us
            alpha_dot = (wt * float(w_rate @ n + wc @ n_dot) - wn * float(w_rate @ tvec + wc @ t_dot)) / (Us * Us)
            F_V_e, F_J = fin_normal_force(U, U_dot, alpha, alpha_dot, rho=self.rho, span=fin.span, half_chord=fin.half_chord)
            # D5: the implicit part -m_a n^T P J theta_ddot goes to the left-hand side:
            # M_eff = M + m_a (J^T n)(n^T P J). (With recoil, only in the chain rows: the
            # body's share of F_V then uses the solved theta_ddot.)
            row = n @ P @ Jc
            col = Jc.T @ n
            F_n_e = F_V_e + fin.lift_scale * F_J
            q_th = q_th + col * F_n_e
            m_fin = (col, row)

        links = self.tail_links(th, thd, nu) if (self.recoil or self.hull_model == "ellipsoid") else None
        q_hull = None
        if self.forces and self.hull_model == "ellipsoid":
            q_hull, q_th_hull = self.hull_fluid_forces(links, nu)
            q_th = q_th + q_th_hull

        phi, theta, psi = float(y[11]), float(y[12]), float(y[13])
        # Eq. (13): M nu' + C(nu) nu + D(nu) nu + g(eta) = tau_f (D(nu) or the ellipsoid law).
        g_eta = gvect(self.body.weight, self.body.buoyancy, theta, phi, self.body.r_g, self.body.r_b)
        q_nu = -g_eta
        if self.forces:
            if q_hull is not None:
                q_nu = q_nu + q_hull
            else:
                q_nu = q_nu - (self.d_lin + self.d_quad * np.abs(nu)) * nu
            dlx, dly = self.ballast_offsets
            if dlx or dly:
                m = self.params.masses
                q_nu[3:5] += ballast_torques(dlx, dly, phi, theta, m_x=m.ballast_mass_x, m_y=m.ballast_mass_y, g=self.params.fluid.gravity)

        def fin_body_loads(forces):
            # Fin loads on the body (Eq. 21, D6): c' -> b maps [x, y] -> [-x, y]; r_b = [x_nose - p_x, p_y, 0].
            Fx_b = Fy_b = Nz = 0.0
            F_c = np.zeros(2)
            for F, p in forces:
                F_c = F_c + F
                fx, fy = -float(F[0]), float(F[1])
                xb, yb = self.body.x_nose - float(p[0]), float(p[1])
                Fx_b += fx
                Fy_b += fy
                Nz += (xb * fy if self.lateral_force else 0.0) - yb * fx
            # F_x = F_F (docs/model.md, "Correction: fin loads on the body")
            return F_c, Fx_b, Fy_b, Nz, np.array([Fx_b, Fy_b if self.lateral_force else 0.0, 0.0, 0.0, 0.0, Nz])

        if self.recoil:
            # One Lagrangian system: [nu', theta''] from M(theta) (10x10), Kane's equations.
            M, h = self.coupled_mass(links, nu)
            Q = np.concatenate([q_nu, q_th]) - h
            if m_fin is not None:
                col, row = m_fin
                M[6:, 6:] += self.m_a * np.outer(col, row)
            if self.fin_model == "lighthill" or not self.forces:
                F_c, Fx_b, Fy_b, Nz, tau_b = fin_body_loads(forces)
                Q[:6] += tau_b
                acc = np.linalg.solve(M, Q)
            else:
                # body share of F_n = F_n_e - m_a row.theta'' is linear in theta'': one
                # solve for the part without it and one for its unit response.
                F_c, Fx_b, Fy_b, Nz, tau_e = fin_body_loads(((n, pc),))
                col, row = m_fin
                Q[:6] += tau_e * F_n_e
                e_row = np.zeros(10)
                e_row[:6] = tau_e
                a0 = np.linalg.solve(M, Q)
                a1 = np.linalg.solve(M, e_row)
                # acc = a0 - m_a (row . acc_th) a1  =>  row . acc_th = row.a0_th / (1 + m_a row.a1_th)
                s_th = float(row @ a0[6:]) / (1.0 + self.m_a * float(row @ a1[6:]))
                acc = a0 - self.m_a * s_th * a1
                F_n = F_n_e - self.m_a * s_th
                F_c, Fx_b, Fy_b, Nz, _ = fin_body_loads(((F_n * n, pc),))
                F_V, F_J = float(F_n - fin.lift_scale * F_J), float(fin.lift_scale * F_J)
            nu_dot, theta_ddot = acc[:6], acc[6:]
        else:
            q_th = q_th - k["bias"]
            if m_fin is not None:
                col, row = m_fin
                theta_ddot = np.linalg.solve(k["M"] + self.m_a * np.outer(col, row), q_th)
                F_n = F_n_e - self.m_a * float(row @ theta_ddot)
                forces = ((F_n * n, pc),)
                F_V, F_J = float(F_n - fin.lift_scale * F_J), float(fin.lift_scale * F_J)
            else:
                theta_ddot = np.linalg.solve(k["M"], q_th)
            F_c, Fx_b, Fy_b, Nz, tau_b = fin_body_loads(forces)
            nu_dot = self.m_inv @ (q_nu + tau_b - coriolis_vector(self.m_coriolis, nu))

        ydot = np.empty(STATE_SIZE)
        ydot[0:4] = thd
        ydot[4:8] = theta_ddot
        ydot[8:11] = rzyx(phi, theta, psi) @ nu[:3]  # Eq. (12)
        ydot[11:14] = tzyx(phi, theta) @ nu[3:]
        ydot[14:20] = nu_dot
        return {
            "ydot": ydot,
            "fin_force_c": F_c,
            "fin_force_b": np.array([Fx_b, Fy_b]),
            "yaw_moment": Nz,
            "tau": tau,
            "theta_ddot": theta_ddot,
            "F_V": F_V,
            "F_J": F_J,
        }

    def rhs(self, t: float, y) -> np.ndarray:
        """dy/dt (20,) for scipy.integrate.solve_ivp."""
        return self.evaluate(t, y)["ydot"]

    def tail_tip_ned(self, y) -> np.ndarray:
        """Trailing-edge position in NED (m), (3,): eta_1 + R(Theta) [x_nose - p_x, p_y, 0]."""
        pe, _, _, _ = self.chain.point_kinematics(y[0:4], y[4:8], edge=True)
        r_b = np.array([self.body.x_nose - pe[0], pe[1], 0.0])
        return y[8:11] + rzyx(y[11], y[12], y[13]) @ r_b
