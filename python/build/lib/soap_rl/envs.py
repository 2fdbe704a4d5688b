"""The gymnasium env a soap-rl run's id names: the paper's corridor (``corridor-l{L}``) ported
from the Rust env, seeds included; native ids that mirror gymnasium's (``CartPole-v1``, the
MuJoCo v5 tasks) as gymnasium builds them; ``gym:ID`` as ``gymnasium.make(ID)``.
"""
import gymnasium as gym
import numpy as np

from .chacha import ChaCha8Rng

WHITE, BLUE, RED, YELLOW, GREY = range(5)


class Corridor(gym.Env):
    """``corridor-l{L}``: L cells, then a fork; the first cell's colour (blue: the target is up,
    red: down) is the only clue. Each episode lasts L+1 steps; +1 on the target, −1 on the other
    end. Observations are the colour's index, actions 0 (up) and 1 (down) at the fork."""

    metadata = {"render_modes": []}

    def __init__(self, length):
        if length < 1:
            raise ValueError("corridor length must be at least 1")
        self.length = length
        self.observation_space = gym.spaces.Discrete(5)
        self.action_space = gym.spaces.Discrete(2)
        self._rng = ChaCha8Rng(0)
        self._cell = 0
        self._target_up = True
        self._needs_reset = True

    def _colour(self):
        if self._cell == "up" or self._cell == "down":
            on_target = (self._cell == "up") == self._target_up
            return YELLOW if on_target else GREY
        if self._cell == 0:
            return BLUE if self._target_up else RED
        return WHITE

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._rng = ChaCha8Rng(seed)
        self._target_up = self._rng.random_bool_half()
        self._cell = 0
        self._needs_reset = False
        return self._colour(), {}

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("reset the corridor before stepping it")
        action = int(action)
        if action not in (0, 1):
            raise ValueError(f"action {action} is not 0 (up) or 1 (down)")
        reward, terminated = 0.0, False
        if self._cell in ("up", "down"):
            on_target = (self._cell == "up") == self._target_up
            reward, terminated = (1.0 if on_target else -1.0), True
            self._needs_reset = True
        elif self._cell + 1 < self.length:
            self._cell += 1
        else:
            self._cell = "up" if action == 0 else "down"
        return self._colour(), reward, terminated, False, {}


def make_env(env_id, **kwargs):
    """The gymnasium env of a soap-rl env id."""
    if env_id.startswith("corridor-l"):
        return Corridor(int(env_id[len("corridor-l"):]))
    if env_id.startswith("gym:"):
        return gym.make(env_id[len("gym:"):], **kwargs)
    return gym.make(env_id, **kwargs)
