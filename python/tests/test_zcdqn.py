"""The zcdqn package against a real learner: shapes and dtypes refused before
anything is sent, the stop and the final batch (books exact), and Gymnasium's
SAME_STEP autoreset giving transitions that never span two episodes."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import zcdqn
from conftest import cartpole_spec


def vec(envs, time_limit=None, mode=AutoresetMode.SAME_STEP):
    kwargs = {} if time_limit is None else {"max_episode_steps": time_limit}
    return gym.make_vec(
        "CartPole-v1", num_envs=envs, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kwargs
    )


def test_wrong_shapes_and_dtypes_raise_naming_the_expected_one_and_send_nothing(learner):
    run = learner(envs=2, env_steps=10_000)
    with zcdqn.Actor(run.run_id, 0, run.spec, envs=2) as actor:
        assert (actor.envs, actor.obs_dim, actor.num_actions) == (2, 4, 2)
        envs = vec(2)
        obs, _ = envs.reset(seed=actor.seed % 2**63)
        for bad in (obs[:1], obs.astype(np.float64), obs.reshape(-1), np.asfortranarray(np.tile(obs, (1, 2)))[:, :4]):
            with pytest.raises(ValueError, match=r"float32 numpy array of shape \(2, 4\)"):
                actor.act(bad)
        with pytest.raises(ValueError, match="observe\\(\\) without act\\(\\)"):
            actor.observe(obs, np.zeros(2, np.int64), np.ones(2), np.zeros(2, bool), np.zeros(2, bool), obs, {})
        actions = actor.act(obs)
        assert actions.dtype == np.int64 and actions.shape == (2,)
        assert set(actions.tolist()) <= {0, 1}
        with pytest.raises(ValueError, match="act\\(\\) twice"):
            actor.act(obs)
        next_obs, rewards, term, trunc, infos = envs.step(actions)
        with pytest.raises(ValueError, match=r"rewards: expected a C-contiguous float64 numpy array of shape \(2,\)"):
            actor.observe(obs, actions, rewards[:1], term, trunc, next_obs, infos)
        with pytest.raises(ValueError, match=r"terminated: .*bool.*\(2,\)"):
            actor.observe(obs, actions, rewards, term.astype(np.int8), trunc, next_obs, infos)
        with pytest.raises(ValueError, match="stepped, the actor chose"):
            actor.observe(obs, 1 - actions, rewards, term, trunc, next_obs, infos)
        with pytest.raises(ValueError, match="not the one its last step reached"):
            actor.observe(obs, actions, rewards, term, trunc, next_obs, infos)
            actor.act(next_obs + 1.0)
        report = actor.finish()
    # One step went out (the first observe that was whole); nothing of the refused ones.
    assert report["transitions_sent"] == 2 and report["env_steps"] == 2
    summary = run.summary(stop=True)
    assert summary["transitions_received"] == 2
    assert summary["malformed_transitions"] == 0 and summary["malformed_batches"] == 0


def test_the_learner_stops_the_actor_and_the_final_batch_keeps_the_books_exact(learner):
    run = learner(envs=3, env_steps=3_000)
    steps = 0
    with zcdqn.Actor(run.run_id, 0, run.spec) as actor:
        envs = vec(actor.envs)
        obs, _ = envs.reset(seed=actor.seed % 2**63)
        while True:
            actions = actor.act(obs)
            if actions is None:
                break
            next_obs, rewards, term, trunc, infos = envs.step(actions)
            actor.observe(obs, actions, rewards, term, trunc, next_obs, infos)
            obs = next_obs
            steps += actor.envs
        assert actor.stop_requested
        assert actor.act(obs) is None
        report = actor.finish()
    assert report["transitions_sent"] == report["env_steps"] == steps >= 3_000
    summary = run.summary()
    assert summary["stop_reason"] == "limit"
    assert summary["transitions_sent"] == summary["transitions_received"] + summary["transitions_dropped"]
    assert summary["transitions_received"] == steps
    assert summary["malformed_transitions"] == 0


def test_same_step_autoreset_bootstraps_from_the_final_observation(learner):
    """CartPole cut at 20 steps in 4 envs: a truncated step's transition ends in
    infos["final_obs"], not the reset observation; the next transition of that env
    starts the next episode (step 0) from the reset observation."""
    run = learner(spec=cartpole_spec(time_limit=20), envs=4)
    truncations = 0
    with zcdqn.Actor(run.run_id, 0, run.spec, envs=4) as actor:
        envs = vec(4, time_limit=20)
        obs, _ = envs.reset(seed=actor.seed % 2**63)
        ended_before = np.zeros(4, bool)
        prev = None
        for _ in range(400):
            actions = actor.act(obs)
            next_obs, rewards, term, trunc, infos = envs.step(actions)
            ends = actor.observe(obs, actions, rewards, term, trunc, next_obs, infos)
            t = actor.last_transitions()
            np.testing.assert_array_equal(t["state"], obs)
            for e in range(4):
                if term[e] or trunc[e]:
                    assert t["truncated"][e] == trunc[e] and t["terminated"][e] == term[e]
                    np.testing.assert_array_equal(t["next_state"][e], infos["final_obs"][e])
                    assert not np.array_equal(t["next_state"][e], next_obs[e])
                    assert t["step"][e] <= 19
                    truncations += int(trunc[e] and not term[e])
                else:
                    np.testing.assert_array_equal(t["next_state"][e], next_obs[e])
                if prev is not None:
                    if ended_before[e]:
                        assert (t["step"][e], t["episode"][e]) == (0, prev["episode"][e] + 1)
                    else:
                        assert (t["step"][e], t["episode"][e]) == (prev["step"][e] + 1, prev["episode"][e])
            assert all(length <= 20 and ret == length for ret, length in ends)
            ended_before = term | trunc
            prev = t
            obs = next_obs
    assert truncations > 0, "the check covered truncations"


def test_next_step_autoreset_is_refused_with_the_mode_to_use(learner):
    run = learner(spec=cartpole_spec(time_limit=5))
    with zcdqn.Actor(run.run_id, 0, run.spec) as actor:
        envs = vec(1, time_limit=5, mode=AutoresetMode.NEXT_STEP)
        obs, _ = envs.reset(seed=0)
        with pytest.raises(ValueError, match="SAME_STEP"):
            for _ in range(10):
                actions = actor.act(obs)
                next_obs, rewards, term, trunc, infos = envs.step(actions)
                actor.observe(obs, actions, rewards, term, trunc, next_obs, infos)
                obs = next_obs


def test_a_spec_that_is_not_the_runs_is_refused(learner):
    run = learner()
    other = dict(cartpole_spec(), obs_dim=5)
    with pytest.raises(zcdqn.RunError, match="observation size"):
        zcdqn.Actor(run.run_id, 0, __import__("json").dumps(other))
    with pytest.raises(ValueError, match="obs_dim"):
        zcdqn.check_spec(__import__("json").dumps(dict(cartpole_spec(), obs_dim=0)))
