"""The gymnasium env a soap-rl run's id names: the paper's corridor (``corridor-l{L}``) ported
from the Rust env, seeds included; native ids that mirror gymnasium's (``CartPole-v1``, the
MuJoCo v5 tasks) as gymnasium builds them; ``gym:ID`` as ``gymnasium.make(ID)``, an ALE game
with the preprocessing and frame stack the learner gave it (:class:`AtariEnv`).
"""
import gymnasium as gym
import numpy as np

from . import atari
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


class AtariEnv(gym.Env):
    """An ALE game as the learner trains on it: SB3's AtariWrapper preprocessing (the same
    ``AtariGame`` the bridge runs) and the last ``frame_stack`` 84 × 84 frames, oldest first,
    zeros after a reset (SB3's VecFrameStack). A lost life ends an episode (``terminated``) and
    the next ``reset()`` goes on with the same game; ``info["score"]`` is the step's raw game
    reward and ``info["game_over"]`` whether the game ended, what SB3's Monitor reports."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, env_id, terminal_on_life_loss=True, frame_stack=4, **kwargs):
        env = gym.make(env_id, **kwargs)
        env, _ = atari.one_frame_per_emulator_step(env, lambda i, k: gym.make(i, **k), env_id, kwargs)
        self.game = atari.AtariGame(env, terminal_on_life_loss)
        self.render_mode = env.render_mode
        self.stack = np.zeros((frame_stack, atari.SIZE, atari.SIZE), np.float32)
        self.observation_space = gym.spaces.Box(0.0, 255.0, self.stack.shape, np.float32)
        self.action_space = env.action_space

    def reset(self, *, seed=None, options=None):
        frame = self.game.reset(seed)
        self.stack[:] = 0.0
        self.stack[-1] = frame
        return self.stack.copy(), {}

    def step(self, action):
        frame, reward, terminated, truncated, score, over = self.game.step(int(action))
        self.stack[:-1] = self.stack[1:]
        self.stack[-1] = frame
        return self.stack.copy(), reward, terminated, truncated, {"score": score, "game_over": over}

    def render(self):
        return self.game.env.render()


def make_env(env_id, gym_settings=None, **kwargs):
    """The gymnasium env of a soap-rl env id. ``gym_settings`` is a run's ``[gym]`` section
    (``Agent.signature["gym"]``: make kwargs, ``terminal_on_life_loss``, ``frame_stack``,
    ``atari``); ``kwargs`` go to ``gymnasium.make`` on top of its kwargs."""
    if env_id.startswith("corridor-l"):
        return Corridor(int(env_id[len("corridor-l"):]))
    settings = gym_settings or {}
    gym_id = env_id[len("gym:"):] if env_id.startswith("gym:") else env_id
    kwargs = {**settings.get("kwargs", {}), **kwargs}
    atari.register_ale_if_needed(gym, gym_id)
    env = gym.make(gym_id, **kwargs)
    if env_id.startswith("gym:") and atari.is_ale(env) and settings.get("atari") is not False:
        env.close()
        life = settings.get("terminal_on_life_loss")
        return AtariEnv(
            gym_id,
            terminal_on_life_loss=life is not False,
            frame_stack=settings.get("frame_stack") or 4,
            **kwargs,
        )
    return env
