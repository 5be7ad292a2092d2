"""XbridgeHopper-v0 (xbridge_ros.body.gym_env): Gymnasium's checker, the vector form equal
to N single envs, bad actions, observations, reward and truncation."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("mujoco")
gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import xbridge_ros.body.gym_env as ge  # noqa: E402
from xbridge_ros.core.params import ParameterError  # noqa: E402


def _check(env) -> None:
    with warnings.catch_warnings():
        # the observation bounds are infinite on purpose (velocities, forces): no warning
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum)")
        check_env(env, skip_render_check=True)


@pytest.mark.parametrize("muscle", ["crossbridge", "hill"])
def test_check_env_passes(muscle):
    _check(ge.XbridgeHopperEnv(muscle=muscle, episode_s=0.2))


def test_registered_on_import_and_made_by_id():
    assert ge.ENV_ID in gym.registry
    env = gym.make("XbridgeHopper-v0", episode_s=0.05)
    obs, info = env.reset(seed=1)
    assert obs.shape == (10,) and env.observation_space.contains(obs)
    vec = gym.make_vec("XbridgeHopper-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       episode_s=0.05)
    assert isinstance(vec.unwrapped, ge.XbridgeHopperVectorEnv)
    obs, _ = vec.reset(seed=1)
    assert obs.shape == (2, 10)


def test_vector_env_equals_sync_vector_of_single_envs_across_autoresets():
    N = 3
    kw = dict(episode_s=0.05, frame_skip=10)  # 5 env steps per episode
    vec = ge.XbridgeHopperVectorEnv(N, **kw)
    sync = gym.vector.SyncVectorEnv([lambda: ge.XbridgeHopperEnv(**kw) for _ in range(N)])
    o1, _ = vec.reset(seed=7)
    o2, _ = sync.reset(seed=7)
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(0)
    truncations = 0
    for _ in range(13):  # two episode ends and their next-step resets
        a = rng.uniform(-0.2, 1.2, (N, 1)).astype(np.float32)
        r1, r2 = vec.step(a), sync.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert np.array_equal(x, y)
        truncations += int(r1[3].sum())
    assert truncations == 2 * N
    # the sub-envs were seeded differently: different start heights
    assert len(set(o1[:, 0].tolist())) == N


def test_bad_actions_clip_or_refuse():
    env = ge.XbridgeHopperEnv(episode_s=0.1)
    env.reset(seed=0)
    state = env.batch.readings[0]
    for bad in (np.array([np.nan], np.float32), np.array([np.inf], np.float32)):
        with pytest.raises(ge.ActionError, match="not finite"):
            env.step(bad)
    with pytest.raises(ge.ActionError, match="need 1"):
        env.step(np.array([0.5, 0.5]))
    assert env.batch.readings[0] is state and env.batch.k == [0]  # nothing moved
    # out of range: clipped to the bound, the same as the bound itself
    ref = ge.XbridgeHopperEnv(episode_s=0.1)
    ref.reset(seed=0)
    o1, r1, _, _, i1 = env.step(np.array([1.7], np.float32))
    o2, r2, _, _, i2 = ref.step(np.array([1.0], np.float32))
    assert np.array_equal(o1, o2) and r1 == r2
    assert i1["clipped"] and not i2["clipped"] and i1["activation"] == 1.0
    strict = ge.XbridgeHopperEnv(episode_s=0.1, out_of_range="error")
    strict.reset(seed=0)
    with pytest.raises(ge.ActionError, match="outside"):
        strict.step(np.array([-0.01], np.float32))
    vec = ge.XbridgeHopperVectorEnv(2, episode_s=0.1)
    vec.reset(seed=0)
    with pytest.raises(ge.ActionError, match=r"hopper 1\) is not finite"):
        vec.step(np.array([[0.5], [np.nan]]))


def test_observation_reward_and_truncation():
    env = ge.XbridgeHopperEnv(episode_s=0.1, frame_skip=10, effort_weight=0.5)
    obs, _ = env.reset(options={"initial_height_m": 0.32})
    b = env.batch
    assert obs[0] == pytest.approx(0.32)  # torso above the floor at 0
    assert obs[5] == pytest.approx(load_rest_length())  # fibre at rest
    assert obs[8] > 0  # a settled spindle fires at rest
    n = 0
    trunc = False
    while not trunc:
        obs, r, term, trunc, info = env.step(np.array([0.4], np.float32))
        n += 1
        st = b.readings[0]
        assert not term
        assert r == pytest.approx(100 * max(0.0, st[5]) - 0.5 * 0.4)
        assert obs[0] == st[1] - st[8] and obs[4] == float(st[6])
        assert obs[7] == b.muscle_out["force"][0]
    assert n == 10 and info["time_s"] == pytest.approx(0.1)
    with pytest.raises(ParameterError, match="before reset"):
        env.step(np.array([0.4], np.float32))


def load_rest_length() -> float:
    from xbridge_ros.body.muscles import load_hopper_muscle

    return load_hopper_muscle().rest_mtu_length_m


def test_bad_settings():
    with pytest.raises(ParameterError, match="frame_skip"):
        ge.XbridgeHopperEnv(frame_skip=0)
    with pytest.raises(ParameterError, match="out_of_range"):
        ge.XbridgeHopperEnv(out_of_range="wrap")
    with pytest.raises(ParameterError, match="render_mode"):
        ge.XbridgeHopperEnv(render_mode="human")
    with pytest.raises(ParameterError, match="height_noise_m"):
        ge.XbridgeHopperEnv(initial_height_m=0.1, height_noise_m=0.2)
    with pytest.raises(ParameterError, match="episode_s"):
        ge.XbridgeHopperEnv(episode_s=0.0)
    with pytest.raises(ParameterError, match="initial_height_m"):
        ge.XbridgeHopperEnv().reset(options={"initial_height_m": -1.0})
    with pytest.raises(ParameterError, match="num_envs"):
        ge.XbridgeHopperVectorEnv(0)


def test_vector_env_in_worker_processes_equals_one_process():
    kw = dict(episode_s=0.03, frame_skip=10)  # 3 env steps per episode
    one = ge.XbridgeHopperVectorEnv(3, **kw)
    two = ge.XbridgeHopperVectorEnv(3, processes=2, **kw)
    try:
        with pytest.raises(ParameterError, match="worker processes"):
            _ = two.batch
        o1, _ = one.reset(seed=11)
        o2, _ = two.reset(seed=11)
        assert np.array_equal(o1, o2)
        rng = np.random.default_rng(1)
        for _ in range(8):  # through two episode ends
            a = rng.uniform(-0.2, 1.2, (3, 1)).astype(np.float32)
            r1, r2 = one.step(a), two.step(a)
            for x, y in zip(r1[:4], r2[:4]):
                assert np.array_equal(x, y)
            assert np.array_equal(r1[4]["clipped"], r2[4]["clipped"])
        with pytest.raises(ge.ActionError, match="not finite"):
            two.step(np.array([[0.5], [np.nan], [0.5]]))
    finally:
        two.close()
    assert two._workers.procs == []
    with pytest.raises(ParameterError, match="processes"):
        ge.XbridgeHopperVectorEnv(2, processes=3)
