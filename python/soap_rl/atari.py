"""Atari preprocessing of the gymnasium bridge (ARCHITECTURE.md, "The gymnasium bridge"), loaded into the embedded
interpreter next to bridge.py by envs/src/gym/python.rs, and of `soap_rl.make_env` for the same games in Python.

`AtariGame` drives one ALE env (ale_py's `AtariEnv` behind `gymnasium.make`) so that what the
agent sees equals Stable-Baselines3's `AtariWrapper` with its defaults, the pipeline every
published SB3/rl-zoo Atari number uses; equality is checked frame for frame against SB3 itself
by the `atari_preprocessing_matches_sb3` test. It is one state machine rather than a stack of
wrappers, but it makes the same raw `env.step`/`env.reset` calls in the same order, because
byte equality depends on every call (the no-op count comes from the env's own RNG, and the
max-pooled frame on a game over can come from an earlier agent step):

- a real reset is `env.reset(seed)` and then 1..=30 NOOPs (the count drawn from
  `env.unwrapped.np_random`), resetting again if a NOOP ends the game;
- one agent step repeats the action for 4 raw frames (fewer if the game ends), sums their
  rewards and shows the pixel-wise max of the last two raw frames; the two-frame buffer lives
  as long as the env, so a step cut short re-uses frames of earlier steps, as SB3's does;
- losing a life ends the training episode (`terminated`); the reset after it is one NOOP agent
  step, not a real reset, unless the game is over (or that NOOP ends it). With
  `terminal_on_life_loss=False` (AtariWrapper's flag, which drops its EpisodicLifeEnv) a lost
  life ends nothing and every reset is a real one;
- when the game has FIRE, every reset is followed by FIRE and then action 2 (each agent
  steps; a step that ends the episode resets again);
- the frame shown is the RGB screen to grayscale (OpenCV `RGB2GRAY`) resized to 84 x 84 with
  `INTER_AREA`; the training reward is the sign of the step's summed reward.

Besides the training signal, each step reports what SB3's Monitor sees beneath the wrappers:
the raw (unclipped) game reward since the last agent step (rewards of the frames stepped
inside a reset, by FIRE or a NOOP, count toward the next agent step), and whether the real
game ended (game over or ALE's own truncation). A game that ends inside a reset is restarted
there and its score dropped, as SB3's Monitor reports no episode from a reset either.
"""

import numpy as np

NOOP_MAX = 30
SKIP = 4
SIZE = 84
ATARI_ENTRY_POINT = "ale_py.env:AtariEnv"


class NotAtari(Exception):
    """Atari preprocessing was asked for an env that cannot take it."""


def register_ale_if_needed(gymnasium, env_id):
    """Registers ale_py's ids when `env_id` is unknown to `gymnasium` and ale_py is installed,
    so an ALE game needs no import of its own. Anything else is left to gymnasium.make's own
    error."""
    if env_id in gymnasium.registry:
        return
    try:
        import ale_py
    except ImportError:
        return
    gymnasium.register_envs(ale_py)


def one_frame_per_emulator_step(env, make, env_id, kwargs):
    """`env` as SB3's AtariWrapper expects it: an ALE env that skips frames itself is remade
    with frameskip=1 (by `make(env_id, kwargs)`), so the preprocessing's own 4-frame skip is the
    only one. Returns the env and a note for the log (None when nothing changed)."""
    skip = env.unwrapped._frameskip
    if skip == 1:
        return env, None
    if "frameskip" in kwargs:
        raise NotAtari(
            f"`{env_id}` with frameskip={skip} under SB3's Atari preprocessing would repeat each "
            f"action for {SKIP} x {skip} frames: set gym.kwargs frameskip = 1 (or gym.atari = false)"
        )
    env.close()
    env = make(env_id, {**kwargs, "frameskip": 1})
    made = env.spec.kwargs if env.spec is not None else {}
    sticky = made.get("repeat_action_probability", 0.0)
    note = (
        f"{env_id}: made with frameskip=1 (it skips {skip} frames itself), since SB3's Atari "
        f"preprocessing repeats each action for {SKIP} frames; its sticky actions stay "
        f"(repeat_action_probability {sticky})"
    )
    return env, note


def is_ale(env):
    """Whether `env` (as made by gymnasium.make) is an ALE game: its spec's entry point, or the
    class of the innermost env when the spec says nothing (an env built from a class)."""
    spec = getattr(env, "spec", None)
    entry = getattr(spec, "entry_point", None)
    if isinstance(entry, str):
        return entry == ATARI_ENTRY_POINT
    inner = type(env.unwrapped)
    return inner.__module__.startswith("ale_py") and inner.__name__ == "AtariEnv"


class AtariGame:
    """One ALE env with SB3 AtariWrapper semantics; frames come out as 84 x 84 uint8 arrays."""

    def __init__(self, env, terminal_on_life_loss=True):
        try:
            import cv2
        except ImportError as e:
            raise NotAtari(
                "Atari preprocessing needs OpenCV (opencv-python-headless in the bridge's venv; make setup installs it)"
            ) from e
        # The same kernels on every machine: OpenCL could pick a device-specific resize.
        cv2.ocl.setUseOpenCL(False)
        self.cv2 = cv2
        self.env = env
        self.terminal_on_life_loss = terminal_on_life_loss
        self.ale = env.unwrapped.ale
        meanings = list(env.unwrapped.get_action_meanings())
        if not meanings or meanings[0] != "NOOP":
            raise NotAtari(f"action 0 must be NOOP for no-op resets, the game's actions are {meanings}")
        self.fire = "FIRE" in meanings
        if self.fire and (meanings[1] != "FIRE" or len(meanings) < 3):
            raise NotAtari(f"fire resets need FIRE as action 1 and at least 3 actions, the game's are {meanings}")
        shape = env.observation_space.shape
        if shape is None or len(shape) != 3 or shape[2] != 3:
            raise NotAtari(f"Atari preprocessing needs RGB screens (obs_type='rgb'), the env gives {shape}")
        self.pool = np.zeros((2, *shape), dtype=env.observation_space.dtype)
        self.lives = 0
        self.game_over = True
        self.score = 0.0

    # Raw env calls, with the score the Monitor would count.

    def _real_reset(self, seed):
        obs, _ = self.env.reset(seed=seed)
        self.score = 0.0
        return obs

    def _frame_step(self, action):
        obs, reward, terminated, truncated, _ = self.env.step(action)
        self.score += float(reward)
        return obs, float(reward), terminated or truncated, terminated, truncated

    # The layers, innermost first.

    def _noop_reset(self, seed):
        obs = self._real_reset(seed)
        for _ in range(int(self.env.unwrapped.np_random.integers(1, NOOP_MAX + 1))):
            obs, _, ended, _, _ = self._frame_step(0)
            if ended:
                obs = self._real_reset(seed)
        return obs

    def _skip_step(self, action):
        total = 0.0
        terminated = truncated = False
        for i in range(SKIP):
            obs, reward, ended, terminated, truncated = self._frame_step(action)
            total += reward
            if i >= SKIP - 2:
                self.pool[i - (SKIP - 2)] = obs
            if ended:
                break
        return np.maximum(self.pool[0], self.pool[1]), total, terminated, truncated

    def _life_step(self, action):
        obs, total, terminated, truncated = self._skip_step(action)
        self.game_over = terminated or truncated
        lives = self.ale.lives()
        # Only a drop to a positive count is a lost life: a game can sit at 0 lives for a
        # few frames before it reports the game over itself.
        if self.terminal_on_life_loss and 0 < lives < self.lives:
            terminated = True
        self.lives = lives
        return obs, total, terminated, truncated

    def _life_reset(self, seed):
        if self.game_over or not self.terminal_on_life_loss:
            obs = self._noop_reset(seed)
        else:
            obs, _, terminated, truncated = self._skip_step(0)
            if terminated or truncated:
                obs = self._noop_reset(seed)
        self.lives = self.ale.lives()
        return obs

    def _fire_reset(self, seed):
        self._life_reset(seed)
        obs = None
        for action in (1, 2):
            obs, _, terminated, truncated = self._life_step(action)
            if terminated or truncated:
                self._life_reset(seed)
        return obs

    def _warp(self, screen):
        gray = self.cv2.cvtColor(screen, self.cv2.COLOR_RGB2GRAY)
        return self.cv2.resize(gray, (SIZE, SIZE), interpolation=self.cv2.INTER_AREA)

    # What the bridge calls.

    def reset(self, seed):
        """The first frame of a training episode (after a lost life: of the same game)."""
        screen = self._fire_reset(seed) if self.fire else self._life_reset(seed)
        return self._warp(screen)

    def step(self, action):
        """(frame, clipped reward, terminated, truncated, raw score since the last step, game over)."""
        screen, total, terminated, truncated = self._life_step(action)
        score, self.score = self.score, 0.0
        return self._warp(screen), float(np.sign(total)), terminated, truncated, score, self.game_over
