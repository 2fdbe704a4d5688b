"""The Python half of the gymnasium bridge (ARCHITECTURE.md, "The gymnasium bridge"), loaded into the embedded
interpreter by envs/src/gym/python.rs.

One `Bridge` wraps one gymnasium env. It checks the spaces once, then turns every observation
into the flat float32 bytes the Rust side copies into its buffers, and every action from the
Rust side into what the env expects:

- observations: `gymnasium.spaces.flatten` (Box flattened, Discrete and MultiDiscrete one-hot,
  MultiBinary as 0/1, Dict in key order, Tuple in order), cast to float32, with every uint8
  image leaf (SB3's `is_image_space`: a 3-d uint8 Box on [0, 255]) divided by 255 as SB3's
  `preprocess_obs` does for an MLP policy;
- actions: Discrete as `start + index`; Box reshaped and clipped to the bounds, exactly
  `np.clip(action, low, high)` as SB3 clips before `env.step`.

Anything else raises `Unsupported` with one line naming the space.

ALE games (any id whose env is ale_py's `AtariEnv`) get SB3's Atari preprocessing instead
(`soap_gym_atari.AtariGame`, python/soap_rl/atari.py) unless the config turns it off: the observation is one
84 x 84 grayscale frame as raw 0..255 float32 values (the CNN divides by 255; the Rust side
stacks the frames), and `step` also returns the raw game score and whether the game ended.
An ALE id that is not registered yet registers itself by importing ale_py. An id that skips
frames itself (`ALE/*-v5`: frameskip 4) is made with `frameskip=1` under the preprocessing,
which repeats each action for 4 frames, so an agent step stays 4 frames; its sticky actions
stay. An explicit `frameskip` other than 1 in the kwargs is refused instead.
"""

import importlib
import os
import json

import gymnasium
import numpy as np
from gymnasium import spaces

import soap_gym_atari

OBSERVATION_KINDS = "Box, Discrete, MultiBinary, MultiDiscrete, Dict, Tuple"
ACTION_KINDS = "Discrete, Box"


class Unsupported(Exception):
    """A space the bridge cannot flatten or act in."""


def is_image(space):
    """SB3's is_image_space(check_channels=False): a 3-d uint8 Box on [0, 255]."""
    return (
        isinstance(space, spaces.Box)
        and len(space.shape) == 3
        and space.dtype == np.uint8
        and bool(np.all(space.low == 0))
        and bool(np.all(space.high == 255))
    )


def divisors(space, what):
    """Per flat position, what SB3 divides by: 255 inside image leaves, else 1 (flatten's order)."""
    if isinstance(space, spaces.Box):
        return [np.full(spaces.flatdim(space), 255.0 if is_image(space) else 1.0, np.float32)]
    if isinstance(space, (spaces.Discrete, spaces.MultiBinary, spaces.MultiDiscrete)):
        return [np.ones(spaces.flatdim(space), np.float32)]
    if isinstance(space, spaces.Tuple):
        return [d for s in space.spaces for d in divisors(s, what)]
    if isinstance(space, spaces.Dict):
        return [d for s in space.spaces.values() for d in divisors(s, what)]
    raise Unsupported(f"{what} space {space} is not supported (supported: {OBSERVATION_KINDS})")


def make(env_id, kwargs, wrappers):
    """`gymnasium.make(env_id, **kwargs)` with the wrappers applied, innermost first."""
    env = gymnasium.make(env_id, **kwargs)
    for path in wrappers:
        module, _, name = path.rpartition(".")
        env = getattr(importlib.import_module(module), name)(env)
    return env


def software_gl_unless_set():
    """MuJoCo's offscreen rendering through OSMesa (a software OpenGL from Debian's libosmesa6)
    unless the user chose a backend (MUJOCO_GL=egl on a GPU machine); read when gymnasium first
    imports its MuJoCo renderer."""
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    if os.environ["MUJOCO_GL"] == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")


def rgb_picture(screen):
    """An rgb_array render as (height, width, RGB bytes), what the Rust side reads."""
    frame = np.ascontiguousarray(screen, dtype=np.uint8)
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise Unsupported(f"render() gave an array of shape {frame.shape}, not height x width x 3")
    return frame.shape[0], frame.shape[1], frame.tobytes()


class MujocoPainter:
    """Pictures of a native MuJoCo env's state: gymnasium's env of the same id, made with
    render_mode="rgb_array", put in that state (`set_state(qpos, qvel)`) and rendered with its
    own camera."""

    def __init__(self, env_id):
        software_gl_unless_set()
        self.env = gymnasium.make(env_id, render_mode="rgb_array")
        self.env.reset(seed=0)

    def paint(self, qpos, qvel):
        self.env.unwrapped.set_state(np.frombuffer(qpos, np.float64), np.frombuffer(qvel, np.float64))
        return rgb_picture(self.env.render())


class Bridge:
    """One gymnasium env behind the flat-float32 contract of the Rust `Environment` trait."""

    @staticmethod
    def painter(env_id):
        """A :class:`MujocoPainter` for the native MuJoCo env `env_id`."""
        return MujocoPainter(env_id)

    def __init__(self, env_id, kwargs_json, wrappers, atari=None, terminal_on_life_loss=None):
        kwargs = json.loads(kwargs_json)
        if kwargs.get("render_mode") == "rgb_array":
            software_gl_unless_set()
        soap_gym_atari.register_ale_if_needed(gymnasium, env_id)
        self.env = make(env_id, kwargs, wrappers)
        # One line for the log (once per process), or None.
        self.note = None
        ale = soap_gym_atari.is_ale(self.env)
        if atari and not ale:
            raise soap_gym_atari.NotAtari(f"`{env_id}` is not an ALE game (its env is not ale_py's AtariEnv)")
        # None: the game's own choice (preprocess every ALE game); False: the raw screens.
        preprocess = ale and atari is not False
        if terminal_on_life_loss is not None and not preprocess:
            raise soap_gym_atari.NotAtari(
                f"gym.terminal_on_life_loss sets SB3's Atari preprocessing, which `{env_id}` does not get"
            )
        if preprocess:
            self.env, self.note = soap_gym_atari.one_frame_per_emulator_step(
                self.env, lambda i, k: make(i, k, wrappers), env_id, kwargs
            )
        self.game = (
            soap_gym_atari.AtariGame(self.env, terminal_on_life_loss is not False) if preprocess else None
        )
        # (channels, height, width) of one observation when it is one preprocessed frame.
        self.frame_shape = None
        if self.game is not None:
            size = soap_gym_atari.SIZE
            self.frame_shape = (1, size, size)
            self.scale, self.plain_box = None, False
            self.obs_low, self.obs_high = [0.0] * (size * size), [255.0] * (size * size)
            self.discrete, self.start, self.n = True, 0, int(self.env.action_space.n)
            return
        obs_space = self.env.observation_space
        div = np.concatenate(divisors(obs_space, "observation"))
        self.obs_space = obs_space
        self.scale = div if bool(np.any(div != 1.0)) else None
        # A plain float32 Box needs no flatten dispatch: its flatten is a copy in that dtype.
        self.plain_box = isinstance(obs_space, spaces.Box) and obs_space.dtype == np.float32
        flat = spaces.flatten_space(obs_space)
        low = np.asarray(flat.low, np.float32)
        high = np.asarray(flat.high, np.float32)
        if self.scale is not None:
            low, high = low / div, high / div
        self.obs_low, self.obs_high = low.tolist(), high.tolist()

        act = self.env.action_space
        if isinstance(act, spaces.Discrete):
            self.discrete, self.start, self.n = True, int(act.start), int(act.n)
        elif isinstance(act, spaces.Box):
            self.discrete = False
            self.act_shape, self.act_low, self.act_high = act.shape, act.low, act.high
            self.act_bounds = (
                np.asarray(act.low, np.float32).ravel().tolist(),
                np.asarray(act.high, np.float32).ravel().tolist(),
            )
        else:
            raise Unsupported(f"action space {act} is not supported (supported: {ACTION_KINDS})")

    def flat(self, obs):
        """The observation as flat float32 bytes (flatten, cast, images / 255)."""
        if self.plain_box:
            # tobytes is C order, flatten's order; asarray copies only if obs is not float32.
            return np.asarray(obs, np.float32).tobytes()
        out = np.asarray(spaces.flatten(self.obs_space, obs), np.float32)
        if self.scale is not None:
            out = out / self.scale
        return out.tobytes()

    def reset(self, seed):
        if self.game is not None:
            return np.asarray(self.game.reset(seed), np.float32).tobytes()
        obs, _info = self.env.reset(seed=seed)
        return self.flat(obs)

    def action(self, value):
        """What `env.step` receives for the Rust side's action (an index, or f32 bytes)."""
        if self.discrete:
            return self.start + value
        a = np.frombuffer(value, np.float32).reshape(self.act_shape)
        return np.clip(a, self.act_low, self.act_high)

    def step(self, value):
        if self.game is not None:
            frame, reward, terminated, truncated, score, over = self.game.step(value)
            return np.asarray(frame, np.float32).tobytes(), reward, bool(terminated), bool(truncated), score, over
        action = self.start + value if self.discrete else self.action(value)
        obs, reward, terminated, truncated, _info = self.env.step(action)
        return self.flat(obs), float(reward), bool(terminated), bool(truncated)

    def render(self):
        """The current picture as (height, width, RGB bytes), or None when the env was not made
        with render_mode="rgb_array"."""
        if self.env.render_mode != "rgb_array":
            return None
        return rgb_picture(self.env.render())

    def close(self):
        self.env.close()
