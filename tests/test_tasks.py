"""dm-control task suite: invariants over every task (ARCHITECTURE rule 10, dm_control
suite/suite_test.py, dm_env's EnvironmentTestMixin on every task loaded with no options),
random targets and paths, and the autopilot-through-the-env cross-check with the CLI.

Generic checks use 0.1-0.3 s episodes (environment_kwargs time_limit).
"""

from __future__ import annotations

import gc
import math

import mujoco
import numpy as np
import pytest
from absl.testing import absltest
from dm_control.rl import control
from dm_env import test_utils

from robofish_mj import hydro
from robofish_mj import model as fishmodel
from robofish_mj import tasks
from robofish_mj.control import metrics, paths

slow = pytest.mark.slow
SHORT = {"time_limit": 0.1}
NO_NOISE = {"position_noise": 0.0, "heading_noise": 0.0}
DEFAULT_LIMITS = {"swim": 40.0, "heading": 40.0, "dive": 40.0, "track_p1": 60.0, "track_p2": 64.0, "track": 60.0}


def task_kwargs(name, **extra):
    kw = {"random": 0}
    if name == "track":
        kw["path"] = "p1"
    kw.update(extra)
    return kw


def random_actions(env, n, seed=1):
    spec = env.action_spec()
    rng = np.random.RandomState(seed)
    return [rng.uniform(spec.minimum, spec.maximum) for _ in range(n)]


@pytest.fixture(autouse=True)
def _no_leftover_callback():
    yield
    gc.collect()
    assert mujoco.get_mjcb_passive() is None, "a test left the hydrodynamics callback installed"


def bare_passive(mj_model, nstep=20):
    """Step mj_model from rest (its keyframe) with gravity off; return max |qfrc_passive|.

    Without the callback nothing moves, so springs, dampers and fluid forces stay exactly 0;
    with it, buoyancy (computed from the params' g, not the model's) shows up.
    """
    m = mj_model
    saved = m.opt.disableflags
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_GRAVITY)
    try:
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        peak = 0.0
        for _ in range(nstep):
            mujoco.mj_step(m, d)
            peak = max(peak, float(np.max(np.abs(d.qfrc_passive))))
        return peak
    finally:
        m.opt.disableflags = saved


def test_suite_names():
    assert set(tasks.ALL_TASKS) == set(DEFAULT_LIMITS)
    assert tuple(tasks.SUITE) == tasks.ALL_TASKS


@pytest.mark.parametrize("name", tasks.ALL_TASKS)
def test_specs_observations_rewards_time_limit(name):
    env = tasks.load(name, task_kwargs(name), SHORT)
    try:
        assert isinstance(env, control.Environment)
        assert isinstance(env.physics, tasks.Physics)
        assert env.control_timestep() == pytest.approx(0.01)
        aspec, ospec = env.action_spec(), env.observation_spec()
        assert aspec.shape == (4,)
        np.testing.assert_allclose(aspec.minimum, [0.0, -math.radians(20), -0.015, -0.012])
        np.testing.assert_allclose(aspec.maximum, [2.5, math.radians(20), 0.015, 0.012])
        ts = env.reset()
        assert ts.first()
        steps = 0
        for a in random_actions(env, 100):
            aspec.validate(a)
            for k, spec in ospec.items():
                v = ts.observation[k]
                assert v.shape == spec.shape and v.dtype == spec.dtype == np.float64, k
                assert np.all(np.isfinite(v)), (k, v)
            assert list(ts.observation) == list(ospec)
            if ts.last():
                break
            ts = env.step(a)
            steps += 1
            assert 0.0 <= ts.reward <= 1.0
            assert ts.last() == (steps == 10)
        assert steps == 10 and ts.last()
        assert env.physics.time() == pytest.approx(0.1)
        assert not np.any(env.physics.data.warning.number)
        if name.startswith("track"):
            o = ts.observation
            for k in ("reference", "path_error", "path_error_body", "reference_velocity_body"):
                assert o[k].shape == (3,)
            np.testing.assert_allclose(o["path_error"], o["reference"] - o["position"])
            to_body = env.physics.rotation_ned().T
            np.testing.assert_allclose(o["path_error_body"], to_body @ o["path_error"], atol=1e-12)
            np.testing.assert_allclose(o["reference_velocity_body"],
                                       to_body @ env.task.path.velocity(env.physics.time()), atol=1e-12)
    finally:
        env.close()


@pytest.mark.parametrize("name", tasks.ALL_TASKS)
def test_default_time_limit(name):
    env = tasks.load(name, task_kwargs(name))
    try:
        # dm_control keeps the limit as a step count (no public getter)
        assert env._step_limit * env.control_timestep() == pytest.approx(DEFAULT_LIMITS[name])
    finally:
        env.close()


@pytest.mark.parametrize("name", tasks.ALL_TASKS)
def test_same_seed_same_trajectory(name):
    def rollout(seed):
        env = tasks.load(name, task_kwargs(name, random=seed), {"time_limit": 0.2})
        try:
            ts = env.reset()
            states = [env.physics.get_state().copy()]
            obs = [np.concatenate(list(ts.observation.values()))]
            for a in random_actions(env, 20):
                ts = env.step(a)
                states.append(env.physics.get_state().copy())
                obs.append(np.concatenate(list(ts.observation.values())))
            assert ts.last()
            return np.array(states), np.array(obs)
        finally:
            env.close()

    s1, o1 = rollout(7)
    s2, o2 = rollout(7)
    assert np.array_equal(s1, s2) and np.array_equal(o1, o2)
    s3, _ = rollout(8)
    assert not np.array_equal(s1[0], s3[0])  # the seed moves the start


@pytest.mark.parametrize("name", tasks.ALL_TASKS)
def test_close_releases_callback(name):
    env = tasks.load(name, task_kwargs(name), SHORT)
    mj_model = env.physics.model.ptr
    other = fishmodel.load()
    env.reset()
    env.step(np.array([1.0, 0.0, 0.0, 0.0]))
    assert hydro.active(mj_model) is not None
    assert bare_passive(mj_model) > 1e-3  # positive control: buoyancy from the callback
    assert bare_passive(other) == 0.0  # another model is left alone while the env lives
    env.close()
    assert mujoco.get_mjcb_passive() is None
    assert hydro.active(mj_model) is None
    assert bare_passive(mj_model) == 0.0
    assert bare_passive(other) == 0.0
    env.close()  # idempotent


def test_garbage_collected_env_releases_callback():
    env = tasks.load("swim", {"random": 0}, SHORT)
    env.reset()
    assert mujoco.get_mjcb_passive() is not None
    del env
    gc.collect()
    assert mujoco.get_mjcb_passive() is None


def test_physics_copy_has_its_own_installation():
    env = tasks.load("swim", {"random": 0}, SHORT)
    env.reset()
    twin = env.physics.copy(share_model=True)
    env.close()
    assert hydro.active(twin.model.ptr) is not None
    twin.close()
    assert mujoco.get_mjcb_passive() is None


@pytest.mark.parametrize("name", tasks.ALL_TASKS)
def test_torque_action(name):
    env = tasks.load(name, task_kwargs(name, action="torque"), SHORT)
    try:
        spec = env.action_spec()
        m = env.physics.model
        ids = env.physics.fish_ids
        act = list(ids.servos) + list(ids.ballasts)
        assert spec.shape == (5,)
        np.testing.assert_array_equal(spec.minimum, m.actuator_ctrlrange[act, 0])
        np.testing.assert_array_equal(spec.maximum, m.actuator_ctrlrange[act, 1])
        assert spec.name.split(", ") == ["servo2", "servo3", "servo4", "ballast_x", "ballast_y"]
        ts = env.reset()
        for a in random_actions(env, 10):
            ts = env.step(a)
            np.testing.assert_array_equal(env.physics.data.ctrl[act], a)
            assert all(np.all(np.isfinite(v)) for v in ts.observation.values())
            assert 0.0 <= ts.reward <= 1.0
        assert ts.last()
    finally:
        env.close()


@pytest.mark.parametrize("native", [True, False])
def test_command_is_clipped_and_drives_the_ballast(native, monkeypatch):
    """Both plan paths (compiled, numpy): the command clipped, the ballast driven, a bad action's
    error, and nothing changed by a rejected action."""
    from robofish_mj.tasks.base import FishTask

    monkeypatch.setattr(FishTask, "native_plan", native)
    env = tasks.load("dive", {"random": 0}, SHORT)
    try:
        env.reset()
        env.step(np.array([9.0, 1.0, 1.0, -1.0]))
        np.testing.assert_allclose(env.task.command, [2.5, math.radians(20), 0.015, -0.012])
        ids = env.physics.fish_ids
        np.testing.assert_allclose(env.physics.data.ctrl[list(ids.ballasts)], [0.015, -0.012])
        with pytest.raises(ValueError, match="shape"):
            env.step(np.zeros(3))

        def state():
            t = env.task
            return (t.command, env.physics.data.ctrl.copy(), env.physics.data.qpos.copy(), t._plan.copy(),
                    t._phases.copy(), t._phase, t._omega, t._sub)

        before = state()
        for bad in (np.array([1.0, np.nan, 0.0, 0.0]), [np.inf, 0.0, 0.0, 0.0], np.zeros(5)):
            with pytest.raises(ValueError, match="finite" if len(bad) == 4 else "shape"):
                env.step(bad)
            for x, y in zip(before, state()):  # a rejected action changes nothing
                np.testing.assert_array_equal(x, y)
    finally:
        env.close()


def test_an_overriding_action_check_or_spec_is_used():
    """A subclass's ``_check_action`` runs instead of the compiled check (its errors and its values),
    and a ``_make_action_spec`` with scalar bounds clips as np.clip does."""
    from dm_env import specs

    from robofish_mj.tasks.base import make_environment
    from robofish_mj.tasks.swim import Swim

    class Strict(Swim):
        def _check_action(self, physics, action):
            a = np.nan_to_num(np.asarray(action, dtype=float))
            if a[0] > 2.0:
                raise ValueError("too fast")
            return np.clip(a, tasks.COMMAND_MINIMUM, tasks.COMMAND_MAXIMUM)

    class Scalar(Swim):
        def _make_action_spec(self, physics):
            return specs.BoundedArray(shape=(4,), dtype=np.float64, minimum=-0.01, maximum=0.01, name="narrow")

    env = make_environment(Strict(random=0), params=None, time_limit=0.1, environment_kwargs=None)
    try:
        env.reset()
        with pytest.raises(ValueError, match="too fast"):
            env.step(np.array([2.4, 0.0, 0.0, 0.0]))
        env.step(np.array([1.0, np.nan, 0.0, 0.0]))  # cleaned by the override, then applied
        np.testing.assert_array_equal(env.task.command, [1.0, 0.0, 0.0, 0.0])
    finally:
        env.close()
    env = make_environment(Scalar(random=0), params=None, time_limit=0.1, environment_kwargs=None)
    try:
        env.reset()
        a = np.array([1.0, -0.005, 0.3, -0.3])
        env.step(a)
        np.testing.assert_array_equal(env.task.command, np.clip(a, -0.01, 0.01))
    finally:
        env.close()


@pytest.mark.parametrize("name, yaw, pitch, speed", [
    ("track_p2", 0.0, -math.atan2(0.02, 0.4), math.hypot(0.4, 0.02)),
    ("track_p1", math.atan2(0.18 * 0.4 * math.pi, 0.385),
     -math.atan2(0.05, math.hypot(0.385, 0.18 * 0.4 * math.pi)), math.hypot(0.385, 0.18 * 0.4 * math.pi, 0.05)),
])
def test_track_starts_on_path_along_tangent(name, yaw, pitch, speed):
    env = tasks.load(name, {"random": 0, **NO_NOISE}, SHORT)
    try:
        ts = env.reset()
        o = ts.observation
        np.testing.assert_allclose(o["position"], [0, 0, 0], atol=1e-9)
        np.testing.assert_allclose(o["euler"], [0.0, pitch, yaw], atol=1e-9)
        np.testing.assert_allclose(o["velocity"][:3], [speed, 0, 0], atol=1e-9)
        np.testing.assert_allclose(o["path_error"], 0.0, atol=1e-9)
    finally:
        env.close()


def test_track_callable_and_csv(tmp_path):
    env = tasks.load("track", {"path": lambda t: (0.2 * t, 0.0, 0.05 * t), "duration": 2.0, "random": 0, **NO_NOISE})
    try:
        assert env._step_limit == 200
        o = env.reset().observation
        assert o["velocity"][0] == pytest.approx(math.hypot(0.2, 0.05), abs=1e-6)
        assert o["euler"][1] == pytest.approx(-math.atan2(0.05, 0.2), abs=1e-6)  # nose down: descending
    finally:
        env.close()
    csv = tmp_path / "line.csv"
    csv.write_text("t,x,y,z\n0,0,0,0\n5,1,1,0\n")
    env = tasks.load("track", {"path": str(csv), "random": 0, **NO_NOISE})
    try:
        assert env._step_limit * env.control_timestep() == pytest.approx(5.0)
        assert env.reset().observation["euler"][2] == pytest.approx(math.pi / 4, abs=1e-6)
    finally:
        env.close()


def test_unknown_task_lists_all():
    with pytest.raises(ValueError) as exc:
        tasks.load("swimm")
    for name in tasks.ALL_TASKS:
        assert name in str(exc.value)


def test_bad_options():
    with pytest.raises(ValueError, match="unknown task_kwargs"):
        tasks.load("swim", {"sped": 0.2})
    with pytest.raises(ValueError, match="action"):
        tasks.load("swim", {"action": "velocity"})
    with pytest.raises(ValueError, match="speed"):
        tasks.load("swim", {"speed": 2.0})
    with pytest.raises(ValueError, match="unknown environment_kwargs"):
        tasks.load("swim", environment_kwargs={"timelimit": 1.0})


@pytest.mark.parametrize("kwargs, match", [
    ({"path": 42}, "CSV file"),
    ({"duration": 0.0}, "duration"),
    ({"duration": math.inf}, "duration"),
    ({"path": lambda t: (t, 0.0, 0.0)}, "duration"),
    ({"path": lambda t: (t, 0.0), "duration": 5.0}, "3 coordinates"),
    ({"path": lambda t: (t, 0.0, 0.0), "duration": -1.0}, "duration"),
    ({"path": "p2", "duration": 5.0}, "only for a callable"),
    ({"path": "nowhere"}, "unknown path"),
])
def test_malformed_path(kwargs, match):
    with pytest.raises(ValueError, match=match):
        tasks.load("track", kwargs)


def test_missing_csv(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        tasks.load("track", {"path": str(tmp_path / "missing.csv")})


@pytest.mark.parametrize("name", tasks.ALL_TASKS)
def test_autopilot_policy_runs(name):
    env = tasks.load(name, task_kwargs(name), {"time_limit": 0.5})
    try:
        r = tasks.run(env, tasks.autopilot_policy(env))
        n = 51
        act, reward = r.extra["action"], r.extra["reward"]
        assert r.t.shape == (n,) and r.position_ned.shape == (n, 3) and act.shape == (n, 4)
        assert r.qpos.shape == (n, env.physics.model.nq) and r.tail_tip_ned.shape == (n, 3)
        assert np.all(np.isfinite(r.position_ned)) and np.all(np.isfinite(act[:-1]))
        assert np.all((reward[1:] >= 0) & (reward[1:] <= 1))
        spec = env.action_spec()
        assert np.all(act[:-1] >= spec.minimum) and np.all(act[:-1] <= spec.maximum)
    finally:
        env.close()


def test_autopilot_policy_needs_command_actions():
    env = tasks.load("swim", {"action": "torque", "random": 0}, SHORT)
    try:
        with pytest.raises(ValueError, match="command"):
            tasks.autopilot_policy(env)
    finally:
        env.close()


# closedloop.ClosedLoop reads the kinematics right after mj_step, i.e. of the state before the
# last integration (1 ms stale); environment_kwargs legacy_step=False gives the env the same
# read-out timing. With the default legacy_step=True the observations are fresh.
CLI_TIMING = {"legacy_step": False}


def test_autopilot_through_env_matches_closedloop_short():
    from robofish_mj.experiments import run_track

    env = tasks.load("track_p2", {"random": 0, **NO_NOISE}, {"time_limit": 2.0, **CLI_TIMING})
    try:
        r = tasks.run(env, tasks.autopilot_policy(env))
    finally:
        env.close()
    cli = run_track(paths.p2(), duration=2.0)
    np.testing.assert_allclose(r.t, cli.t, atol=1e-9)
    np.testing.assert_allclose(r.position_ned, cli.position, atol=1e-9)
    np.testing.assert_allclose(r.extra["action"][:-1], cli.command[1:], atol=1e-9)
    # the records agree where both record the same instant's state: fin thrust, tail tip, qpos
    for key in ("fin_thrust", "tail_tip_ned", "qpos"):
        np.testing.assert_allclose(getattr(r, key), getattr(cli.trajectory, key), atol=1e-9, err_msg=key)


@slow
def test_autopilot_through_env_reproduces_cli_track_p2(paper_tracks):
    """3-D RMSE of P2 through the env within 5 % of ``experiments.run_track`` (what ``robofish track p2`` runs;
    the session's run of it, conftest.py, shared with test_guidance.py)."""
    duration = 64.0
    cli = paper_tracks["p2"]
    assert cli.duration_s == duration
    # with the CLI's read-out timing, and with the env's default (fresh observations)
    for timing in (CLI_TIMING, {}):
        env = tasks.load("track_p2", {"random": 0, **NO_NOISE}, {"time_limit": duration, **timing})
        try:
            r = tasks.run(env, tasks.autopilot_policy(env))
        finally:
            env.close()
        assert r.t[-1] == pytest.approx(cli.t[-1])
        env_rmse = metrics.rmse_3d(r.extra["observations"]["path_error"])
        assert env_rmse == pytest.approx(cli.rmse_3d_m, rel=0.05), timing


# --- every task loads bare: dm_env's contract and dm_control's suite_test invariants ------------

def _bare_mixin_case(name):
    class Case(test_utils.EnvironmentTestMixin, absltest.TestCase):
        """dm_env's contract on ``tasks.load(name)`` with no options (random actions in the spec)."""

        def make_object_under_test(self):
            env = tasks.load(name)
            self.addCleanup(env.close)
            return env

        def make_action_sequence(self):
            return random_actions(self.object_under_test, 20)

    Case.__name__ = Case.__qualname__ = f"TestEnvironmentContract_{name}"
    return Case


for _name in tasks.ALL_TASKS:
    globals()[f"TestEnvironmentContract_{_name}"] = _bare_mixin_case(_name)
del _name


def trajectory(env, *, episodes, steps, seed=0):
    """dm_control suite_test's step_environment: ``episodes`` resets, up to ``steps`` random actions each."""
    rng = np.random.RandomState(seed)
    spec = env.action_spec()
    out = []
    for _ in range(episodes):
        ts = env.reset()
        out.append(ts)
        for _ in range(steps):
            ts = env.step(rng.uniform(spec.minimum, spec.maximum))
            out.append(ts)
            if ts.last():
                break
    return out


@pytest.mark.parametrize("name", tasks.ALL_TASKS)
def test_suite_invariants_bare(name):
    """suite_test.py on a bare load: rewards and discounts in [0, 1] (None first), observations
    never share memory across steps, no observation element is constant over two episodes,
    two resets start differently."""
    env = tasks.load(name, {"random": 0})
    try:
        steps = trajectory(env, episodes=2, steps=30)
        for ts in steps:
            if ts.first():
                assert ts.reward is None and ts.discount is None
            else:
                assert isinstance(ts.reward, float) and 0.0 <= ts.reward <= 1.0
                assert isinstance(ts.discount, float) and 0.0 <= ts.discount <= 1.0
        for a, b in zip(steps[:-1], steps[1:]):
            for k in a.observation:
                assert not np.may_share_memory(a.observation[k], b.observation[k]), k
        for k in env.observation_spec():
            stacked = np.array([ts.observation[k] for ts in steps])
            constant = np.all(stacked == stacked[0], axis=0)
            assert not np.any(constant), (k, constant)
        o1, o2 = env.reset().observation, env.reset().observation
        assert not all(np.array_equal(o1[k], o2[k]) for k in o1)
    finally:
        env.close()


@pytest.mark.parametrize("name", tasks.ALL_TASKS)
def test_flat_observation(name):
    env = tasks.load(name, {"random": 0}, {"flat_observation": True, "time_limit": 0.05})
    ref = tasks.load(name, {"random": 0}, {"time_limit": 0.05})
    try:
        assert set(env.observation_spec()) == {control.FLAT_OBSERVATION_KEY}
        flat = env.reset().observation[control.FLAT_OBSERVATION_KEY]
        parts = ref.reset().observation
        np.testing.assert_array_equal(flat, np.concatenate([parts[k] for k in parts]))
    finally:
        env.close()
        ref.close()


# --- random targets and paths -----------------------------------------------------------------

TARGETS = {
    "swim": lambda t: [t.target_speed],
    "heading": lambda t: [t.target_heading],
    "dive": lambda t: [t.target_pitch, t.target_roll],
    "track": lambda t: t.path.position(np.linspace(0.0, t.path.duration, 7)).ravel().tolist(),
}


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_bare_targets_follow_the_seed(name):
    """Same seed -> same targets / path and first observation; another seed or episode -> others."""
    def episodes(seed, n=2):
        env = tasks.load(name, {"random": seed}, SHORT)
        try:
            out = []
            for _ in range(n):
                o = env.reset().observation
                out.append((TARGETS[name](env.task), np.concatenate(list(o.values()))))
            return out
        finally:
            env.close()

    a, b, c = episodes(5), episodes(5), episodes(6)
    for (ta, oa), (tb, ob) in zip(a, b):
        assert ta == tb and np.array_equal(oa, ob)
    assert a[0][0] != c[0][0] and not np.array_equal(a[0][1], c[0][1])
    assert a[0][0] != a[1][0]  # every episode draws anew


def test_random_targets_in_range_and_given_targets_kept():
    from robofish_mj.tasks import dive, swim

    env = tasks.load("dive", {"random": 0}, SHORT)
    env_s = tasks.load("swim", {"random": 0}, SHORT)
    try:
        for _ in range(20):
            o = env.reset().observation
            assert np.all(np.abs(o["target_attitude"]) <= dive.RANDOM_TILT)
            np.testing.assert_array_equal(o["target_attitude"], [env.task.target_pitch, env.task.target_roll])
            v = env_s.reset().observation["target_speed"][0]
            assert swim.SPEED_RANGE[0] <= v <= swim.SPEED_RANGE[1] and v == env_s.task.target_speed
    finally:
        env.close()
        env_s.close()
    env = tasks.load("dive", {"random": 0, "pitch": 0.1}, SHORT)
    try:
        rolls = set()
        for _ in range(3):
            o = env.reset().observation
            assert o["target_attitude"][0] == 0.1
            rolls.add(float(o["target_attitude"][1]))
        assert len(rolls) == 3
    finally:
        env.close()


def test_random_track_duration_and_start():
    env = tasks.load("track", {"random": 1, "duration": 3.0, **NO_NOISE})
    try:
        assert env._step_limit == 300
        assert env.task.path.duration == 3.0
        o = env.reset().observation
        head = env.task.path.initial_heading()
        np.testing.assert_allclose(o["position"], 0.0, atol=1e-9)
        np.testing.assert_allclose(o["euler"][1:], [head.pitch, head.yaw], atol=1e-9)
        np.testing.assert_allclose(o["path_error"], 0.0, atol=1e-9)
    finally:
        env.close()


@pytest.mark.parametrize("seed", range(25))
def test_random_path_envelope_and_consistency(seed):
    """Every draw starts at the origin, stays in the envelope, and its position integrates its velocity."""
    p = paths.random_path(seed, duration=60.0)
    t = np.linspace(0.0, 70.0, 7001)  # 10 s past the end: the guidance look-ahead reads there
    pos, vel = p.position(t), p.velocity(t)
    np.testing.assert_array_equal(p.position(0.0), [0.0, 0.0, 0.0])
    v_xy = np.hypot(vel[:, 0], vel[:, 1])
    lo, hi = paths.RANDOM_SPEED
    assert np.all(v_xy >= lo - paths.RANDOM_SPEED_SWING - 1e-12)
    assert np.all(v_xy <= hi + paths.RANDOM_SPEED_SWING + 1e-12)
    assert np.all(np.abs(np.arctan2(vel[:, 2], v_xy)) <= paths.RANDOM_PITCH + 1e-4)  # bounded on a 0.02 s grid
    assert paths.RANDOM_DEPTH[0] - 1e-5 <= pos[:, 2].min() and pos[:, 2].max() <= paths.RANDOM_DEPTH[1] + 1e-5
    psi = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    rate = np.diff(psi) / np.diff(t)
    assert np.max(np.abs(rate)) <= paths.RANDOM_YAW_RATE * 1.01  # finite differences of the exact yaw
    # central differences of the position against the exact velocity (cubic Hermite through it)
    fd = (p.position(t[1:-1] + 1e-4) - p.position(t[1:-1] - 1e-4)) / 2e-4
    np.testing.assert_allclose(fd, vel[1:-1], atol=2e-5)


def test_random_path_seeding_and_validation():
    a, b, c = paths.random_path(3), paths.random_path(np.random.RandomState(3)), paths.random_path(4)
    t = np.linspace(0.0, 60.0, 101)
    np.testing.assert_array_equal(a.position(t), b.position(t))
    assert not np.allclose(a.position(t), c.position(t))
    g1, g2 = paths.random_path(np.random.default_rng(9)), paths.random_path(np.random.default_rng(9))
    np.testing.assert_array_equal(g1.velocity(t), g2.velocity(t))
    with pytest.raises(ValueError, match="duration"):
        paths.random_path(0, duration=-1.0)


# --- the fast control step: the n physics steps in one native call --------------------------
def _episode(name, legacy, monkeypatch, *, fast, steps=25, inject=None, integrator=None):
    """Observations, rewards, the drive's phase / sub-step count and the state of a short episode."""
    from robofish_mj.tasks.physics import Physics

    monkeypatch.setattr(Physics, "_block_ok", None if fast else False)
    used = []
    orig = Physics._block_step
    orig = getattr(orig, "__wrapped__", orig)  # not an earlier call's counter

    def counted(self, *args):
        used.append(orig(self, *args))
        return used[-1]

    counted.__wrapped__ = orig
    monkeypatch.setattr(Physics, "_block_step", counted)
    env = tasks.load(name, task_kwargs(name), {"time_limit": 1.0, "legacy_step": legacy})
    if integrator is not None:
        env.physics.model.opt.integrator = integrator
    try:
        obs, rew, phases = [env.reset().observation], [], []
        for k, a in enumerate(random_actions(env, steps)):
            if inject is not None and k == steps - 1:
                env.physics.data.qpos[3] = np.nan
                with pytest.raises(tasks.DivergenceError) as info:
                    env.step(a)
                return str(info.value), env.task._phase, env.task._sub, used
            ts = env.step(a)
            obs.append(ts.observation)
            rew.append(ts.reward)
            phases.append((env.task._phase, env.task._sub))
        d = env.physics.data.ptr
        return obs, rew, phases, (d.qpos.copy(), d.qvel.copy(), d.qacc_warmstart.copy(), d.ctrl.copy()), used
    finally:
        env.close()


@pytest.mark.parametrize("name", ["swim", "heading", "dive", "track_p2"])
@pytest.mark.parametrize("legacy", [True, False])
def test_block_step_equals_per_substep_path(name, legacy, monkeypatch):
    """Physics.step's one-call control step (native.block.step_rows: the plan's rows and MuJoCo's steps) gives the
    per-sub-step hook path's observations, rewards, drive phase and state to the bit."""
    from robofish_mj.native import block as native_control

    if not native_control.available():
        pytest.skip("numba missing: only the per-step path exists")
    fast = _episode(name, legacy, monkeypatch, fast=True)
    slow_ = _episode(name, legacy, monkeypatch, fast=False)
    assert fast[4] and all(fast[4]), [i for i, x in enumerate(fast[4]) if not x]  # every control step took the block path
    assert not any(slow_[4])
    for a, b in zip(fast[0], slow_[0]):
        assert list(a) == list(b)
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert fast[1] == slow_[1] and fast[2] == slow_[2]
    for a, b in zip(fast[3], slow_[3]):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ["dive", "track_p2"])
def test_compiled_plan_and_errors_equal_numpy_in_an_episode(name, monkeypatch):
    """The compiled command check / clip / plan and track's compiled errors give the numpy paths'
    observations and rewards (actions beyond the bounds, clipped), and the same errors for bad actions."""
    from robofish_mj.tasks import base, track

    if base._plan_native is None or track._errors_kernel is track._errors_core:
        pytest.skip("numba missing")

    def episode():
        env = tasks.load(name, task_kwargs(name), {"time_limit": 1.0})
        try:
            spec, rng = env.action_spec(), np.random.RandomState(5)
            span = spec.maximum - spec.minimum
            out = [env.reset().observation]
            for _ in range(20):
                ts = env.step(rng.uniform(spec.minimum - 0.5 * span, spec.maximum + 0.5 * span))
                out += [ts.observation, ts.reward, env.task.command]
            for bad in ([1.0, 0.0, np.nan, 0.0], [1.0, 0.0, 0.0], [[1.0, 0.0, 0.0, 0.0]]):
                with pytest.raises(ValueError) as info:
                    env.step(np.array(bad))
                out.append(str(info.value))
            return out
        finally:
            env.close()

    compiled = episode()
    monkeypatch.setattr(base.FishTask, "native_plan", False)
    monkeypatch.setattr(track, "_errors_kernel", track._errors_core)
    numpy_ = episode()
    assert len(compiled) == len(numpy_)
    for a, b in zip(compiled, numpy_):
        if isinstance(a, dict):
            assert list(a) == list(b)
            for k in a:
                np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-12, err_msg=k)
        elif isinstance(a, str):
            assert a == b
        else:
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("legacy", [True, False])
def test_block_step_with_rk4(legacy, monkeypatch):
    """RK4: the one-call step in mj_step order gives the per-step path's results to the bit; in
    legacy_step order (one more mj_step1 at the end) the per-step loop runs."""
    from robofish_mj.native import block

    if not block.available():
        pytest.skip("numba missing")
    rk4 = mujoco.mjtIntegrator.mjINT_RK4
    fast = _episode("heading", legacy, monkeypatch, fast=True, steps=8, integrator=rk4)
    slow_ = _episode("heading", legacy, monkeypatch, fast=False, steps=8, integrator=rk4)
    assert all(fast[4]) != legacy and not any(fast[4]) == legacy
    for a, b in zip(fast[0], slow_[0]):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert fast[1] == slow_[1] and fast[2] == slow_[2]
    for a, b in zip(fast[3], slow_[3]):
        np.testing.assert_array_equal(a, b)


def test_block_step_equals_direct_mujoco_stepping():
    """The env's control steps == mj_step of the planned controls from the same start (the trajectory
    of the recorded rows), and the phase advances by 2 pi f dt per physics step."""
    env = tasks.load("heading", task_kwargs("heading"), {"time_limit": 1.0, "legacy_step": False})
    try:
        env.reset()
        m = env.physics.model.ptr
        d = mujoco.MjData(m)
        mujoco.mj_setState(m, d, _full_state(m, env.physics.data.ptr), mujoco.mjtState.mjSTATE_INTEGRATION)
        for a in random_actions(env, 15):
            phase0 = env.task._phase
            env.step(a)
            for row in env.task._plan:
                d.ctrl[:] = row
                mujoco.mj_step(m, d)
            np.testing.assert_array_equal(d.qpos, env.physics.data.qpos)
            np.testing.assert_array_equal(d.qvel, env.physics.data.qvel)
            n = env.task._plan.shape[0]
            assert env.task._sub == n
            assert env.task._phase == pytest.approx(phase0 + n * env.task._omega * m.opt.timestep, abs=1e-12)
    finally:
        env.close()


def _full_state(m, d):
    s = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(m, d, s, mujoco.mjtState.mjSTATE_INTEGRATION)
    return s


@pytest.mark.parametrize("legacy", [True, False])
def test_block_step_divergence_is_reported_as_per_step(legacy, monkeypatch):
    """A state MuJoCo resets inside the one-call step ends it there, as the per-step path: the same
    DivergenceError (time and cause) and drive phase."""
    fast = _episode("swim", legacy, monkeypatch, fast=True, steps=6, inject=True)
    slow_ = _episode("swim", legacy, monkeypatch, fast=False, steps=6, inject=True)
    assert fast[:3] == slow_[:3]
    assert fast[0].startswith("simulation diverged at t = 0.05") and "mjWARN_BADQPOS" in fast[0]
    assert fast[3][-1] is True  # the block path took the diverging control step itself


@pytest.mark.parametrize("t0", [0.0, 0.2, 0.495, 1.0])
def test_plan_kernel_equals_numpy_drive(t0):
    """The compiled plan (taildrive's scalar cores) == the drive's split, TailDrive.controls and the
    accumulated phase; the ballast references go into the plan and into ctrl; the command clipped to the
    bounds first (np.clip's values)."""
    from robofish_mj.params import DEFAULT
    from robofish_mj.tasks import base
    from robofish_mj.taildrive import tail_drive

    if base._plan_native is None:
        pytest.skip("numba missing")
    drive = tail_drive(DEFAULT, base.GAIT)
    tail, ballast = np.arange(6, dtype=np.int64), np.array([6, 7], dtype=np.int64)
    bounds = np.array([tasks.COMMAND_MINIMUM, tasks.COMMAND_MAXIMUM, np.zeros(4)])
    for u, b, bx in ((1.0, 0.0, 0.01), (0.4, 0.3, 0.02), (2.5, -0.2, -0.01), (3.0, 0.2, 0.0)):
        a = np.array([u, b, bx, -0.01])
        clipped = np.clip(a, tasks.COMMAND_MINIMUM, tasks.COMMAND_MAXIMUM)
        f, amp = drive.split(*clipped[:2])
        omega = 2 * math.pi * f
        phases, plan, ctrl = np.empty(10), np.empty((10, 8)), np.zeros(8)
        consts = np.array([1e-3, drive.ramp_time, *drive.split_args])
        packed = np.vstack([drive.cos, drive.sin, drive.bias_gain, drive.rate_gain])
        cols = np.concatenate([[drive.cos.shape[0], 6, 0], tail, ballast]).astype(np.int64)
        got_omega = base._plan_native(a, bounds, 1.3, t0, consts, packed, cols, phases, plan, ctrl)
        assert got_omega == omega
        np.testing.assert_array_equal(bounds[2], clipped)
        np.testing.assert_array_equal(ctrl, [0.0] * 6 + list(clipped[2:]))
        ref_phases, ref = base._plan_numpy(drive, 1.3, omega * 1e-3, t0, 1e-3, omega, amp, clipped[1], 10)
        np.testing.assert_array_equal(phases, ref_phases)
        np.testing.assert_allclose(plan[:, :6], ref, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(plan[:, 6:], [clipped[2:]] * 10)
        t = t0 + 1e-3 * np.arange(1, 11)
        np.testing.assert_allclose(ref, drive.controls(ref_phases, omega, t, amp, clipped[1]), rtol=0, atol=1e-15)


def test_plan_kernel_checks_clips_and_holds_other_columns():
    """The compiled plan clips as np.clip to the bit (signed zeros on the bounds too), writes nothing for
    a non-finite entry (NaN returned), and with other actuators (cols[2] = 1) holds their ctrl in
    every row."""
    from robofish_mj.params import DEFAULT
    from robofish_mj.tasks import base
    from robofish_mj.taildrive import tail_drive

    if base._plan_native is None:
        pytest.skip("numba missing")
    drive = tail_drive(DEFAULT, base.GAIT)
    consts = np.array([1e-3, drive.ramp_time, *drive.split_args])
    packed = np.vstack([drive.cos, drive.sin, drive.bias_gain, drive.rate_gain])
    lo, hi = np.array([0.0, -0.0, -0.015, 0.0]), np.array([2.5, 0.0, 0.015, 0.0])
    rng = np.random.RandomState(1)
    cases = [np.array(c) for c in ([-0.0, 0.0, -0.0, -0.0], [0.0, -0.0, 0.0, 0.0], [5.0, -5.0, 1e-300, -1e-300])]
    cases += list(rng.uniform(-3.0, 3.0, (50, 4)))
    cols = np.array([drive.cos.shape[0], 6, 1, 0, 1, 2, 4, 5, 6, 7, 8], dtype=np.int64)  # actuator 3 held
    for a in cases:
        bounds = np.array([lo, hi, np.zeros(4)])
        phases, plan, ctrl = np.empty(10), np.empty((10, 9)), np.arange(9.0)
        assert not math.isnan(base._plan_native(a, bounds, 0.0, 1.0, consts, packed, cols, phases, plan, ctrl))
        want = np.clip(a, lo, hi)
        np.testing.assert_array_equal(bounds[2], want)
        assert np.signbit(bounds[2]).tolist() == np.signbit(want).tolist()
        np.testing.assert_array_equal(plan[:, 3], 3.0)
        np.testing.assert_array_equal(ctrl[[0, 1, 2, 3, 4, 5, 6]], np.arange(7.0))
        np.testing.assert_array_equal(ctrl[7:], want[2:])
    for bad in (np.nan, np.inf, -np.inf):
        a = np.array([1.0, 0.0, bad, 0.0])
        bounds, phases, plan, ctrl = np.array([lo, hi, np.full(4, 7.0)]), np.full(10, 7.0), np.full((10, 9), 7.0), \
            np.full(9, 7.0)
        assert math.isnan(base._plan_native(a, bounds, 0.0, 1.0, consts, packed, cols, phases, plan, ctrl))
        for arr in (bounds[2], phases, plan, ctrl):
            assert (arr == 7.0).all()


def test_track_errors_kernel_equals_its_python_source():
    """Track's compiled errors == the same function run in Python, to the bit, and == numpy's
    R^T (reference - position), R^T velocity and np.linalg.norm to an ulp, on random states."""
    from scipy.spatial.transform import Rotation

    from robofish_mj.tasks import track

    if track._errors_kernel is track._errors_core:
        pytest.skip("numba missing")
    rng = np.random.RandomState(2)
    for _ in range(200):
        ref, vel, pos = rng.uniform(-1.0, 1.0, (3, 3))
        rot = Rotation.random(random_state=rng).as_matrix()
        got, want = np.full(13, np.nan), np.full(13, np.nan)
        track._errors_kernel(ref, vel, pos, rot, got)
        track._errors_core(ref, vel, pos, rot, want)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(got[0:3], ref - pos)
        np.testing.assert_array_equal(got[9:12], ref)
        np.testing.assert_allclose(got[3:6], rot.T @ (ref - pos), rtol=0, atol=1e-15)
        np.testing.assert_allclose(got[6:9], rot.T @ vel, rtol=0, atol=1e-15)
        np.testing.assert_allclose(got[12], np.linalg.norm(ref - pos), rtol=1e-15, atol=0)


def test_track_reward_is_the_path_errors_tolerance_and_follows_an_override():
    """Track's reward is tolerance(|path error|) of the observed error, and of an overriding
    ``path_error``, in a subclass or set on the instance."""
    from robofish_mj.tasks import track
    from robofish_mj.tasks.base import make_environment, tolerance

    class Offset(track.Track):
        def path_error(self, physics):
            return np.array([0.0, 0.3, 0.4])  # |e| = 0.5 m

    def reward_of(e):
        return tolerance(e, (0.0, track.ERROR_BOUND), track.ERROR_MARGIN, 0.1)

    for how in ("plain", "subclass", "instance"):
        task = (Offset if how == "subclass" else track.Track)(path=paths.p2(), random=0)
        if how == "instance":
            task.path_error = lambda physics: [0.0, 0.3, 0.4]
        env = make_environment(task, params=None, time_limit=0.1, environment_kwargs=None)
        try:
            env.reset()
            for a in random_actions(env, 5):
                ts = env.step(a)
                e = 0.5 if how != "plain" else np.linalg.norm(ts.observation["path_error"])
                assert ts.reward == pytest.approx(reward_of(e), rel=1e-14, abs=0)
            assert (ts.reward < 0.2) == (how != "plain")
        finally:
            env.close()


def test_tolerance_equals_dm_control():
    from dm_control.utils import rewards

    from robofish_mj.tasks.base import tolerance

    rng = np.random.RandomState(0)
    for x in np.concatenate([rng.uniform(-2, 2, 300), [0.1, 0.3, -0.3, 0.0, np.inf]]):
        for bounds, margin in (((-0.1, 0.3), 0.5), ((0.0, 0.05), 0.5), ((0.2, 0.2), 0.1), ((-0.1, 0.1), 0.0)):
            want = float(rewards.tolerance(x, bounds=bounds, margin=margin, sigmoid="gaussian", value_at_margin=0.1))
            assert tolerance(float(x), bounds, margin, 0.1) == want


@pytest.mark.parametrize("legacy", [True, False])
def test_block_step_warning_mid_block_as_per_step(legacy, monkeypatch):
    """A warning in the middle of the one-call step (a NaN control in row 4: mjWARN_BADCTRL) gives the
    per-step path's error, phase and state."""
    from robofish_mj.tasks.base import FishTask
    from robofish_mj.tasks.physics import Physics

    out = []
    for fast in (True, False):
        monkeypatch.setattr(Physics, "_block_ok", None if fast else False)
        env = tasks.load("swim", task_kwargs("swim"), {"time_limit": 1.0, "legacy_step": legacy})
        try:
            env.reset()
            for _ in range(3):
                env.step(np.array([1.0, 0.1, 0.0, 0.0]))
            plan = FishTask._apply_command

            def poisoned(self, physics, a):
                plan(self, physics, a)
                self._plan[4, 0] = np.nan

            monkeypatch.setattr(FishTask, "_apply_command", poisoned)
            with pytest.raises(tasks.DivergenceError) as info:
                env.step(np.array([1.0, 0.1, 0.0, 0.0]))
            monkeypatch.setattr(FishTask, "_apply_command", plan)
            out.append((str(info.value), env.task._phase, env.task._sub, env.physics.data.qpos.copy()))
        finally:
            env.close()
    assert "mjWARN_BADCTRL" in out[0][0]
    assert out[0][:3] == out[1][:3]
    np.testing.assert_array_equal(out[0][3], out[1][3])


def test_native_readout_equals_fishstate_read():
    """Physics.readout's compiled read-outs (native.block.read_state) == plant.FishState.read to the bit,
    on swimming, turning and tilted states, and the fin thrust 0 after close."""
    from robofish_mj.native import block

    if not block.available():
        pytest.skip("numba missing")
    env = tasks.load("dive", task_kwargs("dive"), {"time_limit": 2.0})
    try:
        env.reset()
        ph = env.physics
        for k, a in enumerate(random_actions(env, 40, seed=3)):
            env.step(a)
            if k % 4:
                continue
            got = ph.readout()
            want = ph._state.read(ph.data.ptr, ph.hydro.last[6])
            assert got.fin_thrust == want.fin_thrust
            for name in ("position", "rotation", "euler", "velocity", "joint_angles", "ballast"):
                np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
        assert ph.readout().fin_thrust != 0.0
        ph.close()
        assert ph.readout().fin_thrust == 0.0
    finally:
        env.close()


def test_step_readout_is_the_state_the_step_left():
    """The read-outs taken inside a control step's native call (Physics.step_readout, what after_step
    keeps for the reward and the observation) == plant.FishState.read of the state the step left, to the
    bit; given once, and not after forward, set_state or a reset. The per-step loop takes none."""
    from robofish_mj.native import block

    if not block.available():
        pytest.skip("numba missing")
    env = tasks.load("dive", task_kwargs("dive"), {"time_limit": 2.0})
    try:
        env.reset()
        ph, task, n = env.physics, env.task, env._n_sub_steps
        for a in random_actions(env, 12, seed=4):
            task.before_step(a, ph)
            ph.step(n)
            got = ph.step_readout()
            assert got is not None
            want = ph._state.read(ph.data.ptr, ph.hydro.last[6])
            assert got.fin_thrust == want.fin_thrust
            for name in ("position", "rotation", "euler", "velocity", "joint_angles", "ballast"):
                np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
            assert ph.step_readout() is None  # once
            task.after_step(ph)
        for edit in (ph.forward, lambda: ph.set_state(ph.get_state())):  # the state may have been edited
            task.before_step(a, ph)
            ph.step(n)
            edit()
            assert ph.step_readout() is None
        ph.step(n)
        with ph.reset_context():
            pass
        assert ph.step_readout() is None  # the state it read is gone
        ph.substep_plan = None  # the per-step loop
        ph.step(n)
        assert ph.step_readout() is None
    finally:
        env.close()


@pytest.mark.parametrize("n_sub, time_limit", [(None, 3.0), (5, 0.6)])
def test_track_path_table_equals_path(n_sub, time_limit):
    """The track task's reference and reference velocity (read from its table of control-step times)
    equal the path evaluated at d.time: with its own control step over more than one table (256
    control steps), and with another one (n_sub_steps 5: the table misses and the path is evaluated
    alone). The table's times are MuJoCo's d.time to the bit."""
    kw = {"time_limit": time_limit, **({"n_sub_steps": n_sub} if n_sub else {})}
    env = tasks.load("track_p2", {"random": 0}, kw)
    try:
        env.reset()
        ph, path = env.physics, env.task.path
        builds, hits = [], 0
        for a in random_actions(env, int(round(time_limit / env.control_timestep())), seed=2):
            o = env.step(a).observation
            t = ph.data.time
            np.testing.assert_allclose(o["reference"], path.position(t), rtol=0, atol=1e-15)
            to_body = ph.readout().rotation.T
            np.testing.assert_allclose(o["reference_velocity_body"], to_body @ path.velocity(t), rtol=0, atol=1e-15)
            table = env.task._table
            if not builds or builds[-1] is not table:
                builds.append(table)
            hits += table.times[table.last] == t  # read from the table, at d.time exactly
        steps = int(round(time_limit / env.control_timestep()))
        # its own control step: every step from the table, a second table after 256; n_sub 5: every
        # second step lands on the table's times (10 physics steps apart), the others are read alone
        assert hits == (steps if n_sub is None else steps // 2)
        assert len(builds) == (2 if n_sub is None else 1)
    finally:
        env.close()


def test_track_path_table_stops_at_the_path_duration():
    """The table holds no time past the path's duration (a user path need not be defined there), and a
    time limit past it still gets the path evaluated at d.time."""
    def f(t):
        t = np.asarray(t, dtype=float)
        if np.any(t > 0.3 + 1e-3):  # (its velocity is a central difference a few us beyond)
            raise ValueError("asked past the path's end")
        return np.stack([0.3 * t, 0.0 * t, 0.0 * t], axis=-1)

    env = tasks.load("track", {"random": 0, "path": f, "duration": 0.3}, {"time_limit": 0.3})
    try:
        env.reset()
        for _ in range(30):
            o = env.step(np.array([1.0, 0.0, 0.0, 0.0])).observation
            np.testing.assert_allclose(o["reference"], f(env.physics.data.time), rtol=0, atol=1e-15)
            times = env.task._table.times
            assert max(times) <= max(0.3, times[0])  # nothing past the end but the time asked for
    finally:
        env.close()


@pytest.mark.parametrize("which", ["control", "passive"])
def test_block_step_refuses_a_python_callback(which, monkeypatch):
    """A control or passive callback through the bindings' Python trampoline (its errors need the
    bindings' own calls) sends the control step to the per-step loop; a ctypes one does not."""
    import ctypes

    from robofish_mj.tasks.physics import Physics

    loops = []
    orig = Physics._step_loop

    def counted(self, hook, nstep):
        loops.append(nstep)
        return orig(self, hook, nstep)

    monkeypatch.setattr(Physics, "_step_loop", counted)
    setter, getter = getattr(mujoco, f"set_mjcb_{which}"), getattr(mujoco, f"get_mjcb_{which}")
    env = tasks.load("swim", task_kwargs("swim"), {"time_limit": 1.0})
    keep = getter()
    calls = []
    try:
        env.reset()
        env.step(np.array([1.0, 0.0, 0.0, 0.0]))
        native = env.physics._block is not None
        assert not loops
        setter(lambda m, d: calls.append(d.time))
        env.step(np.array([1.0, 0.0, 0.0, 0.0]))
        assert loops == [10] and len(calls) >= 10
        cfunc = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(lambda m, d: None)
        if which == "control":  # a ctypes control callback: the one-call step again
            setter(cfunc)
            env.step(np.array([1.0, 0.0, 0.0, 0.0]))
            assert loops == ([10] if native else [10, 10])
    finally:
        setter(keep)
        env.close()


def test_block_step_catches_a_runaway_velocity(monkeypatch):
    """|qvel| > plant.MAX_QVEL without a MuJoCo warning (the kernel's quick check) is a DivergenceError
    naming the speed, on the one-call step as on the per-step path."""
    from robofish_mj.tasks.physics import Physics

    msgs = []
    for fast in (True, False):
        monkeypatch.setattr(Physics, "_block_ok", None if fast else False)
        env = tasks.load("swim", task_kwargs("swim"), {"time_limit": 1.0})
        try:
            env.reset()
            env.step(np.array([1.0, 0.0, 0.0, 0.0]))
            env.physics.data.qvel[6] = 2e3  # rad/s on the first tail joint: a runaway MuJoCo does not warn of
            with pytest.raises(tasks.DivergenceError) as info:
                env.step(np.array([1.0, 0.0, 0.0, 0.0]))
            msgs.append(str(info.value))
            assert (env.physics._block is not None) == fast
        finally:
            env.close()
    assert msgs[0] == msgs[1] and "|qvel|" in msgs[0], msgs


def test_block_stepper_reads_mujocos_warning_counts():
    """step_rows copies MuJoCo's warning counts (mjData's mjWarningStat array, found by
    data_field_offsets) before its steps, and its quick check fails when one of them moves."""
    from robofish_mj import model as fishmodel
    from robofish_mj.native import block

    if not block.available():
        pytest.skip("numba missing")
    m = fishmodel.load()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    st = block.BlockStepper(m, d, np.arange(m.nu))
    counts = np.arange(3, 3 + len(d.warning.number), dtype=np.int32) * 7
    for i, c in enumerate(counts):
        d.warning[i].number = int(c)
    rows = np.zeros((3, m.nu))
    assert st.step(rows, split=False) == 3
    np.testing.assert_array_equal(st.warnings, counts)
    assert st.out[1] == 1.0 and d.time == pytest.approx(3 * m.opt.timestep)
    rows[1, 0] = np.nan  # mjWARN_BADCTRL in step 1: a new warning, the steps go on
    assert st.step(rows, split=False) == 3
    assert st.out[1] == 0.0
    assert (d.warning.number != counts).sum() == 1


def test_block_stepper_step_read_equals_step_then_read():
    """step_read's read-outs are the StateReader's of the state step() leaves, bit for bit; a reader of
    another MjData is refused at construction and step_read without a reader is refused."""
    from robofish_mj import model as fishmodel
    from robofish_mj.native import block

    if not block.available():
        pytest.skip("numba missing")
    m = fishmodel.load()
    ids = fishmodel.ids(m)
    d1, d2 = mujoco.MjData(m), mujoco.MjData(m)
    for d in (d1, d2):
        mujoco.mj_resetDataKeyframe(m, d, 0)
    rows = np.tile(np.linspace(-0.3, 0.3, m.nu), (5, 1))
    with pytest.raises(ValueError, match="same MjData"):
        block.BlockStepper(m, d1, np.arange(m.nu), block.StateReader(m, d2, ids))
    with pytest.raises(ValueError, match="built with a reader"):
        block.BlockStepper(m, d1, np.arange(m.nu)).step_read(rows, split=False)
    both = block.BlockStepper(m, d1, np.arange(m.nu), block.StateReader(m, d1, ids))
    before = block.StateReader(m, d1, ids).read()
    k, flat = both.step_read(rows, split=False)
    assert block.BlockStepper(m, d2, np.arange(m.nu)).step(rows, split=False) == k == 5
    np.testing.assert_array_equal(flat, block.StateReader(m, d2, ids).read())
    assert d1.time == d2.time and not np.array_equal(flat, before)  # the read-outs are of the stepped state


def test_plan_follows_a_timestep_changed_mid_episode():
    """A time step changed between control steps is planned with: the phase advances by 2 pi f dt per
    physics step at the new dt (dm_control keeps its 10 physics steps per action)."""
    env = tasks.load("swim", task_kwargs("swim"), {"time_limit": 1.0})
    try:
        env.reset()
        for _ in range(3):
            env.step(np.array([1.0, 0.0, 0.0, 0.0]))
        env.physics.model.opt.timestep = 0.0005
        phase0 = env.task._phase
        env.step(np.array([1.0, 0.0, 0.0, 0.0]))
        assert env.task._phase == pytest.approx(phase0 + 10 * env.task._omega * 0.0005, abs=1e-12)
        assert env.task._plan.shape[0] == 20  # rows for 0.01 s at the new dt
    finally:
        env.close()


def test_block_step_needs_arena_headroom():
    """Where MuJoCo's arena has been more than half used (an overflow would be a MuJoCo error, which
    ends the process outside the bindings), the control step runs through the bindings instead."""
    env = tasks.load("swim", task_kwargs("swim"), {"time_limit": 1.0})
    try:
        env.reset()
        env.step(np.array([1.0, 0.0, 0.0, 0.0]))
        stepper = env.physics._block
        if stepper is None:
            pytest.skip("numba missing")
        d = env.physics.data.ptr
        assert stepper.usable()
        d.maxuse_arena = d.narena // 2 + 1
        assert not stepper.usable()
        t0 = d.time
        env.step(np.array([1.0, 0.0, 0.0, 0.0]))  # the per-step loop, the same 10 steps
        assert d.time == pytest.approx(t0 + 0.01)
        d.maxuse_arena = 0
        assert stepper.usable()
    finally:
        env.close()


@pytest.mark.parametrize("name,method", [("heading", "_heading_error"), ("dive", "_attitude_error"),
                                         ("track_p2", "_path_errors")])
def test_task_errors_are_computed_once_per_control_step(name, method):
    """The reward and the observation of one control step share the task's errors (per_readout): one
    evaluation per env.step, of the state the step left; outside a step, and after the state is edited
    (then forward), they are computed afresh; another compute in between is not confused with them."""
    env = tasks.load(name, task_kwargs(name), {"time_limit": 1.0})
    try:
        task, ph = env.task, env.physics
        inner, calls = getattr(task, method), []

        def counted(physics, r):
            calls.append(r)
            return inner(physics, r)

        setattr(task, method, counted)
        env.reset()  # its observation: one evaluation
        assert len(calls) == 1
        calls.clear()
        for k in range(1, 6):
            env.step(np.array([1.0, 0.3, 0.002, -0.001]))
            assert len(calls) == k  # the reward's evaluation serves the observation
        ravel = lambda v: np.concatenate([np.ravel(x) for x in v]) if isinstance(v, tuple) else np.ravel(v)
        held = ravel(task.per_readout(ph, counted))
        assert len(calls) == 6  # outside a step: a fresh read-out
        np.testing.assert_array_equal(held, ravel(inner(ph, ph.readout())))
        ph.data.qpos[0] += 0.1  # 10 cm north
        ph.data.qpos[3:7] = [np.cos(0.1), 0.0, np.sin(0.1), 0.0]  # and a pitch of about 11 degrees
        ph.forward()
        moved = ravel(task.per_readout(ph, counted))
        assert len(calls) == 7 and not np.array_equal(moved, held)
        np.testing.assert_array_equal(moved, ravel(inner(ph, ph.readout())))
        task.after_step(ph)  # a read-out held, as between a step and its observation
        assert task.per_readout(ph, lambda physics, r: "other") == "other"
        np.testing.assert_array_equal(ravel(task.per_readout(ph, counted)), moved)
        assert len(calls) == 8
    finally:
        env.close()


def test_targets_changed_between_steps_show_in_the_next_observation():
    """A target set between env.step calls is the one the next step's reward and errors use: heading_error
    = wrap(target - yaw) and attitude_error = target - [pitch, roll] of the observed angles, to the bit."""
    from robofish_mj.control.guidance import wrap_angle

    for name in ("heading", "dive"):
        env = tasks.load(name, task_kwargs(name), {"time_limit": 1.0})
        try:
            env.reset()
            env.step(np.array([1.0, 0.2, 0.001, 0.001]))
            if name == "heading":
                env.task.target_heading = 1.0
            else:
                env.task.target_pitch, env.task.target_roll = 0.3, -0.2
            o = env.step(np.array([1.0, 0.2, 0.001, 0.001])).observation
            roll, pitch, yaw = o["euler"].tolist()
            if name == "heading":
                assert o["target_heading"][0] == 1.0
                assert o["heading_error"][0] == wrap_angle(1.0 - yaw)
            else:
                np.testing.assert_array_equal(o["target_attitude"], [0.3, -0.2])
                np.testing.assert_array_equal(o["attitude_error"], [0.3 - pitch, wrap_angle(-0.2 - roll)])
        finally:
            env.close()
