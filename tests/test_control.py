"""Tests of the pure control layer: RLC (Eqs. 24-30), guidance (Eq. 23), paths (D13),
metrics (Eq. 31), the autopilot on a toy kinematic plant, the attitude filter, the speed map and the
tracking configurations. No mujoco."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robofish_mj.control import (
    PATHS,
    Autopilot,
    AutopilotConfig,
    Command,
    Measurement,
    ReachingLawController,
    RLCGains,
    from_callable,
    from_csv,
    get_path,
    guidance,
    overshoot,
    p1,
    p2,
    peak_deviation,
    rlc_initial_state,
    rlc_step,
    rmse,
    rmse_3d,
    settling_time,
    steady_state_error,
    wrap_angle,
)

DEG = math.pi / 180.0


# --- RLC ------------------------------------------------------------------------------

def first_order_run(gains, *, reference, n, gain=2.0, tau=0.5, x0=0.0):
    """Closed loop with dx/dt = (-x + G u)/tau, discretised exactly (zero-order hold)."""
    ctrl = ReachingLawController(gains)
    a = math.exp(-gains.sample_time / tau)
    x, xs, us, ss = x0, [], [], []
    for k in range(n):
        r = reference(k) if callable(reference) else reference
        u = ctrl.update(r, x)
        xs.append(x)
        us.append(u)
        ss.append(ctrl.s)
        x = a * x + (1.0 - a) * gain * u
    return np.array(xs), np.array(us), np.array(ss)


def test_reaching_law_enters_boundary_layer_and_settles():
    gains = RLCGains.from_pi(kp=0.5, ki=1.0, u_min=-5.0, u_max=5.0)  # lambda = 2 1/s
    x, u, s = first_order_run(gains, reference=1.0, n=2000)
    assert abs(s[0]) > gains.boundary_layer  # starts in the reaching phase: S(0) = lambda e(0) = 2
    inside = np.abs(s) <= gains.boundary_layer
    k_in = int(np.argmax(inside))
    assert 0 < k_in < 1000 and inside[k_in:].all()  # reaches the layer and stays in it
    assert abs(x[-1] - 1.0) < 1e-4 and abs(u[-1] - 0.5) < 1e-4  # x -> r, u -> r/G


def test_first_sample_has_no_derivative_kick():
    gains = RLCGains(lam=3.0, k_c=0.1, u_min=-10, u_max=10)
    u, state = rlc_step(gains, rlc_initial_state(gains), 2.0, 0.5)  # D11: e(-1) = e(0)
    assert state.s == pytest.approx(3.0 * 1.5)
    assert u == pytest.approx(0.1 * (0.1 * 1.0 + 1.0 * 4.5))  # S/BL = 45 -> sat = 1


def test_no_windup_while_clamped_and_immediate_recovery():
    gains = RLCGains.from_pi(kp=1.0, ki=2.0, u_min=-1.0, u_max=1.0)
    flip = 1500  # the reference (unreachable: G u_max = 2 < 3) then ramps down at 1 unit/s

    def ref(k):
        return 3.0 if k < flip else 3.0 - (k - flip) * gains.sample_time

    x, u, s = first_order_run(gains, reference=ref, n=flip + 300)
    e = np.array([ref(k) for k in range(len(x))]) - x
    assert np.all(u <= gains.u_max) and np.all(u >= gains.u_min)
    assert np.all(u[200:flip] == gains.u_max)  # pinned at the limit, not beyond
    assert np.all(e[200:flip] > 0.9)  # with a large error all along:
    # a free integrator would have reached K_i int(e) dt ~ 2 * 0.95 * 13 s >> u_max.
    k_s = flip + int(np.argmax(s[flip:] < 0))  # first sample with a negative increment
    k_e = flip + int(np.argmax(e[flip:] < 0))  # first sample with a negative error
    assert k_s <= k_e  # S turns at the latest when the error does
    assert np.all(u[flip:k_s] == gains.u_max)
    assert u[k_s] < gains.u_max  # off the limit at that very sample: nothing to unwind
    assert np.all(np.diff(u[k_s:k_e + 1]) < 0)


def test_state_u_never_exceeds_limits_with_rate_limit():
    gains = RLCGains(k_c=5.0, u_min=-0.015, u_max=0.015, rate_limit=0.02)
    state = rlc_initial_state(gains)
    rng = np.random.default_rng(0)
    us = []
    for r in rng.normal(0.0, 1.0, 500):
        u, state = rlc_step(gains, state, r, 0.0)
        us.append(u)
    us = np.array(us)
    assert np.all(np.abs(us) <= 0.015)
    assert np.max(np.abs(np.diff(np.r_[0.0, us]))) <= 0.02 * 0.01 + 1e-15


@pytest.mark.parametrize("direction", [1, -1])
def test_increments_equal_velocity_form_pi_inside_layer(direction):
    ts = 0.01
    gains = RLCGains(lam=2.5, sigma=0.1, boundary_layer=1e3, alpha=1.0, k_c=0.03, u_min=-1e9, u_max=1e9,
                     sample_time=ts, direction=direction)
    kp, ki = gains.kp, gains.ki
    assert kp == pytest.approx(gains.k_c * (0.1 / 1e3 + 1.0) / ts, rel=1e-15)  # K_p = K/T_s
    assert ki == pytest.approx(kp * 2.5, rel=1e-15)  # K_i = K lambda / T_s
    rng = np.random.default_rng(1)
    e = rng.normal(0.0, 1.0, 300)
    state = rlc_initial_state(gains)
    e_prev = e[0]
    for ek in e:
        u_prev = state.u
        u, state = rlc_step(gains, state, ek, 0.0)
        assert abs(state.s) <= gains.boundary_layer
        pi = direction * (kp * (ek - e_prev) + ki * ts * ek)
        assert u - u_prev == pytest.approx(pi, abs=1e-12)
        e_prev = ek


def test_from_pi_round_trip():
    g = RLCGains.from_pi(kp=0.7, ki=0.21, sigma=0.2, boundary_layer=0.05, alpha=0.5)
    assert g.kp == pytest.approx(0.7) and g.ki == pytest.approx(0.21) and g.lam == pytest.approx(0.3)
    assert g.beta == pytest.approx(0.2 / 0.05 + 0.5)


def test_class_matches_pure_function():
    gains = RLCGains(lam=1.0, k_c=0.2, u_min=-1, u_max=1, u0=0.3)
    ctrl = ReachingLawController(gains)
    state = rlc_initial_state(gains)
    for r, y in [(1.0, 0.0), (1.0, 0.2), (0.5, 0.4), (-1.0, 0.0)]:
        u, state = rlc_step(gains, state, r, y)
        assert ctrl.update(r, y) == u
    ctrl.reset()
    assert ctrl.u == 0.3 and math.isnan(ctrl.state.e_prev)
    ctrl.reset(u0=-0.5)
    assert ctrl.u == -0.5


def test_angle_channel_wraps_error():
    gains = RLCGains(lam=1.0, k_c=0.01, u_min=-1, u_max=1, wrap_error=True)
    u, state = rlc_step(gains, rlc_initial_state(gains), -179 * DEG, 179 * DEG)
    assert state.e_prev == pytest.approx(2 * DEG)  # not -358 deg
    assert u > 0.0
    # The error crossing +-180 deg between samples is a small change, not a 2 pi jump.
    _, state2 = rlc_step(gains, state._replace(e_prev=179 * DEG), 0.0, 179 * DEG)  # e = -179 deg
    assert state2.e_prev == pytest.approx(-179 * DEG)
    assert state2.s == pytest.approx(-179 * DEG + (2 * DEG) / 0.01)  # de = +2 deg, not -358 deg


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"boundary_layer": 0.0}, "boundary_layer"),
        ({"u_min": 1.0, "u_max": 1.0}, "u_min"),
        ({"u0": 2.0}, "u0"),
        ({"sample_time": 0.0}, "sample_time"),
        ({"rate_limit": -0.1}, "rate_limit"),
        ({"direction": 0}, "direction"),
        ({"k_c": 0.0}, "k_c"),
        ({"lam": -1.0}, "lam"),
        ({"alpha": float("nan")}, "alpha"),
        ({"sigma": 0.0, "alpha": 0.0}, "sigma"),
    ],
)
def test_gains_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        RLCGains(**kwargs)


# --- guidance --------------------------------------------------------------------------

@pytest.mark.parametrize(
    "delta, psi_deg",
    [((1, 1, 0), 45.0), ((-1, 1, 0), 135.0), ((-1, -1, 0), -135.0), ((1, -1, 0), -45.0), ((-1, 0, 0), 180.0)],
)
def test_guidance_heading_in_all_quadrants(delta, psi_deg):
    pos = np.array([2.0, -3.0, 1.0])
    g = guidance(pos, pos + np.array(delta, float))
    assert g.psi_ref == pytest.approx(psi_deg * DEG)
    assert g.theta_ref == pytest.approx(0.0)


def test_guidance_pitch_sign_ned():
    g_down = guidance([0, 0, 0], [1.0, 0.0, 1.0])  # deeper: dive = nose down
    g_up = guidance([0, 0, 0], [0.0, -1.0, -1.0])
    assert g_down.theta_ref == pytest.approx(-45 * DEG)
    assert g_up.theta_ref == pytest.approx(45 * DEG)


def test_guidance_speed_saturation_and_vectorisation():
    g = guidance(np.zeros((3, 3)), [[0.05, 0, 0], [0.1, 0, 0], [3.0, 4.0, 0.0]], zeta=4.0, v_max=0.45)
    np.testing.assert_allclose(g.v_ref, [0.2, 0.4, 0.45])
    assert g.psi_ref.shape == (3,)


def test_guidance_coincident_fallback_and_errors():
    g = guidance([1, 1, 1], [1, 1, 1], coincident=(0.1, 0.2))
    assert (g.theta_ref, g.psi_ref, g.v_ref) == (0.1, 0.2, 0.0)
    with pytest.raises(ValueError, match="shape"):
        guidance([0, 0], [1, 1])
    with pytest.raises(ValueError, match="v_max"):
        guidance([0, 0, 0], [1, 0, 0], v_max=0.0)


def test_wrap_angle():
    assert wrap_angle(181 * DEG) == pytest.approx(-179 * DEG)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-179 * DEG - 179 * DEG) == pytest.approx(2 * DEG)
    np.testing.assert_allclose(wrap_angle([0.0, 3 * math.pi, -2.5 * math.pi]), [0.0, math.pi, -0.5 * math.pi])


# --- paths -----------------------------------------------------------------------------

def test_p2_closed_form():
    path = p2()
    t = 10 * math.pi  # quarter of the way: 0.1 t = pi
    np.testing.assert_allclose(path.position(t), [0.0, 8.0, 0.02 * t], atol=1e-12)
    np.testing.assert_allclose(path.velocity(t), [-0.4, 0.0, 0.02], atol=1e-12)
    np.testing.assert_allclose(path.position(0.0), [0, 0, 0])
    assert path.duration == 64.0 and path.name == "p2"
    h = path.initial_heading()
    assert h.yaw == pytest.approx(0.0) and h.pitch == pytest.approx(-math.atan2(0.02, 0.4))
    assert path.length == pytest.approx(64 * math.hypot(0.4, 0.02), rel=1e-6)


def test_p1_closed_form():
    path = p1()
    np.testing.assert_allclose(path.position(1.25), [0.385 * 1.25, 0.18, 0.0625], atol=1e-12)
    np.testing.assert_allclose(path.position(60.0), [23.1, 0.0, 3.0], atol=1e-12)
    assert path.duration == 60.0
    h = path.initial_heading()
    assert h.yaw == pytest.approx(math.atan2(0.18 * 0.4 * math.pi, 0.385))
    assert h.pitch < 0.0  # descending


@pytest.mark.parametrize("path", [p1(), p2()], ids=["p1", "p2"])
def test_path_velocity_is_derivative_and_shapes(path):
    t = np.linspace(0.0, path.duration, 7)
    h = 1e-6
    fd = (path.position(t + h) - path.position(t - h)) / (2 * h)
    np.testing.assert_allclose(path.velocity(t), fd, atol=1e-7)
    assert path.position(1.0).shape == (3,)
    assert path.position(np.zeros((2, 4))).shape == (2, 4, 3)


def test_from_callable_scalar_function_and_fd_velocity():
    path = from_callable(lambda t: [math.cos(t), math.sin(t), 0.1 * t], 5.0, name="arc")
    np.testing.assert_allclose(path.velocity(np.array([0.0, 1.0])), [[0, 1, 0.1], [-math.sin(1), math.cos(1), 0.1]],
                               atol=1e-8)
    assert path.name == "arc" and path.duration == 5.0
    with pytest.raises(ValueError, match="3 coordinates"):
        from_callable(lambda t: [t, t], 1.0)


def write(tmp_path, text, name="path.csv"):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_csv_good_file(tmp_path):
    f = write(tmp_path, "# a user path\nz, note ,T,X,Y\n0,a,0,0,0\n0.5,b,2,2,1\n\n1,c,4,2,3\n")
    path = from_csv(f)
    assert path.name == "path" and path.duration == 4.0
    np.testing.assert_allclose(path.position(1.0), [1.0, 0.5, 0.25])  # linear between rows
    np.testing.assert_allclose(path.velocity(1.0), [1.0, 0.5, 0.25])  # segment slope
    np.testing.assert_allclose(path.velocity(2.0), [0.0, 1.0, 0.25])  # right segment at a knot
    np.testing.assert_allclose(path.position(10.0), [2.0, 3.0, 1.0])  # end held
    np.testing.assert_allclose(path.velocity(10.0), [0.0, 0.0, 0.0])
    assert get_path(str(f)).duration == 4.0


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "empty"),
        ("\n# only a comment\n", "empty"),
        ("t,x,y\n0,0,0\n1,1,1\n", r"missing column\(s\) z"),
        ("t,x,y,z\n0,0,0,0\n1,abc,0,0\n", r"line 3, column 'x': 'abc' is not a number"),
        ("t,x,y,z\n0,0,0,0\n1,0,nan,0\n", r"line 3, column 'y': 'nan' is not finite"),
        ("t,x,y,z\n0,0,0,0\n1,0,0,inf\n", r"line 3, column 'z': 'inf' is not finite"),
        ("t,x,y,z\n0,0,0,0\n1,0,0\n", r"line 3, column 'z': missing value"),
        ("t,x,y,z\n0,0,0,0\n1,0,0,0\n1,1,0,0\n", r"line 4, column 't'.*strictly increasing"),
        ("t,x,y,z\n0,0,0,0\n2,0,0,0\n1,1,0,0\n", r"line 4, column 't'.*strictly increasing"),
        ("t,x,y,z\n0.5,0,0,0\n1,0,0,0\n", r"line 2, column 't': t must start at 0"),
        ("t,x,y,z\n0,0,0,0\n", "at least 2 data rows, got 1"),
        ("t,x,y,z,x\n0,0,0,0,0\n1,0,0,0,0\n", "'x' appears 2 times"),
    ],
)
def test_csv_errors_name_the_problem(tmp_path, text, match):
    f = write(tmp_path, text)
    with pytest.raises(ValueError, match=match) as info:
        from_csv(f)
    assert "path.csv" in str(info.value)


def test_csv_missing_file_and_directory(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothere.csv"):
        from_csv(tmp_path / "nothere.csv")
    with pytest.raises(FileNotFoundError, match="nothere.csv"):
        get_path(str(tmp_path / "nothere.csv"))
    with pytest.raises(ValueError, match="is a directory"):
        from_csv(tmp_path)


def test_registry():
    assert set(PATHS) == {"p1", "p2"}
    assert get_path("P2") is PATHS["p2"]
    with pytest.raises(ValueError, match="p1, p2"):
        get_path("p3")
    with pytest.raises(TypeError):
        PATHS["p3"] = p1()


# --- metrics ---------------------------------------------------------------------------

def second_order_step(t, zeta, wn):
    wd = wn * math.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))


def exact_settling(zeta, wn, band):
    """Last crossing of |y - 1| = band, from a fine scan refined by bisection."""
    t = np.linspace(0.0, 40.0 / (zeta * wn), 400001)
    out = np.flatnonzero(np.abs(second_order_step(t, zeta, wn) - 1) > band)[-1]
    lo, hi = t[out], t[out + 1]
    f = lambda s: abs(second_order_step(np.array(s), zeta, wn) - 1) - band  # noqa: E731
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def test_rmse_of_sine():
    t = np.linspace(0.0, 10.0, 10000, endpoint=False)  # 5 whole periods
    e = np.stack([0.3 * np.sin(math.pi * t), 0.4 * np.cos(math.pi * t), np.full_like(t, 0.1)], axis=-1)
    np.testing.assert_allclose(rmse(e), [0.3 / math.sqrt(2), 0.4 / math.sqrt(2), 0.1], rtol=1e-12)
    assert rmse(e[:, 0]) == pytest.approx(0.3 / math.sqrt(2))
    assert rmse_3d(e) == pytest.approx(math.sqrt(0.045 + 0.08 + 0.01))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_overshoot_and_settling_of_second_order_step(sign):
    zeta, wn, y0, step = 0.3, 2.0, 0.5, sign * 2.0
    t = np.arange(0.0, 20.0, 1e-3)
    y = y0 + step * second_order_step(t, zeta, wn)
    os_exact = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert overshoot(y, setpoint=y0 + step) == pytest.approx(os_exact, abs=1e-3)
    ts = settling_time(t, y, setpoint=y0 + step)
    assert ts == pytest.approx(exact_settling(zeta, wn, 0.02), abs=1e-4)
    ts5 = settling_time(t, y, setpoint=y0 + step, band_abs=0.05 * abs(step))
    assert ts5 == pytest.approx(exact_settling(zeta, wn, 0.05), abs=1e-4)
    # Delayed step: time measured from t_step.
    assert settling_time(t + 3.0, y, setpoint=y0 + step, t_step=3.0) == pytest.approx(ts, abs=1e-9)


def test_settling_never_and_always():
    t = np.linspace(0.0, 10.0, 1001)
    y = 1.0 + 0.5 * np.sin(2 * t)  # keeps ringing: never settles
    assert settling_time(t, y, setpoint=1.0, initial=0.0) is None
    assert settling_time(t, np.full_like(t, 1.001), setpoint=1.0, initial=0.0) == 0.0
    assert overshoot(np.array([0.0, 0.5, 0.9, 1.0]), setpoint=1.0) == 0.0
    with pytest.raises(ValueError, match="peak_deviation"):
        overshoot(np.ones(3), setpoint=1.0)
    assert peak_deviation(np.array([0.0, 0.1, -0.3]), setpoint=0.0) == pytest.approx(0.3)


def test_steady_state_error():
    t = np.linspace(0.0, 20.0, 2001)
    y = np.where(t < 10, 0.0, 0.95)
    assert steady_state_error(t, y, setpoint=1.0, window=5.0) == pytest.approx(0.05)
    assert steady_state_error(t, y, setpoint=np.full_like(t, 0.9), window=2.0) == pytest.approx(-0.05)


# --- autopilot -------------------------------------------------------------------------

def meas(position=(0, 0, 0), euler=(0, 0, 0), u=0.0):
    return Measurement(np.array(position, float), np.array(euler, float), u)


def test_autopilot_channel_signs():
    ap = Autopilot()
    ap.hold(speed=0.3, yaw=10 * DEG, pitch=10 * DEG, roll=10 * DEG)
    c = ap.update(0.0, meas(u=0.1))
    assert c.speed_drive > ap.config.speed.u0  # faster -> more amplitude
    assert c.turn_bias_rad > 0.0  # psi_dot > 0 wanted -> positive bias
    assert c.ballast_x_m < 0.0  # nose up -> ballast aft (forward pitches the nose down)
    assert c.ballast_y_m > 0.0  # roll to starboard -> ballast to starboard


def test_autopilot_open_loop_channels_and_sample_and_hold():
    ap = Autopilot()
    ap.hold(yaw=lambda t: 0.2 if t >= 0.02 else 0.0)  # a stair, as for D16
    commands = [ap.update(k * 0.001, meas()) for k in range(50)]
    biases = [c.turn_bias_rad for c in commands]
    assert len(set(biases[:10])) == 1 and all(b == 0.0 for b in biases[:20])
    assert biases[20] > 0 and biases[20:30] == [biases[20]] * 10  # new value once per T_s
    assert all(c.speed_drive == ap.config.speed.u0 and c.ballast_x_m == 0.0 for c in commands)
    assert ap.last_references.speed is None and ap.last_references.yaw == 0.2
    with pytest.raises(ValueError, match="backwards"):
        ap.update(0.01, meas())
    ap.reset(command=Command(speed_drive=1.5))
    assert ap.command.speed_drive == 1.5


def test_autopilot_beat_averaged_speed():
    ap = Autopilot()
    ap.hold(speed=0.2)
    w = 2 * math.pi * 2.857
    us = [0.2 + 0.01 * math.sin(w * k * 0.01) for k in range(100)]
    for k, u in enumerate(us):
        ap.update(k * 0.01, meas(u=u))
    assert ap.last_references.speed_feedback == pytest.approx(np.mean(us[-35:]), abs=1e-15)
    assert abs(ap.last_references.speed_feedback - 0.2) < 2e-4  # ripple averaged out


def test_autopilot_validation():
    with pytest.raises(ValueError, match="speed.sample_time"):
        AutopilotConfig(speed=RLCGains(sample_time=0.02))
    with pytest.raises(ValueError, match="euler_ned"):
        Measurement([0, 0, 0], [0, 0], 0.0)
    with pytest.raises(ValueError, match="position_ned"):
        Measurement([0, 0, float("nan")], [0, 0, 0], 0.0)


def toy_track(path, config, *, dt=0.01):
    """Unicycle in 3-D with first-order speed / yaw-rate / attitude response to the commands."""
    g_v, tau_v, g_r, tau_r, g_tilt, tau_tilt = 0.2, 0.3, 3.3, 0.2, 30.8, 0.3
    ap = Autopilot(config, path=path)
    h = path.initial_heading()
    pos, psi, theta, phi = path.position(0.0), h.yaw, h.pitch, 0.0  # D13: on the path, aligned,
    u, r = float(np.linalg.norm(path.velocity(0.0))), 0.0  # at reference speed
    ap.reset(command=Command(speed_drive=u / g_v))
    w_beat = 2 * math.pi * 2.857
    err = []
    for k in range(int(round(path.duration / dt))):
        t = k * dt
        c = ap.update(t, Measurement(pos, np.array([phi, theta, psi]), u + 0.01 * math.sin(w_beat * t)))
        u += dt * (g_v * c.speed_drive - u) / tau_v
        r += dt * (g_r * c.turn_bias_rad - r) / tau_r
        psi += dt * r
        theta += dt * (-g_tilt * c.ballast_x_m - theta) / tau_tilt
        phi += dt * (g_tilt * c.ballast_y_m - phi) / tau_tilt
        pos = pos + dt * u * np.array([math.cos(theta) * math.cos(psi), math.cos(theta) * math.sin(psi),
                                       -math.sin(theta)])
        err.append(path.position(t + dt) - pos)
    return np.array(err), ap


def test_autopilot_tracks_p2_on_toy_plant_pure_pursuit():
    # Eq. (23) pure pursuit steers at a point ~v/zeta = 0.1 m ahead, so the lateral loop
    # gain is ~v/0.1 = 4 1/s: it needs a yaw loop well above the starting design's 0.7 rad/s
    # (docs/model.md, "Parameters").
    wn, zeta_cl, g_r = 3.0, 0.7, 3.3
    yaw = RLCGains.from_pi(kp=2 * zeta_cl * wn / g_r, ki=wn**2 / g_r, u_min=-20 * DEG, u_max=20 * DEG,
                           wrap_error=True)
    err, ap = toy_track(p2(), AutopilotConfig(yaw=yaw))
    assert np.all(rmse(err) <= 0.15) and rmse_3d(err) <= 0.2  # Table 3 tolerance, docs/validation.md, "The paper's claims"
    assert np.max(np.linalg.norm(err, axis=1)) < 0.4
    assert abs(ap.command.ballast_y_m) < 1e-3  # roll held at 0


def test_autopilot_tracks_p2_on_toy_plant_lookahead():
    # The look-ahead variant steers at path(t + 1.5 s): stable with the starting yaw loop
    # (docs/model.md, "Parameters").
    err, _ = toy_track(p2(), AutopilotConfig(lookahead_time=1.5))
    assert np.all(rmse(err) <= 0.15) and rmse_3d(err) <= 0.2


def test_control_layer_does_not_import_mujoco():
    import subprocess
    import sys

    code = "import sys, robofish_mj.control; assert 'mujoco' not in sys.modules, 'mujoco imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_autopilot_samples_every_period_despite_clock_drift():
    """d.time is a running sum of dt: after ~40 s it is off k T_s by more than 1e-11 s. Called once per
    T_s (as ClosedLoop does), the autopilot must sample every time (it skipped samples there while its
    tolerance was 1e-9 T_s, and held the old command for a whole period)."""
    from robofish_mj.control.autopilot import Autopilot, Measurement

    ap = Autopilot()
    ap.hold(speed=0.2, yaw=0.0)
    meas = Measurement([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.1)
    t, samples, last = 0.0, 0, None
    for i in range(64000):  # 64 s of 1 ms steps, time accumulated as MuJoCo does
        if i % 10 == 0:
            ap.update(t, meas)
        if ap.last_references is not last:
            samples += 1
            last = ap.last_references
        t += 0.001
    assert abs(t - 64.0) > 1e-11  # the drift is there
    assert samples == 6400


def test_ring_mean_is_the_mean_of_the_last_samples():
    from robofish_mj.control.core import ring_mean, ring_push

    rng = np.random.default_rng(3)
    buf = np.zeros((5, 2))
    seen = []
    count = 0
    for _ in range(12):
        row = rng.normal(size=2)
        seen.append(row)
        count = ring_push(buf, count, row)
        for window in (1, 3, 5, 9):
            k = min(window, len(seen), 5)
            expected = np.mean(np.array(seen[-k:]), axis=0)
            assert [ring_mean(buf, count, j, window) for j in range(2)] == pytest.approx(expected, abs=1e-15)


def test_guidance_coincident_arrays_and_nan():
    near = np.zeros((2, 3))
    g = guidance(near, near, coincident=(np.array([0.1, 0.2]), np.array([0.3, 4.0])))
    np.testing.assert_allclose(g.theta_ref, [0.1, 0.2])
    np.testing.assert_allclose(g.psi_ref, [0.3, 4.0 - 2 * math.pi])  # wrapped
    g = guidance([1, 1, 1], [1, 1, 1], coincident=(math.nan, math.nan))  # given: returned as given
    assert math.isnan(g.theta_ref) and math.isnan(g.psi_ref) and g.v_ref == 0.0
    g = guidance([1, 1, 1], [1, 1, 1])  # none given: the atan2(0, 0) = 0 convention
    assert (g.theta_ref, g.psi_ref) == (0.0, 0.0)


def test_horizontal_curvature_of_circles_and_lines():
    """kappa = +1/R on a circle turned clockwise seen from above (psi increasing in NED), -1/R the other
    way, 0 on a straight climb: the sign a positive turning bias gives."""
    from robofish_mj.control.guidance import horizontal_curvature

    R, v = 0.8, 0.3
    w = v / R
    t = np.linspace(0.0, 20.0, 41)
    for sign in (1.0, -1.0):
        vel = lambda tt, s=sign: np.stack([v * np.cos(s * w * tt), v * np.sin(s * w * tt), 0.05 + 0 * tt], axis=-1)
        np.testing.assert_allclose(horizontal_curvature(vel, t), sign / R, rtol=1e-3)
    line = lambda tt: np.stack([0.2 + 0 * tt, 0.1 + 0 * tt, -0.1 + 0 * tt], axis=-1)
    np.testing.assert_allclose(horizontal_curvature(line, t), 0.0, atol=1e-12)
    still = lambda tt: np.stack([0 * tt, 0 * tt, 0.1 + 0 * tt], axis=-1)  # vertical only: no heading
    assert np.all(horizontal_curvature(still, t) == 0.0)


def test_turn_feedforward_adds_the_curve_and_keeps_the_yaw_limits():
    """In path mode the turning bias is the yaw PI's output plus turn_feedforward * kappa, clipped to
    the yaw channel's limits; with no feed-forward it is the PI's output alone."""
    from dataclasses import replace

    from robofish_mj.control import paths
    from robofish_mj.control.core import turn_with_feedforward

    assert turn_with_feedforward(0.1, 0.05, -0.3, 0.3) == pytest.approx(0.15)
    assert turn_with_feedforward(0.2, 0.5, -0.3, 0.3) == 0.3
    assert turn_with_feedforward(-0.2, -0.5, -0.3, 0.3) == -0.3
    R, v = 1.0, 0.3
    circle = paths.from_callable(lambda t: np.array([R * np.sin(v * t / R), R * (1 - np.cos(v * t / R)), 0 * t]).T
                                 if np.ndim(t) else np.array([R * np.sin(v * t / R), R * (1 - np.cos(v * t / R)), 0.0]),
                                 30.0, name="circle")
    m = Measurement([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], v)
    plain = Autopilot(AutopilotConfig())
    plain.follow(circle)
    base = plain.update(0.0, m).turn_bias_rad
    ff = Autopilot(replace(AutopilotConfig(), turn_feedforward=0.12))
    ff.follow(circle)
    assert ff.update(0.0, m).turn_bias_rad == pytest.approx(base + 0.12 / R, abs=1e-4)


# --- filters, the speed map, the tracking configurations -------------------------------

def test_attitude_filter_means_over_its_windows_and_unwraps_yaw():
    """Roll raw (0 s window), pitch a 2-sample mean, yaw a 3-sample mean of the unwrapped heading: a mean
    across +-pi is near pi, not 0, and comes back wrapped to (-pi, pi]."""
    from robofish_mj.control.filters import AttitudeFilter

    f = AttitudeFilter((0.0, 0.02, 0.03), sample_time=0.01)
    f.reset(yaw=3.1)
    out = [f((0.1 * k, 0.2 * k, y)) for k, y in enumerate((3.1, -3.1, 3.1))]
    assert out[2][0] == pytest.approx(0.2)
    assert out[2][1] == pytest.approx(0.5 * (0.2 + 0.4))
    yaw_mean = (3.1 + (2 * math.pi - 3.1) + 3.1) / 3.0
    assert out[2][2] == pytest.approx(math.remainder(yaw_mean, 2 * math.pi))
    assert abs(out[2][2]) > 3.0
    f.reset()
    assert f((0.0, 0.0, 0.5))[2] == pytest.approx(0.5)  # history forgotten


def test_speed_map_is_the_measured_table_interpolated():
    from robofish_mj.control.speed_map import _DRIVE_TABLE, speed_to_drive

    speeds, drives = _DRIVE_TABLE
    assert [speed_to_drive(v) for v in speeds] == list(drives)
    assert np.all(np.diff(speeds) > 0) and np.all(np.diff(drives) > 0)  # one drive per speed
    assert speed_to_drive(0.5 * (speeds[4] + speeds[5])) == pytest.approx(0.5 * (drives[4] + drives[5]))
    assert speed_to_drive(1.0) == drives[-1] and speed_to_drive(-0.1) == 0.0  # held at the table's ends


def test_tracking_configurations():
    from dataclasses import replace

    from robofish_mj.control import tracking
    from robofish_mj.control.autopilot import yaw_gains

    ours = tracking.track_config()
    assert (ours.lookahead_time, ours.speed_law, ours.zeta) == (tracking.TRACK_LOOKAHEAD, "along_track",
                                                                tracking.TRACK_ZETA)
    assert ours.yaw == yaw_gains(tracking.TRACK_YAW_WN, tracking.TRACK_YAW_ZETA)
    assert tracking.guidance_config("ours") == ours
    assert tracking.guidance_config("paper") == AutopilotConfig()
    base = replace(AutopilotConfig(), v_max=0.3)
    assert tracking.track_config(base).v_max == 0.3
    with pytest.raises(ValueError, match="guidance must be one of ours, paper; got 'pure'"):
        tracking.guidance_config("pure")


# --- the NumPy array laws equal their scalar cores elementwise -------------------------------
def _edge_angles(rng, n):
    """Random angles over several turns plus the branch edges of the wrap (+-pi, +-3 pi, 0, -0)."""
    edges = np.array([math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 0.0, -0.0, np.nextafter(-math.pi, 0.0),
                      np.nextafter(math.pi, 4.0), 1e-300, -1e-300])
    return np.concatenate([rng.uniform(-20.0, 20.0, n), edges])


def test_array_laws_equal_the_scalar_cores():
    """wrap bit for bit; the atan2 laws to 1e-15 (NumPy's arctan2 and hypot round differently from math's
    in the last bit on ~7 % and ~0.6 % of random inputs)."""
    from robofish_mj.control import arrays, core

    rng = np.random.default_rng(7)
    a = _edge_angles(rng, 2000)
    np.testing.assert_array_equal(arrays.wrap_array(a), [core.wrap_scalar(float(x)) for x in a])
    d = rng.normal(size=(2000, 3))
    d[:5] = [(0, 0, 0), (0, 0, 1), (-1, 0, 0), (0, -0.0, 0), (1e-320, 0, -1)]
    psi, theta = arrays.tangent_array(d[:, 0], d[:, 1], d[:, 2])
    want = np.array([core.tangent_core(*map(float, row)) for row in d])
    np.testing.assert_allclose(np.column_stack([psi, theta]), want, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.signbit(theta[:5]), np.signbit(want[:5, 1]))  # -0.0 where the core gives it
    p, q = rng.normal(size=(2000, 3)), rng.normal(size=(2000, 3))
    q[:20] = p[:20] + rng.normal(scale=1e-4, size=(20, 3))  # some within min_distance
    for use in (False, True):
        got = np.column_stack(arrays.pursuit_array(p, q, 4.0, 0.45, use, 0.1, 3.5, 1e-3))
        want = np.array([core.pursuit_core(*p[i], *q[i], 4.0, 0.45, use, 0.1, 3.5, 1e-3) for i in range(len(p))])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    assert np.any(np.linalg.norm(q - p, axis=1) < 1e-3)  # the coincident branch is exercised


@pytest.mark.parametrize("wrap, rate_step", [(False, -1.0), (True, 0.05), (False, 0.0)])
def test_rlc_array_equals_rlc_core_bit_for_bit(wrap, rate_step):
    from robofish_mj.control import arrays, core

    rng = np.random.default_rng(3)
    n = 3000
    u_prev = rng.uniform(-1.5, 1.5, n)
    e_prev = rng.uniform(-4.0, 4.0, n)
    e_prev[::7] = np.nan  # first samples
    ref = _edge_angles(rng, n - 10) if wrap else rng.uniform(-3, 3, n)
    y = rng.uniform(-3.0, 3.0, n)
    gains = (0.8, 0.3, 0.2, 1.5, 0.7, 0.01, -1.0, 1.0, rate_step, -1.0, wrap)
    got = np.column_stack(arrays.rlc_array(u_prev, e_prev, ref, y, *gains))
    want = np.array([core.rlc_core(u_prev[i], e_prev[i], ref[i], y[i], *gains) for i in range(n)], dtype=float)
    np.testing.assert_array_equal(got, want)
    assert 0 < got[:, 3].sum() < n  # some outputs saturate, some do not


def test_array_calls_of_the_public_laws_use_the_array_versions():
    """guidance, wrap_angle and rlc_step on arrays give what their scalar calls give, element by element
    (guidance to 1e-15: NumPy's arctan2)."""
    from robofish_mj.control.guidance import wrap_angle

    rng = np.random.default_rng(5)
    p, q = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    g = guidance(p, q, zeta=3.0, v_max=0.4)
    for i in range(50):
        np.testing.assert_allclose([x[i] for x in g], guidance(p[i], q[i], zeta=3.0, v_max=0.4), rtol=0, atol=1e-15)
    a = rng.uniform(-10, 10, 50)
    assert np.array_equal(wrap_angle(a), [wrap_angle(float(x)) for x in a])
    gains = RLCGains(k_c=0.5, wrap_error=True)
    state = rlc_initial_state(gains)
    r, y = rng.uniform(-3, 3, 50), rng.uniform(-3, 3, 50)
    u, st = rlc_step(gains, state, r, y)
    for i in range(50):
        ui, sti = rlc_step(gains, state, float(r[i]), float(y[i]))
        assert u[i] == ui and st.e_prev[i] == sti.e_prev and bool(st.saturated[i]) == sti.saturated
