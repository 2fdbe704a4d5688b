#!/usr/bin/env python3
"""Reference CartPole-v1 trajectories from gymnasium itself, for the Rust parity test.

Usage: cartpole_reference.py OUT.json

Run by a Python that has gymnasium (`make gym-reference` builds one in .build/venv). For
several seeds it resets `gym.make("CartPole-v1")` (so the TimeLimit and OrderEnforcing
wrappers are in place) and plays fixed, reproducible action sequences:

- "random":  pseudo-random actions, several episodes per seed (reset(seed) once, then
             unseeded resets), a few hundred steps in total: pole-angle terminations;
- "balance": a linear balancing controller with 10% random actions: 500-step truncations;
- "drift":   the same controller tracking a cart position beyond +/-2.4: cart-position
             terminations after ~180 balanced steps;
- "push":    always the same action: fast pole-angle terminations;
- "wide":    random actions from resets drawn in (-0.2, 0.2) (gymnasium's reset options).

Each episode records the post-reset state (`env.unwrapped.state`, float64) and then per step
the action, the float32 observation, the float64 state, reward, terminated and truncated.
Floats are stored as IEEE-754 bit patterns (`*_bits`: uint64 for float64, uint32 for float32)
so the comparison is bit-exact and never depends on decimal parsing; a few decimal copies are
kept for humans. The file is written atomically (temp file + rename).
"""

import json
import os
import sys

import gymnasium as gym
import numpy as np

ENV_ID = "CartPole-v1"
RANDOM_STEPS_PER_SEED = 300


def f64_bits(values):
    return np.asarray(values, dtype=np.float64).view(np.uint64).tolist()


def f32_bits(values):
    arr = np.asarray(values)
    assert arr.dtype == np.float32, arr.dtype
    return arr.view(np.uint32).tolist()


def balance_action(state, x_ref):
    """Linear state feedback that keeps the pole up while steering the cart to x_ref."""
    x, x_dot, theta, theta_dot = state
    return int(0.5 * (x - x_ref) + 1.0 * x_dot + 20.0 * theta + 3.0 * theta_dot > 0.0)


def play_episode(env, name, reset_seed, options, choose_action):
    """Resets (seeded or continuing), then steps until terminated or truncated."""
    obs, _ = env.reset(seed=reset_seed, options=options)
    state0 = np.array(env.unwrapped.state, dtype=np.float64)
    assert np.array_equal(obs, state0.astype(np.float32))
    record = {
        "name": name,
        "reset_seed": reset_seed,
        "initial_state": state0.tolist(),
        "initial_state_bits": f64_bits(state0),
        "initial_obs_bits": f32_bits(obs),
        "actions": [],
        "obs_bits": [],
        "state_bits": [],
        "reward": [],
        "terminated": [],
        "truncated": [],
    }
    while True:
        action = choose_action(np.array(env.unwrapped.state, dtype=np.float64))
        obs, reward, terminated, truncated, _ = env.step(action)
        record["actions"].append(action)
        record["obs_bits"].append(f32_bits(obs))
        record["state_bits"].append(f64_bits(env.unwrapped.state))
        record["reward"].append(float(reward))
        record["terminated"].append(bool(terminated))
        record["truncated"].append(bool(truncated))
        if terminated or truncated:
            record["final_state"] = np.asarray(env.unwrapped.state, dtype=np.float64).tolist()
            return record


def random_policy(rng):
    return lambda _state: int(rng.integers(2))


def noisy_balance_policy(rng, x_ref):
    def choose(state):
        if rng.random() < 0.1:
            return int(rng.integers(2))
        return balance_action(state, x_ref)

    return choose


def generate():
    env = gym.make(ENV_ID)
    episodes = []

    for seed in range(5):
        rng = np.random.default_rng(1000 + seed)
        steps, k = 0, 0
        while steps < RANDOM_STEPS_PER_SEED:
            ep = play_episode(
                env, f"random-seed{seed}-ep{k}", seed if k == 0 else None, None, random_policy(rng)
            )
            episodes.append(ep)
            steps += len(ep["actions"])
            k += 1

    for seed in (10, 11, 12):
        rng = np.random.default_rng(2000 + seed)
        episodes.append(
            play_episode(env, f"balance-seed{seed}", seed, None, noisy_balance_policy(rng, 0.0))
        )

    for seed, x_ref in ((20, 3.0), (21, -3.0)):
        rng = np.random.default_rng(3000 + seed)
        episodes.append(
            play_episode(env, f"drift-seed{seed}", seed, None, noisy_balance_policy(rng, x_ref))
        )

    for seed, action in ((30, 0), (31, 1)):
        episodes.append(play_episode(env, f"push{action}-seed{seed}", seed, None, lambda _s, a=action: a))

    for seed in (40, 41):
        rng = np.random.default_rng(4000 + seed)
        episodes.append(
            play_episode(
                env, f"wide-seed{seed}", seed, {"low": -0.2, "high": 0.2}, random_policy(rng)
            )
        )

    check_coverage(episodes, env.unwrapped)
    return {
        "generator": "tests/gym/cartpole_reference.py",
        "env_id": ENV_ID,
        "gymnasium_version": gym.__version__,
        "numpy_version": np.__version__,
        "python_version": sys.version.split()[0],
        "episodes": episodes,
    }


def check_coverage(episodes, cartpole):
    """Fails loudly if the trajectories stopped exercising every way an episode ends."""
    truncated = [e for e in episodes if e["truncated"][-1]]
    terminated = [e for e in episodes if e["terminated"][-1]]
    by_x = [e for e in terminated if abs(e["final_state"][0]) > cartpole.x_threshold]
    by_theta = [e for e in terminated if abs(e["final_state"][2]) > cartpole.theta_threshold_radians]
    assert all(len(e["actions"]) == 500 for e in truncated), "truncation must happen at 500"
    assert len(truncated) >= 3, "balancing episodes should reach the time limit"
    assert len(by_x) >= 2, "drift episodes should leave the track"
    assert len(by_theta) >= 5, "random episodes should drop the pole"
    assert sum(len(e["actions"]) for e in episodes) >= 1000


def main(argv):
    if len(argv) != 2:
        print(f"usage: {argv[0]} OUT.json", file=sys.stderr)
        return 2
    out = argv[1]
    data = generate()
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    tmp = f"{out}.tmp.{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(data, f, separators=(",", ":"))
    os.replace(tmp, out)
    steps = sum(len(e["actions"]) for e in data["episodes"])
    print(f"wrote {len(data['episodes'])} episodes, {steps} steps of {ENV_ID} "
          f"(gymnasium {data['gymnasium_version']}) to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
