"""Discrete reaching-law controller (RLC), the paper's Eqs. (24)-(30)
(docs/model.md, "Guidance and control" and "Correction: reaching law").

NumPy only, no mujoco import: the MuJoCo tasks and the analytic model share it.

The law, in the incremental form of docs/model.md, "Guidance and control", with e = reference - measurement:

    S(k)  = lambda e(k) + (e(k) - e(k-1)) / T_s                      Eq. (26)
    du(k) = d K_c [sigma sat(S(k)/BL) + alpha S(k)]                   Eqs. (28), (30)
    du(k) = clip(du(k), -r T_s, +r T_s)             (optional rate limit r, units/s)
    u(k)  = clamp(u(k-1) + du(k), u_min, u_max)     (anti-windup, see below)

with sat(x) = clip(x, -1, 1) (Eq. 27, applied to S/BL so that Eq. (29)'s
beta = sigma/BL + alpha follows, docs/model.md, "Guidance and control"), ``d`` = +1 or -1 the sign of the
plant (``direction``: -1 where a larger u lowers the measured output, e.g. the
x-ballast, whose forward motion pitches the nose down), and the first sample
initialised with e(-1) = e(0), so S(0) = lambda e(0) (no derivative kick, D11).

Units. With Eq. (25), dS/dt = -sigma sat - alpha S: alpha is a rate (1/s),
sigma and BL are in the units of S ([e]/s); K_c is in [u] s / [S], and
K = K_c beta in [u] / [S].

Equivalence with a velocity-form PI (exact, inside the boundary layer).
For |S(k)| <= BL, sat(S/BL) = S/BL and

    du(k) = d K_c (sigma/BL + alpha) S(k) = d K S(k),   K = K_c beta     Eq. (30)
          = d K lambda e(k) + d (K / T_s) (e(k) - e(k-1))
          = d [K_p (e(k) - e(k-1)) + K_i T_s e(k)]

with K_p = K / T_s and K_i = K lambda / T_s, i.e. the velocity (incremental)
form of the PI u = K_p e + K_i int e dt, whose zero sits at s = -K_i/K_p =
-lambda. Outside the layer the sigma term is capped at sigma, so the increment
is d K_c (sigma sgn S + alpha S): a smaller gain for large S (the reaching
phase), never a larger one.

Anti-windup. The "integrator" of this law is the stored output u(k-1) itself:
there is no separate integral state. Clamping u(k) to [u_min, u_max] before it
is stored therefore freezes the integration while saturated: an increment that
pushes further into the limit is discarded, so u never winds beyond the limit,
and the first increment of the other sign (S changing sign, which happens at
the latest at the sample where the error changes sign, since then both
lambda e(k) and e(k) - e(k-1) point back) moves u off the limit at once. This
is the "anti-windup integrator" of the paper's Sec. 3 (docs/model.md, "Guidance and control"). The rate
limit is applied to the increment, before the clamp, so it cannot wind up either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from ..params import check_range
from .arrays import rlc_array
from .core import rlc_core

__all__ = ["RLCGains", "RLCState", "rlc_initial_state", "rlc_step", "ReachingLawController"]


@dataclass(frozen=True)
class RLCGains:
    """Gains, limits and timing of one RLC channel (Eqs. 24-30).

    The defaults are the generic RLC constants (alpha = 1, sigma = 0.1,
    BL = 0.1, so beta = 2; docs/model.md, "Parameters"); lambda, K_c and the limits are per channel (see
    :class:`robofish_mj.control.autopilot.AutopilotConfig`). Use
    :meth:`from_pi` to set K_c and lambda from PI gains.
    """

    # lambda: slope of the switching line S = lambda e + de/dt (1/s). Eq. (26).
    lam: float = 3.0
    # sigma: switching (constant-rate) reaching gain ([S]/s). Eqs. (24), (28).
    sigma: float = 0.1
    # BL: boundary-layer half-width of the saturation sat(S/BL) ([S] = [e]/s). Eqs. (27)-(29).
    boundary_layer: float = 0.1
    # alpha: proportional reaching rate (1/s). Eqs. (24), (28).
    alpha: float = 1.0
    # K_c: control gain on the reaching-law rate ([u] s/[S]); K = K_c beta. Eq. (30),
    # docs/model.md, "Guidance and control".
    k_c: float = 1.0
    # u_min, u_max: output limits ([u]); the clamp is the anti-windup (D11).
    u_min: float = -1.0
    u_max: float = 1.0
    # T_s: sampling time (s). Assumed (docs/model.md, "Parameters" and "Correction: reaching law";
    # the paper's 0.05 s is the video rate).
    sample_time: float = 0.01
    # u(-1): output before the first sample ([u]); must lie in [u_min, u_max].
    u0: float = 0.0
    # Optional output rate limit |du/dt| ([u]/s); None = no limit.
    # docs/model.md, "Ballast mechanism": 0.02 m/s for ballasts.
    rate_limit: float | None = None
    # Plant sign d: +1 if a larger u raises the measured output, -1 if it lowers it (-).
    direction: int = 1
    # Wrap e and e(k) - e(k-1) to (-pi, pi] (angle channels, D12).
    wrap_error: bool = False

    def __post_init__(self) -> None:
        check_range("lam", self.lam, 0.0, 1e6, unit="1/s")
        check_range("sigma", self.sigma, 0.0, 1e9)
        check_range("boundary_layer", self.boundary_layer, 0.0, 1e9, lo_open=True)
        check_range("alpha", self.alpha, 0.0, 1e6, unit="1/s")
        if not self.beta > 0.0:
            raise ValueError(
                f"sigma/boundary_layer + alpha must be > 0 (otherwise the law never acts), "
                f"got sigma={self.sigma!r}, alpha={self.alpha!r}"
            )
        check_range("k_c", self.k_c, 0.0, 1e9, lo_open=True)
        u_min = check_range("u_min", self.u_min)
        u_max = check_range("u_max", self.u_max)
        if not u_min < u_max:
            raise ValueError(f"u_min must be < u_max, got u_min={self.u_min!r}, u_max={self.u_max!r}")
        check_range("sample_time", self.sample_time, 0.0, 1.0, lo_open=True, unit="s")
        check_range("u0", self.u0, u_min, u_max)
        if self.rate_limit is not None:
            check_range("rate_limit", self.rate_limit, 0.0, None, lo_open=True, unit="[u]/s")
        if self.direction not in (1, -1):
            raise ValueError(f"direction must be +1 or -1, got {self.direction!r}")
        if not isinstance(self.wrap_error, bool):
            raise ValueError(f"wrap_error must be True or False, got {self.wrap_error!r}")

    @cached_property
    def core_args(self) -> tuple:
        """The gains as :func:`robofish_mj.control.core.rlc_core` takes them: (lambda, sigma, BL, alpha,
        K_c, T_s, u_min, u_max, rate step per sample (-1 = none), direction, wrap_error)."""
        step = -1.0 if self.rate_limit is None else float(self.rate_limit * self.sample_time)
        return (float(self.lam), float(self.sigma), float(self.boundary_layer), float(self.alpha), float(self.k_c),
                float(self.sample_time), float(self.u_min), float(self.u_max), step, float(self.direction),
                bool(self.wrap_error))

    @property
    def beta(self) -> float:
        """beta = sigma/BL + alpha (1/s), Eq. (29)."""
        return self.sigma / self.boundary_layer + self.alpha

    @property
    def k(self) -> float:
        """K = K_c beta ([u]/[S]): the increment per unit S inside the layer, Eq. (30)."""
        return self.k_c * self.beta

    @property
    def kp(self) -> float:
        """Equivalent velocity-form PI proportional gain K_p = K / T_s ([u]/[e]),
        docs/model.md, "Guidance and control"."""
        return self.k / self.sample_time

    @property
    def ki(self) -> float:
        """Equivalent PI integral gain K_i = K lambda / T_s ([u]/([e] s)),
        docs/model.md, "Guidance and control"."""
        return self.k * self.lam / self.sample_time

    @classmethod
    def from_pi(cls, *, kp: float, ki: float, sample_time: float = 0.01, **kwargs) -> "RLCGains":
        """Gains whose boundary-layer behaviour is the PI (K_p, K_i) (docs/model.md, "Guidance and control").

        lambda = K_i / K_p and K_c = K_p T_s / beta, beta from ``sigma``,
        ``boundary_layer`` and ``alpha`` (defaults or ``kwargs``).

        Args:
            kp: proportional gain K_p > 0 ([u]/[e]).
            ki: integral gain K_i >= 0 ([u]/([e] s)).
            sample_time: T_s (s).
            **kwargs: any other :class:`RLCGains` field.

        Raises:
            ValueError: if kp <= 0, ki < 0 or another field is out of range.
        """
        kp = check_range("kp", kp, 0.0, None, lo_open=True)
        ki = check_range("ki", ki, 0.0, None)
        sigma = kwargs.get("sigma", cls.sigma)
        bl = check_range("boundary_layer", kwargs.get("boundary_layer", cls.boundary_layer), 0.0, None, lo_open=True)
        alpha = kwargs.get("alpha", cls.alpha)
        beta = sigma / bl + alpha
        if not beta > 0.0:
            raise ValueError(f"sigma/boundary_layer + alpha must be > 0, got sigma={sigma!r}, alpha={alpha!r}")
        return cls(lam=ki / kp, k_c=kp * sample_time / beta, sample_time=sample_time, **kwargs)


class RLCState(NamedTuple):
    """Controller memory between samples. Fields are floats (or equal-shape arrays).

    Attributes:
        u: the last output u(k-1) ([u]); the law's only integrator.
        e_prev: the last error e(k-1) ([e]); NaN before the first sample (then e(-1) = e(0), D11).
        s: the last sliding variable S(k) ([e]/s); diagnostic only, not used by the next step.
        saturated: whether the last output sat on a limit (diagnostic).
    """

    u: float
    e_prev: float
    s: float = 0.0
    saturated: bool = False


def rlc_initial_state(gains: RLCGains, *, u0: float | None = None) -> RLCState:
    """State before the first sample: u(-1) = u0 (default ``gains.u0``), no e(-1) yet.

    Raises:
        ValueError: if u0 lies outside [u_min, u_max].
    """
    u = gains.u0 if u0 is None else check_range("u0", u0, gains.u_min, gains.u_max)
    return RLCState(u=float(u), e_prev=math.nan)


def _scalar(x) -> bool:
    return isinstance(x, (float, int)) or np.ndim(x) == 0


def rlc_step(gains: RLCGains, state: RLCState, reference, measurement) -> tuple:
    """One sample of the reaching-law controller (Eqs. 26-30, docs/model.md, "Guidance and control"). Pure.

    Args:
        gains: the channel's gains and limits.
        state: memory from the previous sample (:func:`rlc_initial_state` first).
        reference: r(k) ([e]); float or array (broadcast with ``measurement``).
        measurement: y(k) ([e]); for ``wrap_error`` channels, angles in rad.

    Returns:
        (u, new_state): the output u(k) ([u], same shape as the error) and the
        state for the next sample.
    """
    args = gains.core_args
    if _scalar(reference) and _scalar(measurement) and _scalar(state.u) and _scalar(state.e_prev):
        u, e, s, saturated = rlc_core(float(state.u), float(state.e_prev), float(reference), float(measurement), *args)
        return u, RLCState(u=u, e_prev=e, s=s, saturated=bool(saturated))
    # arrays: rlc_core's law as whole-array NumPy (robofish_mj.control.arrays; the same numbers elementwise)
    u, e, s, saturated = rlc_array(state.u, state.e_prev, reference, measurement, *args)
    return u, RLCState(u=u, e_prev=e, s=s, saturated=saturated)


class ReachingLawController:
    """Stateful wrapper around :func:`rlc_step` for one channel.

    Example:
        >>> c = ReachingLawController(RLCGains(k_c=0.01))
        >>> u = c.update(1.0, 0.0)   # one sample, T_s later the next
    """

    def __init__(self, gains: RLCGains) -> None:
        if not isinstance(gains, RLCGains):
            raise ValueError(f"gains must be an RLCGains, got {type(gains).__name__}")
        self._gains = gains
        self._state = rlc_initial_state(gains)

    @property
    def gains(self) -> RLCGains:
        return self._gains

    @property
    def state(self) -> RLCState:
        return self._state

    @property
    def u(self) -> float:
        """The last output ([u])."""
        return self._state.u

    @property
    def s(self) -> float:
        """The last sliding variable S ([e]/s)."""
        return self._state.s

    def load_state(self, state: RLCState) -> None:
        """Carry on from ``state`` (e.g. the memory a compiled loop advanced)."""
        self._state = RLCState(*state)

    def reset(self, u0: float | None = None) -> None:
        """Forget the error history; set the held output to ``u0`` (default ``gains.u0``)."""
        self._state = rlc_initial_state(self._gains, u0=u0)

    def update(self, reference: float, measurement: float) -> float:
        """Advance one sample T_s and return u(k) ([u])."""
        u, self._state = rlc_step(self._gains, self._state, reference, measurement)
        return u
