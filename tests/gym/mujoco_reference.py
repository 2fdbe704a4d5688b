#!/usr/bin/env python3
"""Reference trajectories of gymnasium's v5 MuJoCo envs, for the Rust parity test.

Usage: mujoco_reference.py OUT.json

Run by a Python with gymnasium[mujoco] and mujoco==3.17.0 (`make mujoco-setup` installs them
into .build/venv). For every env it plays STEPS uniformly random actions
(`action_space.sample()`, float32) through `gym.make(id)` (TimeLimit and OrderEnforcing in
place), resetting after every terminated or truncated step: `reset(seed=SEED)` first, then
unseeded resets. Every episode records gymnasium's post-reset qpos/qvel (float64), the reset
observation, and per step the action, the observation (narrowed to float32, as the Rust env
stores it), the float64 reward, terminated and truncated. Floats are IEEE-754 bit patterns
(`*_bits`), so the comparison is bit-exact and independent of decimal parsing. The file is
written atomically (temp file + rename).
"""

import json
import os
import sys

import gymnasium as gym
import mujoco
import numpy as np

ENV_IDS = [
    "HalfCheetah-v5",
    "Hopper-v5",
    "Walker2d-v5",
    "Ant-v5",
    "Humanoid-v5",
    "Swimmer-v5",
    "Reacher-v5",
]
STEPS = 1000
SEED = 7


def f64_bits(values):
    return np.asarray(values, dtype=np.float64).view(np.uint64).tolist()


def f32_bits(values):
    return np.asarray(values, dtype=np.float64).astype(np.float32).view(np.uint32).tolist()


def new_episode(env, obs):
    data = env.unwrapped.data
    return {
        "qpos_bits": f64_bits(data.qpos),
        "qvel_bits": f64_bits(data.qvel),
        "reset_obs_bits": f32_bits(obs),
        "action_bits": [],
        "obs_bits": [],
        "reward_bits": [],
        "terminated": [],
        "truncated": [],
    }


def play(env_id):
    env = gym.make(env_id)
    env.action_space.seed(SEED)
    obs, _ = env.reset(seed=SEED)
    episodes = [new_episode(env, obs)]
    for _ in range(STEPS):
        action = env.action_space.sample()
        assert action.dtype == np.float32
        obs, reward, terminated, truncated, _ = env.step(action)
        ep = episodes[-1]
        ep["action_bits"].append(action.view(np.uint32).tolist())
        ep["obs_bits"].append(f32_bits(obs))
        ep["reward_bits"].append(f64_bits([reward])[0])
        ep["terminated"].append(bool(terminated))
        ep["truncated"].append(bool(truncated))
        if terminated or truncated:
            obs, _ = env.reset()
            episodes.append(new_episode(env, obs))
    if not episodes[-1]["action_bits"]:
        episodes.pop()
    env.close()
    return {"env_id": env_id, "seed": SEED, "episodes": episodes}


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    out = sys.argv[1]
    reference = {
        "gymnasium_version": gym.__version__,
        "mujoco_version": mujoco.__version__,
        "envs": [play(env_id) for env_id in ENV_IDS],
    }
    tmp = out + ".partial"
    with open(tmp, "w") as f:
        json.dump(reference, f)
    os.replace(tmp, out)
    for env in reference["envs"]:
        print(f"{env['env_id']}: {len(env['episodes'])} episodes", file=sys.stderr)


if __name__ == "__main__":
    main()
