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
        o4, p4 = env.reset()[0], None  # no seed: the stream goes on, a new start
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


@pytest.mark.parametrize("env_id", ["robofish/Heading-v0", "robofish/Track-v0"])
def test_vector_env_equals_single_envs(env_id):
    """make_vec (vector entry point, NEXT_STEP autoreset) against N gym.make envs seeded seed + i."""
    n, limit, seed = 3, 4, 21
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=limit,
                       task_kwargs={"random": 0})
    singles = [gym.make(env_id, max_episode_steps=limit, task_kwargs={"random": 0}) for _ in range(n)]
    try:
        assert isinstance(vec, rgym.RobofishVectorEnv)
        assert vec.single_observation_space == singles[0].observation_space
        assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
        obs, _ = vec.reset(seed=seed)
        ref = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
        np.testing.assert_allclose(obs, ref, rtol=0, atol=1e-12)
        assert not np.allclose(obs[0], obs[1])  # each fish has its own draw
        rng = np.random.default_rng(0)
        done = np.zeros(n, dtype=bool)
        truncations = 0
        for _ in range(2 * limit + 2):  # through an autoreset
            actions = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
            obs, rew, term, trunc, _ = vec.step(actions)
            for i, e in enumerate(singles):
                if done[i]:
                    o, _ = e.reset()
                    r, te, tr = 0.0, False, False
                else:
                    o, r, te, tr, _ = e.step(actions[i])
                np.testing.assert_allclose(obs[i], o, rtol=0, atol=1e-12)
                assert rew[i] == pytest.approx(r, abs=1e-12) and (term[i], trunc[i]) == (te, tr)
                done[i] = te or tr
            truncations += int(trunc.sum())
        assert truncations == 2 * n
    finally:
        vec.close()
        vec.close()
        for e in singles:
            e.close()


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
        np.testing.assert_allclose(np.array(pos), ref["position_ned"], atol=1e-5)
        assert ret == pytest.approx(ref["episode_return"], rel=1e-3)
    finally:
        env.close()
        dm.close()
