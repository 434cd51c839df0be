"""Property-based tests (hypothesis, issue 8): params, actions, divergence detection.

* any params inside the validated ranges either compile and swim 0.2 s with the
  hydrodynamics installed (finite state, no MuJoCo warning) or are refused by a
  cross-field check with a ValueError naming the field;
* a value outside its range raises ValueError naming the field;
* task actions: NaN / +-inf are refused with ValueError (state untouched), finite
  extremes are clipped to the spec, never a NaN state;
* a forced blow-up raises DivergenceError naming the time and the cause.
"""

import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from robofish_mj import tasks
from robofish_mj.params import DEFAULT, MAX_TIMESTEP
from robofish_mj.plant import DivergenceError
from robofish_mj.openloop import OpenLoop

SETTINGS = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

# section__field -> (entries (0 = scalar), lo, hi): inside params.py's validated ranges.
RANGES = {
    "geometry__link_lengths": (5, 0.005, 0.1),
    "geometry__hull_half_widths": (4, 0.003, 0.03),
    "geometry__hull_half_heights": (4, 0.003, 0.04),
    "geometry__fin_thickness": (0, 0.0003, 0.003),
    "masses__density_ratio": (0, 0.5, 2.0),
    "masses__ballast_mass_x": (0, 0.0, 0.02),
    "masses__ballast_mass_y": (0, 0.0, 0.02),
    "masses__ballast_depth": (0, 0.0, 0.02),
    "masses__cg_below_cb": (0, 0.0, 0.015),
    "fluid__density": (0, 1.0, 2000.0),
    "fluid__viscosity": (0, 0.0, 1.0),
    "fluid__gravity": (0, 0.0, 100.0),
    "fluid__inflow_speed": (0, 0.0, 2.0),
    "fin__span": (0, 0.001, 0.5),
    "fin__half_chord": (0, 0.001, 0.25),
    "fin__stiffness": (0, 0.0, 0.5),
    "fin__damping": (0, 0.0, 1.0),
    "fin__range_deg": (0, 1.0, 90.0),
    "fin__reactive_scale": (0, 0.0, 2.0),
    "fin__lift_scale": (0, 0.0, 2.0),
    "servo__kp": (0, 0.01, 100.0),
    "servo__kd": (0, 0.0, 10.0),
    "servo__torque_limit": (0, 0.001, 10.0),
    "servo__spring_stiffness": (0, 0.0, 10.0),
    "servo__joint_damping": (0, 0.0, 1.0),
    "servo__armature": (0, 0.0, 1.0),
    "servo__range_deg": (0, 1.0, 90.0),
    "ballast__stroke_x": (0, 0.001, 0.02),
    "ballast__stroke_y": (0, 0.001, 0.012),
    "ballast__kp": (0, 0.01, 1e4),
    "ballast__kv": (0, 0.0, 1e3),
    "gait__frequency": (0, 0.01, 10.0),
    "gait__amplitudes_deg": (3, 0.0, 45.0),
    "gait__phase_lag": (0, -math.pi, math.pi),
    "gait__turn_bias_deg": (0, 0.0, 45.0),
    "gait__torque_amplitude": (0, 0.0, 0.5),
    "gait__torque_phase_lag": (0, -math.pi, math.pi),
    "gait__ramp_time": (0, 0.0, 10.0),
    "gait__wave_amplitude_scale": (0, 0.0, 3.0),
}
SECTIONS = ("geometry", "masses", "fluid", "fin", "servo", "ballast", "gait")


@pytest.fixture(autouse=True)
def _mujoco_log_in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT


def _value(draw, key):
    n, lo, hi = RANGES[key]
    x = st.one_of(st.just(lo), st.just(hi), st.floats(lo, hi, allow_nan=False))
    return tuple(draw(x) for _ in range(n)) if n else draw(x)


@st.composite
def valid_changes(draw):
    keys = draw(st.lists(st.sampled_from(sorted(RANGES)), min_size=1, max_size=3, unique=True))
    kw = {k: _value(draw, k) for k in keys}
    kw["servo__drive"] = draw(st.sampled_from(["servo", "torque"]))
    kw["fluid__inflow"] = draw(st.sampled_from(["relative", "fixed"]))
    kw["integrator"] = draw(st.sampled_from(sorted(MAX_TIMESTEP)))
    kw["timestep"] = draw(st.one_of(st.just(MAX_TIMESTEP[kw["integrator"]]),
                                    st.floats(2e-4, MAX_TIMESTEP[kw["integrator"]])))
    return kw


@SETTINGS
@given(kw=valid_changes(), gait=st.sampled_from(["forward", "ccw", "cw"]))
def test_valid_params_compile_and_step(kw, gait):
    try:
        p = DEFAULT.replace(**kw)  # cross-field checks (e.g. explicit integrators' damping limits)
        run = OpenLoop(p, gait=gait, duration=0.2)  # compiles the model (robofish_mj.model.load)
    except ValueError as exc:  # a cross-field check (params or model.derive): it must name a params field
        assert re.search(rf"\b({'|'.join(SECTIONS)})\.\w+", str(exc)), str(exc)
        return
    with run:
        run.finish()
    d = run.data
    assert not np.any(d.warning.number)
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
    assert d.time == pytest.approx(0.2, abs=p.timestep)  # nstep = round(duration / timestep)


@st.composite
def invalid_change(draw):
    key = draw(st.sampled_from(sorted(RANGES)))
    n, lo, hi = RANGES[key]
    span = max(hi - lo, 1.0)
    bad = draw(st.one_of(
        st.just(math.nan), st.just(math.inf), st.just(-math.inf), st.just("abc"),
        st.floats(hi + 1e-6 * span + 1e3 * span, 1e12) if key != "fluid__density" else st.floats(2001.0, 1e12),
        st.floats(-1e12, -1e-3),
    ))
    if n:
        vals = [lo] * n
        vals[draw(st.integers(0, n - 1))] = bad
        bad = tuple(vals)
    return key, bad


@SETTINGS
@given(change=invalid_change())
def test_invalid_params_raise_value_error_naming_the_field(change):
    key, bad = change
    lo = RANGES[key][1]
    # a phase lag in [-pi, pi] is valid whatever the drawn sign: not an invalid example (discarded, counted)
    assume(not (key.endswith("phase_lag") and isinstance(bad, float) and -math.pi <= bad <= math.pi))
    assume(not (isinstance(bad, float) and math.isfinite(bad) and bad < 0 <= lo and lo == 0.0
                and key.endswith("phase_lag")))
    section, field = key.split("__")
    with pytest.raises(ValueError, match=rf"{section}\.{field}"):
        DEFAULT.replace(**{key: bad})


def test_bad_choices_and_types_name_the_field():
    for kw, name in (({"servo__drive": "jet"}, "servo.drive"), ({"fluid__inflow": "wind"}, "fluid.inflow"),
                     ({"integrator": "leapfrog"}, "integrator"), ({"timestep": math.nan}, "timestep"),
                     ({"geometry__link_lengths": (0.04,) * 4}, "geometry.link_lengths")):
        with pytest.raises(ValueError, match=re.escape(name)):
            DEFAULT.replace(**kw)


# --- actions -------------------------------------------------------------------------------
ACTION_CASES = [(name, "command") for name in tasks.ALL_TASKS] + [("swim", "torque"), ("track_p2", "torque")]


_ENVS: dict = {}


@pytest.fixture(scope="module", autouse=True)
def _close_envs():
    """The action properties reuse one environment per (task, action mode); close them all after."""
    yield
    for env in _ENVS.values():
        env.close()
    _ENVS.clear()


def _env(name, action):
    if (name, action) not in _ENVS:
        kw = {"random": 0, "action": action}
        if name == "track":
            kw["path"] = "p1"
        env = tasks.load(name, task_kwargs=kw, environment_kwargs={"time_limit": 100.0})
        env.reset()
        _ENVS[name, action] = env
    return _ENVS[name, action]


ACTION_VALUE = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, 1e300, -1e300]))


@SETTINGS
@given(case=st.sampled_from(ACTION_CASES), data=st.data())
def test_extreme_actions_are_refused_or_clipped_never_nan(case, data):
    env = _env(*case)
    spec = env.action_spec()
    a = np.array(data.draw(st.lists(ACTION_VALUE, min_size=spec.shape[0], max_size=spec.shape[0])))
    qpos = env.physics.data.qpos.copy()
    t = env.physics.time()
    if not np.all(np.isfinite(a)):
        with pytest.raises(ValueError, match="finite"):
            env.step(a)
        np.testing.assert_array_equal(env.physics.data.qpos, qpos)  # nothing applied
        assert env.physics.time() == t
        return
    ts = env.step(a)
    assume(not ts.first())  # the previous episode ended and step() reset: nothing to check (discarded)
    assert env.physics.time() == pytest.approx(t + 0.01)
    for v in ts.observation.values():
        assert np.all(np.isfinite(v))
    if case[1] == "command":
        np.testing.assert_array_equal(env.task.command, np.clip(a, spec.minimum, spec.maximum))


# --- divergence detection ------------------------------------------------------------------
MSG = r"simulation diverged at t = (\d+\.\d{3}) s: "


@pytest.mark.parametrize("inject,cause", [("nan_qpos", "MuJoCo warning mjWARN_BADQPOS"),
                                          ("huge_qvel", "MuJoCo warning mjWARN_BADQ"),
                                          ("big_qvel", r"(\|qvel\| = |MuJoCo warning mjWARN_BADQ)")])
def test_task_blow_up_names_time_and_cause(inject, cause):
    env = tasks.load("swim", task_kwargs={"random": 0}, environment_kwargs={"time_limit": 1.0})
    try:
        env.reset()
        for _ in range(5):
            env.step(np.array([1.0, 0.0, 0.0, 0.0]))
        d = env.physics.data
        if inject == "nan_qpos":
            d.qpos[3] = np.nan
        elif inject == "huge_qvel":
            d.qvel[0] = 1e12
        else:
            d.qvel[0] = 5e3  # finite, below MuJoCo's 1e10: caught by the |qvel| check
        with pytest.raises(tasks.DivergenceError, match=MSG + cause) as info:
            env.step(np.array([1.0, 0.0, 0.0, 0.0]))
        t = float(re.match(MSG, str(info.value)).group(1))
        assert 0.05 <= t <= 0.061  # the step that blew up, not MuJoCo's reset time
        from dm_control.rl.control import PhysicsError

        assert isinstance(info.value, (PhysicsError, DivergenceError))
    finally:
        env.close()


def test_check_finite_catches_a_huge_finite_velocity():
    import mujoco

    from robofish_mj import model as fishmodel
    from robofish_mj.plant import check_finite

    m = fishmodel.load()
    d = mujoco.MjData(m)
    check_finite(d, 0.0)
    d.qvel[0] = 5e3
    with pytest.raises(DivergenceError, match=MSG + r"\|qvel\| = 5e\+03 > 1000"):
        check_finite(d, 1.25)


def test_open_loop_blow_up_names_time_and_cause():
    with OpenLoop(DEFAULT, gait="forward", duration=1.0) as run:
        run.advance_to(0.1)
        run.data.qpos[3] = np.nan
        with pytest.raises(DivergenceError, match=MSG + "MuJoCo warning mjWARN_BADQPOS") as info:
            run.finish()
    assert float(re.match(MSG, str(info.value)).group(1)) == pytest.approx(0.101, abs=0.0015)


def test_open_loop_nan_force_from_callback_is_reported():
    with OpenLoop(DEFAULT, gait="forward", duration=1.0) as run:
        run.advance_to(0.05)
        run.data.xfrc_applied[1, 0] = np.nan  # NaN force -> NaN qacc
        with pytest.raises(DivergenceError, match=MSG + "MuJoCo warning mjWARN_BADQACC"):
            run.finish()


def test_hydro_callback_error_surfaces_in_task_step(monkeypatch):
    env = tasks.load("swim", task_kwargs={"random": 0}, environment_kwargs={"time_limit": 1.0})
    try:
        env.reset()
        h = env.physics.hydro
        if h.native:
            pytest.skip("native callback: no Python exception to swallow")
        monkeypatch.setattr(type(h), "apply", lambda self, m, d: (_ for _ in ()).throw(ZeroDivisionError("boom")))
        with pytest.raises(RuntimeError, match=r"at t = \d+\.\d{3} s: hydrodynamics callback failed.*boom"):
            env.step(np.zeros(4))
    finally:
        env.close()
