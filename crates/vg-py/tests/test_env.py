"""The vgrasp Python package against Gymnasium's and Stable-Baselines3's checks."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import vgrasp
from vgrasp import GraspEnv, GraspVectorEnv


def test_gymnasium_check_env_accepts_the_env():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker warning is a failure, except one:
        # the observation is unbounded (link velocities have no limit), as in Gymnasium's own
        # MuJoCo environments, and the checker says so
        warnings.filterwarnings("ignore", message=".*Box observation space (min|max)imum value")
        check_env(GraspEnv(), skip_render_check=True)


def test_stable_baselines3_check_env_accepts_the_env():
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(GraspEnv(), warn=True)


def test_spaces_and_an_episode_have_the_documented_shape():
    env = GraspEnv()
    assert env.observation_space.shape == (199,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (20,)
    assert (env.action_space.low == -1).all() and (env.action_space.high == 1).all()
    obs, info = env.reset(seed=3)
    assert obs.shape == (199,) and obs.dtype == np.float32 and obs[195] == 0.0
    assert info == {}
    steps = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(np.zeros(20, np.float32))
        steps += 1
        assert math.isfinite(reward)
        assert set(info["reward_terms"]) >= {"rot", "vel", "end", "centroid", "total", "hold"}
        assert len(info["tip_contact"]) == 5 and len(info["tip_near"]) == 5
        if terminated or truncated:
            break
        assert "episode" not in info
    assert steps == env.episode_steps
    ep = info["episode"]
    assert 0.0 <= ep["sim"] <= 1.0 and ep["length"] == steps
    assert ("eta" in ep) == ("eta_step" in ep)
    assert ep.get("eta", 0.0) >= 0.0
    assert None not in ep.values()
    hold = env.hold_test()
    assert set(hold) >= {"displacement", "speed", "success", "solver"}
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(20, np.float32))


def test_python_steps_give_the_rust_rollouts_observations():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(30, 20)).astype(np.float32)
    rust = vgrasp.rollout(11, actions)
    env = GraspEnv()
    obs, _ = env.reset(seed=11)
    python = [obs]
    for a in actions:
        obs, *_ = env.step(a)
        python.append(obs)
    np.testing.assert_array_equal(np.stack(python), rust)
    # a float64 action list is the same action
    env.reset(seed=11)
    a, _, _, _, _ = env.step([float(v) for v in actions[0]])
    np.testing.assert_array_equal(a, rust[1])


def test_bad_arguments_raise_errors_naming_the_argument():
    with pytest.raises(ValueError, match="object"):
        GraspEnv(object="torus")
    with pytest.raises(TypeError, match="lambda_range"):
        GraspEnv(lambda_range=0.5)
    with pytest.raises(ValueError, match="lambda"):
        GraspEnv(lambda_range=(-1.0, 1.0))
    with pytest.raises(ValueError, match="hand"):
        GraspEnv(hand="huge")
    with pytest.raises(ValueError, match="reference"):
        GraspEnv(reference="/nonexistent/reference.json")
    with pytest.raises(TypeError, match="seed"):
        GraspEnv().reset(seed=-1)
    env = GraspEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action: expected 20 values"):
        env.step(np.zeros(19, np.float32))
    nan = np.zeros(20, np.float32)
    nan[7] = np.nan
    with pytest.raises(ValueError, match="index_dist_x"):
        env.step(nan)


def test_a_config_file_sets_the_environment(tmp_path):
    text = (vgrasp_root() / "assets/config/default.toml").read_text()
    cfg = tmp_path / "wrist.toml"
    cfg.write_text(text.replace('mode = "fixed"', 'mode = "learned"'))
    env = GraspEnv(config=cfg)
    assert env.observation_space.shape == (205,) and env.action_space.shape == (23,)
    assert vgrasp.action_names(23)[-3:] == ["wrist_x", "wrist_y", "wrist_z"]
    bad = tmp_path / "bad.toml"
    bad.write_text("[env]\ncontrol-hz = -1\n")
    with pytest.raises(ValueError, match="control-hz"):
        GraspEnv(config=bad)


def test_the_vector_env_autoresets_in_the_same_step():
    envs = GraspVectorEnv(4, threads=2)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    assert envs.observation_space.shape == (4, 199)
    assert envs.action_space.shape == (4, 20)
    obs, _ = envs.reset(seed=5)
    assert obs.shape == (4, 199) and (obs[:, 195] == 0.0).all()
    steps = GraspEnv().episode_steps
    for t in range(1, steps + 1):
        obs, rewards, terminated, truncated, infos = envs.step(np.zeros((4, 20), np.float32))
        assert rewards.shape == (4,) and infos["reward_terms"].shape == (4, len(vgrasp.reward_term_names()))
        assert infos["tip_contact"].shape == (4, 5)
        if t < steps:
            assert "final_obs" not in infos and not (terminated | truncated).any()
    # the fixed-length episodes all end on the last step, truncated
    assert truncated.all() and not terminated.any()
    assert infos["_final_obs"].all() and infos["_final_info"].all()
    assert (infos["final_obs"][:, 195] == 1.0).all(), "the old episodes' last observations"
    assert (obs[:, 195] == 0.0).all(), "the new episodes' first observations"
    sims = infos["final_info"]["sim"]
    assert all(0.0 <= s <= 1.0 for s in sims) and infos["final_info"]["_sim"].all()


def test_the_vector_env_is_deterministic_across_thread_counts():
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, size=(20, 3, 20)).astype(np.float32)

    def run(threads: int) -> np.ndarray:
        envs = GraspVectorEnv(3, threads=threads)
        out = [envs.reset(seed=9)[0]]
        for a in actions:
            out.append(envs.step(a)[0])
        return np.stack(out)

    np.testing.assert_array_equal(run(1), run(2))
    with pytest.raises(ValueError, match=r"actions: expected shape \(3, 20\)"):
        envs = GraspVectorEnv(3)
        envs.reset(seed=0)
        envs._pool.step(np.zeros((2, 20), np.float32))


def test_make_and_make_vec_use_the_registration():
    env = gym.make("vgrasp/Grasp-v0", object="cube", lambda_range=(0.75, 0.75))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (199,) and obs[196] == pytest.approx(0.75)
    envs = gym.make_vec("vgrasp/Grasp-v0", num_envs=8, vectorization_mode="vector_entry_point")
    assert isinstance(envs.unwrapped, GraspVectorEnv) and envs.num_envs == 8
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (8, 199)
    envs.close()
    env.close()


def vgrasp_root():
    from pathlib import Path

    return Path(__file__).resolve().parents[3]


def test_gymnasium_vector_envs_merge_infos_of_grasped_and_failed_episodes():
    """SyncVectorEnv merges infos key by key: an episode that grasps (η a number) and one that
    never does (η None) ending in the same step must merge (RLlib's env runners do this)."""
    envs = gym.vector.SyncVectorEnv(
        [
            lambda: vgrasp.GraspEnv(lambda_range=(0.75, 0.75)),
            lambda: vgrasp.GraspEnv(lambda_range=(0.3, 0.3)),
        ]
    )
    envs.reset(seed=0)
    zeros = np.zeros((2, 20), np.float32)
    for _ in range(envs.envs[0].episode_steps):
        _, _, terminated, truncated, infos = envs.step(zeros)
    assert (terminated | truncated).all()
    ep = infos["episode"]
    assert infos["_episode"].all()
    # the no-learning feedforward grasps the sphere it was made for and misses the small one:
    # η exists for the first environment only, as the mask says
    assert ep["_eta"].tolist() == [True, False], ep
    assert ep["eta"][0] >= 0.0
    envs.close()


def test_rgb_array_frames_come_from_the_project_renderer():
    env = GraspEnv(render_mode="rgb_array", render_size=(160, 120), lambda_range=(0.75, 0.75))
    assert env.metadata["render_modes"] == ["rgb_array"]
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8
    # a scene, not a blank: many colours, and the object's light blue among them
    assert len(np.unique(first.reshape(-1, 3), axis=0)) > 50
    blue = (first[..., 2].astype(int) - first[..., 0].astype(int)) > 40
    assert blue.sum() > 100, blue.sum()
    for _ in range(env.episode_steps):
        *_, terminated, truncated, _ = env.step(np.zeros(20, np.float32))
        if terminated or truncated:
            break
    last = env.render()
    # the hand closed on the object: the image changed, under the same camera
    assert np.mean(np.abs(last.astype(int) - first.astype(int))) > 1.0
    env.reset(seed=0)
    np.testing.assert_array_equal(env.render(), first)
    env.close()


def test_render_modes_and_sizes_are_checked():
    assert GraspEnv().render() is None
    with pytest.raises(ValueError, match="render_mode"):
        GraspEnv(render_mode="human")
    with pytest.raises(ValueError, match="render_size"):
        GraspEnv(render_mode="rgb_array", render_size=(0, 10))
    with pytest.raises(TypeError, match="render_size"):
        GraspEnv(render_mode="rgb_array", render_size="big")
    env = GraspEnv(render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="reset"):
        env.render()


def test_gymnasium_checks_the_rgb_array_env():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(GraspEnv(render_mode="rgb_array", render_size=(64, 48)), skip_render_check=False)


def test_the_gil_is_released_while_the_pool_steps():
    """Python keeps running while GraspVectorEnv steps on its Rust threads: beside a thread
    stepping the pool back to back the main thread keeps several times the pace it keeps beside
    a thread that holds the GIL (were the GIL held through a step, the main thread would run
    only in the gaps between steps, as beside the GIL-holding thread)."""
    import threading
    import time

    envs = GraspVectorEnv(16, threads=1, seed=0)
    envs.reset(seed=0)
    act = np.zeros((16, 20), np.float32)

    def count(seconds: float, busy=None) -> float:
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds and (busy is None or busy.is_alive()):
            n += 1
        return n / (time.perf_counter() - t0)

    alone = count(0.3)
    steps = []

    def step_back_to_back():
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 0.6:
            envs.step(act)
            steps.append(1)

    def during(target) -> float:
        worker = threading.Thread(target=target)
        worker.start()
        time.sleep(0.01)
        rate = count(0.5, worker)
        worker.join()
        return rate

    def hold_the_gil():
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 0.6:
            sum(range(2_000_000))  # a C loop that keeps the GIL, as a step holding it would

    stepping, holding = during(step_back_to_back), during(hold_the_gil)
    envs.close()
    assert len(steps) > 10, len(steps)
    # the measure tells the two apart: holding the GIL leaves the main thread a few percent
    assert holding < 0.25 * alone, (holding, alone)
    # stepping needs a second core beside the main thread, which other work in the same run can
    # take (a full suite gave 0.22 of the pace alone, a lone run about 0.9): so the step is
    # judged against the GIL-holding thread measured in the same conditions
    assert stepping > 3 * holding, (stepping, holding, alone, len(steps))


def test_a_mesh_file_is_an_object(tmp_path):
    mug = vgrasp_root() / "assets/objects/mug.obj"
    env = GraspEnv(object=mug, lambda_range=(1.0, 1.0))
    obs, _ = env.reset(seed=0)
    assert np.isfinite(obs).all()
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(reward)
    summary = vgrasp.evaluate(None, object=str(mug), lambda_=1.0, episodes=1)
    assert summary["object"] == "mug.obj"
    broken = tmp_path / "broken.stl"
    broken.write_bytes(b"\x00not an stl")
    with pytest.raises(ValueError, match="broken.stl"):
        GraspEnv(object=broken)
