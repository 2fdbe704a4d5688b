"""Plays a soap-rl run's exported policy from Python the way an SB3 user evaluates a model
(`soap_rl.load`, `soap_rl.make_env`, `predict(..., deterministic=True)` in a gymnasium loop),
with `learner eval`'s seeding: the first reset with SEED, later resets unseeded. Prints one
JSON line with the episode returns and lengths. With a reference trajectory
(`learner export --reference`) it also replays the recorded actions in the Python env from the
reference's seed and reports whether every observation matches the Rust env's.

usage: eval_predict.py RUN_DIR EPISODES SEED [REFERENCE.safetensors]
"""
import json
import sys

import numpy as np

import soap_rl


def evaluate(agent, episodes, seed):
    """Episodes as `learner eval` counts them: an Atari game (raw scores until the game is over,
    lives included), else the env's own episodes."""
    env = agent.make_env()
    obs, _ = env.reset(seed=seed)
    state, start = None, True
    returns, lengths, ret, length = [], [], 0.0, 0
    while len(returns) < episodes:
        action, state = agent.predict(obs, state=state, episode_start=[start], deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        ret += float(info.get("score", reward))
        length += 1
        start = terminated or truncated
        if info.get("game_over", start):
            returns.append(ret)
            lengths.append(length)
            ret, length = 0.0, 0
        if start:
            obs, _ = env.reset()
    return returns, lengths


def replay(agent, reference):
    from safetensors import safe_open

    with safe_open(reference, framework="numpy") as f:
        obs, actions = f.get_tensor("obs"), f.get_tensor("action")
        starts = f.get_tensor("episode_start").astype(bool)
        seed = int(f.metadata()["seed"])
    env = agent.make_env()
    o, _ = env.reset(seed=seed)
    for t in range(obs.shape[0]):
        if t > 0 and starts[t]:
            o, _ = env.reset()
        if not np.array_equal(np.asarray(o, np.float32).reshape(-1), obs[t]):
            return False
        action = int(actions[t, 0]) if actions.shape[1] == 1 else actions[t]
        o, _, _, _, _ = env.step(action)
    return True


def main():
    run_dir, episodes, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    agent = soap_rl.load(run_dir)
    returns, lengths = evaluate(agent, episodes, seed)
    report = {"env": agent.env_id, "algo": agent.algo, "returns": returns, "lengths": lengths}
    if len(sys.argv) > 4:
        report["replay_obs_equal"] = replay(agent, sys.argv[4])
    print(json.dumps(report))


if __name__ == "__main__":
    main()
