"""Gymnasium environments (robofish_mj.gym): Gymnasium's own checker on every id (render
included, headless EGL), spaces and names against the dm-control read-outs, seeding,
terminated vs truncated, close, and the vector env against N single envs.

Episodes are a few steps long (max_episode_steps), frames 64 x 48.
"""

from __future__ import annotations

import gc
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from robofish_mj import gym as rgym
from robofish_mj import tasks

SMALL = {"width": 64, "height": 48}


@pytest.fixture(autouse=True)
def _no_leftover_callback():
    yield
    gc.collect()
    assert mujoco.get_mjcb_passive() is None, "a test left the hydrodynamics callback installed"


def make(env_id, **kw):
    return gym.make(env_id, **{**SMALL, **kw})


def test_ids_registered_with_time_limits():
    assert set(rgym.IDS) == {f"robofish/{n}-v0" for n in ("Swim", "Heading", "Dive", "TrackP1", "TrackP2", "Track")}
    assert {task for task, _ in rgym.IDS.values()} == set(tasks.ALL_TASKS)
    for env_id, (task, limit) in rgym.IDS.items():
        spec = gym.spec(env_id)
        dm = tasks.load(task, {"random": 0})
        try:
            assert spec.max_episode_steps == dm._step_limit  # the dm task's own default limit
        finally:
            dm.close()
        assert spec.max_episode_steps * tasks.CONTROL_TIMESTEP == pytest.approx(limit)
        # rewards in [0, 1] per step: the threshold is a multiple of 5 % of the most an episode can score
        assert spec.reward_threshold == rgym.REWARD_THRESHOLDS[env_id]
        frac = spec.reward_threshold / spec.max_episode_steps
        assert 0.5 <= frac < 1.0 and round(frac * 20) == pytest.approx(frac * 20)
    rgym.register()  # idempotent


@pytest.mark.parametrize("env_id", list(rgym.IDS))
def test_check_env_with_render(env_id):
    with make(env_id, render_mode="rgb_array") as env:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # anything Gymnasium's checker says fails the test, but
            warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is")  # (Swimmer too)
            check_env(env.unwrapped)
        env.reset(seed=0)
        frame = env.render()
        assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
        assert env.metadata["render_fps"] == round(1 / tasks.CONTROL_TIMESTEP) == 100


def test_depth_render():
    with make("robofish/Dive-v0", render_mode="depth_array") as env:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is")
            check_env(env.unwrapped)
        env.reset(seed=0)
        depth = env.render()
        assert depth.shape == (48, 64) and np.issubdtype(depth.dtype, np.floating)
        assert np.all(depth > 0) and np.ptp(depth) > 0  # metres from the camera: the fish nearer than the haze


@pytest.mark.parametrize("env_id", ["robofish/Heading-v0", "robofish/Track-v0"])
def test_observation_elements_are_the_named_read_outs(env_id):
    with make(env_id) as env:
        u = env.unwrapped
        obs, _ = env.reset(seed=3)
        obs, *_ = env.step(env.action_space.sample())
        names = u.observation_names
        assert obs.dtype == np.float64 and obs.shape == (len(names),) == env.observation_space.shape
        assert len(set(names)) == len(names) and all("." in n for n in names)
        ph = u.physics
        np.testing.assert_array_equal(obs[[names.index(f"position.{k}") for k in ("north_m", "east_m", "depth_m")]],
                                      ph.position_ned())
        assert obs[names.index("euler.yaw_rad")] == ph.euler_ned()[2]
        assert obs[names.index("velocity.u_mps")] == ph.surge_speed()
        assert obs[names.index("fin_thrust.N")] == ph.fin_thrust()
        if "heading_error.rad" in names:
            assert obs[names.index("target_heading.rad")] == u.dm_env.task.target_heading
        else:
            ref = u.dm_env.task.path.position(ph.time())
            np.testing.assert_array_equal(obs[[names.index(f"reference.{k}") for k in ("north_m", "east_m", "depth_m")]],
                                          ref)


def test_actions_are_normalised():
    with make("robofish/Dive-v0") as env:
        u = env.unwrapped
        assert env.action_space == gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        np.testing.assert_array_equal(u.to_command(-np.ones(4)), tasks.COMMAND_MINIMUM)
        np.testing.assert_array_equal(u.to_command(np.ones(4)), tasks.COMMAND_MAXIMUM)
        np.testing.assert_array_equal(u.to_command(np.full(4, 7.0)), tasks.COMMAND_MAXIMUM)  # clipped
        env.reset(seed=0)
        a = np.array([0.5, -0.25, 1.0, -1.0], dtype=np.float32)
        env.step(a)
        np.testing.assert_allclose(u.dm_env.task.command,
                                   tasks.COMMAND_MINIMUM + (a + 1) / 2 * (tasks.COMMAND_MAXIMUM - tasks.COMMAND_MINIMUM))
        np.testing.assert_allclose(u.from_command(u.to_command(a)), a, atol=1e-7)
        with pytest.raises(ValueError, match="shape"):
            env.step(np.zeros(3))
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array([0.0, np.nan, 0.0, 0.0]))


@pytest.mark.parametrize("env_id", ["robofish/Swim-v0", "robofish/Track-v0"])
def test_seeding(env_id):
    with make(env_id) as env:
        u = env.unwrapped
        t = np.linspace(0.0, 20.0, 9)

        def first(seed):
            obs, _ = env.reset(seed=seed)
            task = u.dm_env.task
            target = task.path.position(t) if hasattr(task, "path") else task.target_speed
            return obs, target

        o1, p1 = first(11)
        for _ in range(3):
            env.step(env.action_space.sample())
        o2, p2 = first(11)
        o3, p3 = first(12)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(p1, p2)
        assert not np.array_equal(o1, o3) and not np.array_equal(p1, p3)
        o4 = env.reset()[0]  # no seed: the stream goes on, a new start
        assert not np.array_equal(o4, o3)


def test_time_limit_truncates_and_divergence_terminates():
    with make("robofish/Swim-v0", max_episode_steps=5) as env:
        env.reset(seed=0)
        flags = [env.step(np.zeros(4, np.float32))[2:4] for _ in range(5)]
        assert flags == [(False, False)] * 4 + [(False, True)]
        obs, _ = env.reset(seed=0)
        env.step(np.zeros(4, np.float32))
        env.unwrapped.physics.data.qvel[0] = 5e3  # blows up in the next step
        obs, reward, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        assert terminated and not truncated and reward == 0.0
        assert info["diverged"].startswith("simulation diverged at t = ")
        assert np.all(np.isfinite(obs))
        obs, _ = env.reset(seed=0)  # usable again after a reset
        assert np.all(np.isfinite(env.step(np.zeros(4, np.float32))[0]))


def test_close_releases_callback_and_is_idempotent():
    env = make("robofish/TrackP2-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.render()
    model = env.unwrapped.physics.model.ptr
    from robofish_mj import hydro

    assert hydro.active(model) is not None
    env.close()
    assert hydro.active(model) is None and mujoco.get_mjcb_passive() is None
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.unwrapped.step(np.zeros(4))


def test_bad_options():
    with pytest.raises(ValueError, match="render_mode"), pytest.warns(UserWarning, match="render_mode"):
        gym.make("robofish/Swim-v0", render_mode="ansi")  # Gymnasium warns first, the env refuses
    with pytest.raises(ValueError, match="unknown task_kwargs"):
        gym.make("robofish/Swim-v0", task_kwargs={"sped": 0.2})
    with pytest.raises(ValueError, match="width"):
        gym.make("robofish/Swim-v0", width=0)
    with pytest.raises(ValueError, match="num_envs"):
        rgym.RobofishVectorEnv(0, task="swim")


def test_fixed_target_through_task_kwargs():
    with make("robofish/Swim-v0", task_kwargs={"speed": 0.3}) as env:
        for seed in (0, 1):
            obs, _ = env.reset(seed=seed)
            assert obs[env.unwrapped.observation_names.index("target_speed.mps")] == 0.3


def _sync_reference(env_id, n, limit, **kw):
    """Gymnasium's own SyncVectorEnv (NEXT_STEP autoreset, seeds seed + i) over n gym.make envs: the reference."""
    return gym.vector.SyncVectorEnv([lambda: gym.make(env_id, max_episode_steps=limit, **kw) for _ in range(n)])


@pytest.mark.parametrize("env_id, task_kwargs", [
    ("robofish/Heading-v0", None), ("robofish/Track-v0", None), ("robofish/Dive-v0", None),
    ("robofish/Swim-v0", {"action": "torque"}),  # no sub-step hook: ctrl held, dm_control's own stepping
])
def test_vector_env_equals_single_envs(env_id, task_kwargs):
    """make_vec (vector entry point) against Gymnasium's SyncVectorEnv of gym.make envs: 3 fish, 20 steps
    of random actions through two autoresets, the same to 1e-9 (measured: 0)."""
    n, limit, seed, steps = 3, 7, 21, 20
    kw = {} if task_kwargs is None else {"task_kwargs": task_kwargs}
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=limit, **kw)
    ref = _sync_reference(env_id, n, limit, **kw)
    try:
        assert isinstance(vec, rgym.RobofishVectorEnv) and isinstance(vec, gym.vector.VectorEnv)
        assert vec.num_envs == n and vec.spec.id == env_id
        assert vec.single_observation_space == ref.single_observation_space
        assert vec.single_action_space == ref.single_action_space
        assert vec.observation_space == ref.observation_space and vec.action_space == ref.action_space
        assert vec.metadata["autoreset_mode"] == ref.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
        obs, info = vec.reset(seed=seed)
        obs_ref, info_ref = ref.reset(seed=seed)
        np.testing.assert_array_equal(obs, obs_ref)
        np.testing.assert_array_equal(info["time_s"], info_ref["time_s"])
        assert not np.allclose(obs[0], obs[1])  # each fish has its own draw
        rng = np.random.default_rng(0)
        worst, truncations = 0.0, 0
        for k in range(steps):
            actions = rng.uniform(-1, 1, vec.action_space.shape).astype(np.float32)
            obs, rew, term, trunc, info = vec.step(actions)
            o, r, te, tr, inf = ref.step(actions)
            assert obs in vec.observation_space and obs.dtype == np.float64 and rew.shape == (n,)
            worst = max(worst, float(np.max(np.abs(obs - o))), float(np.max(np.abs(rew - r))))
            np.testing.assert_array_equal(term, te)
            np.testing.assert_array_equal(trunc, tr)
            np.testing.assert_array_equal(info["time_s"], inf["time_s"])
            truncations += int(trunc.sum())
        assert worst <= 1e-9, worst
        assert truncations == 2 * n
    finally:
        vec.close()
        vec.close()
        ref.close()


def test_vector_env_divergence_and_autoreset_as_single_envs():
    """A fish that blows up terminates (reward 0, last valid observation, the single env's message and state:
    the Physics reports it) and is reset at the next step; the others
    go on undisturbed, one of them after an edit of its state, all to the bit."""
    n, seed = 3, 4
    vec = rgym.RobofishVectorEnv(n, max_episode_steps=50, task="swim")
    ref = _sync_reference("robofish/Swim-v0", n, 50)
    try:
        vec.reset(seed=seed)
        ref.reset(seed=seed)
        a = np.zeros((n, 4), np.float32)
        prev, *_ = vec.step(a)
        ref.step(a)
        vec.envs[1].physics.data.qvel[0] = 5e3
        ref.envs[1].unwrapped.physics.data.qvel[0] = 5e3
        # fish 0's state edited between steps too (not enough to diverge): the first sub-step builds on
        # the mj_step1 of before the edit, in both (dm_control's legacy_step)
        vec.envs[0].physics.data.qvel[6] += 0.5
        ref.envs[0].unwrapped.physics.data.qvel[6] += 0.5
        flags = []
        for _ in range(3):
            out, out_ref = vec.step(a), ref.step(a)
            flags.append(list(out[2]))
            for x, y in zip(out[:4], out_ref[:4]):
                np.testing.assert_array_equal(x, y)
            if out[2].any():
                assert list(out[2]) == [False, True, False] and out[1][1] == 0.0
                np.testing.assert_array_equal(out[0][1], prev[1])  # the last valid observation
                assert out[4]["diverged"][1] == out_ref[4]["diverged"][1]
                assert out[4]["diverged"][1].startswith("simulation diverged at t = ")
                assert list(out[4]["_diverged"]) == [False, True, False]
                for name in ("time", "qpos", "qvel"):  # the same state left behind (rerun by Physics.step)
                    np.testing.assert_array_equal(getattr(vec.envs[1].physics.data, name),
                                                  getattr(ref.envs[1].unwrapped.physics.data, name))
            prev = out[0]
        assert flags == [[False, True, False], [False] * 3, [False] * 3]  # diverged, then autoreset
        assert np.all(np.isfinite(prev)) and vec.envs[1].physics.time() == pytest.approx(0.01)
    finally:
        vec.close()
        ref.close()


def test_vector_env_steps_a_replaced_substep_hook_through_env_step():
    """A sub-step hook other than the task's open-loop planner may read the state within a control step:
    it runs at every sub-step of that fish, as in a single env."""
    vec = rgym.RobofishVectorEnv(2, task="heading")
    singles = [rgym.RobofishEnv("heading") for _ in range(2)]
    try:
        vec.reset(seed=0)
        for i, e in enumerate(singles):
            e.reset(seed=i)
        hooked = []
        for env in (vec.envs[0], singles[0]):
            task, ph = env.dm_env.task, env.physics
            ph.substep_control = lambda p, task=task: (hooked.append(p.time()), task._drive(p))
        a = np.array([[0.5, 0.2, 0.0, 0.0], [-0.5, -0.2, 0.3, 0.0]], np.float32)
        for _ in range(2):
            obs, rew, *_ = vec.step(a)
            for i, e in enumerate(singles):
                o, r, *_ = e.step(a[i])
                np.testing.assert_array_equal(obs[i], o)
                assert rew[i] == r
        assert len(hooked) == 2 * 2 * 10  # fish 0 and its twin: every sub-step, at the physics time of each
    finally:
        vec.close()
        for e in singles:
            e.close()


def test_vector_env_api():
    """Seeds (int, list), reset_mask, bad actions leave every fish as it was, fresh output arrays, options."""
    vec = rgym.RobofishVectorEnv(2, max_episode_steps=3, task="swim")
    try:
        with pytest.raises(RuntimeError, match="reset"):
            vec.step(np.zeros((2, 4), np.float32))
        o_int, _ = vec.reset(seed=5)
        o_list, _ = vec.reset(seed=[5, 6])
        np.testing.assert_array_equal(o_int, o_list)
        t = [e.physics.time() for e in vec.envs]
        with pytest.raises(ValueError, match="finite"):
            vec.step(np.array([[0, 0, 0, 0], [0, np.nan, 0, 0]], np.float32))
        with pytest.raises(ValueError, match="shape"):
            vec.step(np.zeros((3, 4), np.float32))
        assert [e.physics.time() for e in vec.envs] == t  # nothing moved
        a = vec.action_space.sample()
        o1, *_ = vec.step(a)
        o2, *_ = vec.step(a)
        assert o1 is not o2 and not np.shares_memory(o1, o2) and not np.array_equal(o1, o2)
        o3, info = vec.reset(seed=[None, 9], options={"reset_mask": np.array([False, True])})
        np.testing.assert_array_equal(o3[0], o2[0])  # fish 0 untouched
        assert list(info["_time_s"]) == [False, True] and vec.envs[1].physics.time() == 0.0
        assert vec.envs[0].physics.time() > 0.0
        np.testing.assert_array_equal(o3[1], vec.reset(seed=[5, 9])[0][1])  # fish 1: seed 9's start
        with pytest.raises(ValueError, match="reset_mask"):
            vec.reset(options={"reset_mask": np.array([False, False])})
        with pytest.raises(ValueError, match="seeds"):
            vec.reset(seed=[1, 2, 3])
    finally:
        vec.close()
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="num_envs"):
            rgym.RobofishVectorEnv(bad, task="swim")
    for gone in ({"nthread": 2}, {"batch": False}):
        with pytest.raises(ValueError, match="no '(nthread|batch)' option any more"):
            rgym.RobofishVectorEnv(1, task="swim", **gone)


def test_autopilot_action_reproduces_the_dm_policy():
    """The autopilot through the Gymnasium env follows the same trajectory as tasks.run (to float32 actions)."""
    steps = 100
    env = gym.make("robofish/TrackP2-v0", task_kwargs={"random": 0})
    dm = tasks.load("track_p2", {"random": 0}, {"time_limit": steps * tasks.CONTROL_TIMESTEP})
    try:
        ref = tasks.run(dm, tasks.autopilot_policy(dm))
        env.reset()  # no seed: the task's own random=0 stream, as the dm env
        u = env.unwrapped
        pos, ret = [u.physics.position_ned()], 0.0
        for _ in range(steps):
            obs, r, *_ = env.step(u.autopilot_action())
            pos.append(u.physics.position_ned())
            ret += r
        np.testing.assert_allclose(np.array(pos), ref.position_ned, atol=1e-5)
        assert ret == pytest.approx(ref.extra["episode_return"], rel=1e-3)
    finally:
        env.close()
        dm.close()
