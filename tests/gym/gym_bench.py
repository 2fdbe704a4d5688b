#!/usr/bin/env python3
"""A plain Python loop over one gymnasium env, the baseline of the bridge bench
(envs/benches/gym_steps.rs, `make bench-gym`).

Usage: gym_bench.py STEPS ENV_ID

`gym.make(id)`, discrete actions drawn before the clock starts (the same 0/1 sequence the Rust
side uses: bit t of a fixed pattern), then STEPS calls of `env.step`, resetting whenever an
episode ends (inside the timed loop, as on the Rust side). Prints one JSON object:
{"env_id": ..., "steps": ..., "seconds": ...}.
"""

import json
import sys

import gymnasium as gym
from mujoco_bench import timed


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    steps, env_id = int(sys.argv[1]), sys.argv[2]
    env = gym.make(env_id)
    actions = [(t * 2654435761 >> 7) & 1 for t in range(steps)]
    seconds = timed(env, actions)
    print(json.dumps({"env_id": env_id, "steps": steps, "seconds": seconds}))


if __name__ == "__main__":
    main()
