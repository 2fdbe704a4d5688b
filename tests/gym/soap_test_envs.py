"""Test envs for the gymnasium bridge, registered on import (`--gym-import soap_test_envs`).

`SoapSpaces-<kind>-v0` has an observation space of one kind (Box, Discrete, MultiBinary,
MultiDiscrete, Dict, Tuple, Image) and an action space given by the `action` kwarg
(`discrete` or `box`). Every observation is drawn from the space with the env's own RNG; each
step appends (observation, action) to a log file named by the `log` kwarg as one JSON line, so
the test can compare the bridge's flattened observations with `gymnasium.spaces.flatten` and the
actions the env received with the ones the policy sent. Episodes last `length` steps
(truncated), the reward is the step index.

`SoapFault-v0` raises `RuntimeError("soap test fault at step N")` in `step` number `fail_at`
(or in `reset` when `fail_at` is 0) of the env whose first reset had seed `fail_seed` (any env
when it is None), for the fault tests; with `hang=True` it sleeps there for an hour instead (a
hung env), with `nan=True` it returns a NaN observation instead. `SoapText-v0` has a Text observation
space, which the bridge must refuse.
"""

import json
import time

import gymnasium
import numpy as np
from gymnasium import spaces

OBSERVATION_SPACES = {
    "Box": lambda: spaces.Box(low=-2.0, high=3.0, shape=(2, 3), dtype=np.float32),
    "Discrete": lambda: spaces.Discrete(5, start=-2),
    "MultiBinary": lambda: spaces.MultiBinary([2, 2]),
    "MultiDiscrete": lambda: spaces.MultiDiscrete([3, 2, 4]),
    "Dict": lambda: spaces.Dict(
        {
            "z": spaces.Discrete(3),
            "a": spaces.Box(low=0.0, high=1.0, shape=(2,), dtype=np.float64),
            "m": spaces.MultiBinary(3),
        }
    ),
    "Tuple": lambda: spaces.Tuple((spaces.Discrete(2), spaces.Box(-1.0, 1.0, (3,), np.float32))),
    "Image": lambda: spaces.Dict(
        {
            "image": spaces.Box(0, 255, (4, 3, 2), np.uint8),
            "direction": spaces.Discrete(4),
        }
    ),
}


def jsonable(x):
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, tuple):
        return [jsonable(v) for v in x]
    return np.asarray(x).tolist()


class SpacesEnv(gymnasium.Env):
    def __init__(self, kind, action="discrete", log=None, length=5):
        self.observation_space = OBSERVATION_SPACES[kind]()
        if action == "discrete":
            self.action_space = spaces.Discrete(3, start=1)
        else:
            self.action_space = spaces.Box(low=np.array([-1.0, 0.0]), high=np.array([1.0, 0.5]), dtype=np.float32)
        self.log, self.length, self.t = log, length, 0

    def observe(self, action):
        obs = self.observation_space.sample()
        if self.log:
            with open(self.log, "a") as f:
                f.write(json.dumps({"obs": jsonable(obs), "action": jsonable(action)}) + "\n")
        return obs

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.observation_space.seed(int(self.np_random.integers(2**31)))
        self.t = 0
        return self.observe(None), {}

    def step(self, action):
        self.t += 1
        return self.observe(action), float(self.t), False, self.t >= self.length, {}


class FaultEnv(gymnasium.Env):
    observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self, fail_at=3, fail_seed=None, hang=False, nan=False):
        self.fail_at, self.fail_seed, self.t, self.hang, self.nan = fail_at, fail_seed, 0, hang, nan
        self.armed = fail_seed is None

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None and self.fail_seed is not None:
            self.armed = seed == self.fail_seed
        if self.armed and self.fail_at == 0:
            raise RuntimeError("soap test fault in reset")
        return np.zeros(2, np.float32), {}

    def step(self, action):
        self.t += 1
        if self.armed and self.t == self.fail_at:
            if self.hang:
                time.sleep(3600)
            if self.nan:
                return np.array([0.0, np.nan], np.float32), 0.0, False, False, {}
            raise RuntimeError(f"soap test fault at step {self.t}")
        return np.zeros(2, np.float32), 0.0, False, False, {}


class TextEnv(gymnasium.Env):
    observation_space = spaces.Text(8)
    action_space = spaces.Discrete(2)


for kind in OBSERVATION_SPACES:
    gymnasium.register(f"SoapSpaces-{kind}-v0", entry_point=SpacesEnv, kwargs={"kind": kind})
gymnasium.register("SoapFault-v0", entry_point=FaultEnv)
gymnasium.register("SoapText-v0", entry_point=TextEnv)
