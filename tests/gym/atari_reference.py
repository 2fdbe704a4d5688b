"""Reference data for the Atari parity test (`atari_preprocessing_matches_sb3`).

Runs Stable-Baselines3's own Atari pipeline, built by `make_atari_env(id, n_envs=1, seed=S)`
(gymnasium.make, SB3's Monitor, then SB3's AtariWrapper with its defaults or the game's
`wrapper_kwargs` (`terminal_on_life_loss=False`) and `env_kwargs` (`frameskip=1` for an
`ALE/*-v5` id, which the bridge sets itself), inside a
DummyVecEnv seeded S), then `VecFrameStack(venv, 4)` and `VecTransposeImage` (channel-first),
and records what the agent sees for a fixed, seeded sequence of random actions: every stacked
observation (4 x 84 x 84 uint8), the clipped reward, the done flag, the terminal stack of
every done step, and each finished game as the Monitor reports it (raw score, frames).

Usage: atari_reference.py OUT_DIR

Writes OUT_DIR/atari_reference.json (header, small) and one raw uint8 file per game and kind
(`atari_<game>_obs.u8`: steps x 4 x 84 x 84; `atari_<game>_final.u8`: one stack per done
step). Nothing here is committed: `make setup` regenerates it into .build/testdata/.

Why there is a torch stub: SB3 imports torch at module level (type hints, and modules of the
`vec_env` package this script never calls into), and the PyPI torch wheel is gigabytes.
The wrappers used here are numpy and OpenCV only. So, for THIS SCRIPT ONLY (never the
training runtime), a meta-path finder answers every `import torch...` with an empty module
whose attributes are inert placeholder classes, and `stable_baselines3` is registered as a
bare package (its `__path__` pointing at the installed directory) so its `__init__.py`, which
imports the torch-based algorithms, never runs. If any of SB3's code used here really called
torch, the placeholders would fail loudly rather than compute something different.
"""

import importlib.abc
import importlib.machinery
import importlib.metadata
import importlib.util
import json
import os
import sys
import types

import numpy as np

# (gymnasium id, seed, agent steps, action RNG seed, AtariWrapper kwargs, make kwargs).
# Breakout: random play loses its five lives well within the budget, so the run has life
# losses (done without game over) and full game resets; again without a lost life ending the
# episode; Pong covers a game without lives and a wider action set; ALE/Breakout-v5 a game
# with sticky actions whose own frame skip the bridge turns off.
GAMES = [
    ("BreakoutNoFrameskip-v4", 3, 320, 11, {}, {}),
    ("PongNoFrameskip-v4", 5, 250, 12, {}, {}),
    ("BreakoutNoFrameskip-v4", 3, 320, 11, {"terminal_on_life_loss": False}, {}),
    ("ALE/Breakout-v5", 4, 240, 13, {}, {"frameskip": 1}),
]


class _Placeholder(type):
    """A class whose every attribute is another placeholder class (`th.optim.Optimizer`)."""

    def __getattr__(cls, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _Placeholder(name, (), {})

    def __getitem__(cls, _item):
        return cls


class _TorchModule(types.ModuleType):
    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        value = _Placeholder(name, (), {})
        setattr(self, name, value)
        return value


class _TorchFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Serves `torch` and every `torch.*` submodule as a `_TorchModule`."""

    def find_spec(self, fullname, path, target=None):
        if fullname == "torch" or fullname.startswith("torch."):
            return importlib.machinery.ModuleSpec(fullname, self, is_package=True)
        return None

    def create_module(self, spec):
        module = _TorchModule(spec.name)
        module.__path__ = []
        return module

    def exec_module(self, module):
        pass


def import_sb3():
    """SB3's env helpers without torch and without `stable_baselines3/__init__.py`."""
    if "torch" not in sys.modules:
        try:
            import torch  # noqa: F401  (a real torch, if one happens to be installed)
        except ImportError:
            sys.meta_path.insert(0, _TorchFinder())
    spec = importlib.util.find_spec("stable_baselines3")
    if spec is None or not spec.submodule_search_locations:
        sys.exit("stable_baselines3 is not installed in this venv (make setup installs it)")
    package = types.ModuleType("stable_baselines3")
    package.__path__ = list(spec.submodule_search_locations)
    sys.modules["stable_baselines3"] = package
    from stable_baselines3.common.env_util import make_atari_env
    from stable_baselines3.common.vec_env import VecFrameStack, VecTransposeImage

    return make_atari_env, VecFrameStack, VecTransposeImage


def record(
    make_atari_env, VecFrameStack, VecTransposeImage, env_id, seed, steps, action_seed, wrapper_kwargs, env_kwargs, out_dir
):
    made = make_atari_env(env_id, n_envs=1, seed=seed, wrapper_kwargs=wrapper_kwargs, env_kwargs=env_kwargs)
    venv = VecTransposeImage(VecFrameStack(made, n_stack=4))
    n_actions = int(venv.action_space.n)
    actions = np.random.default_rng(action_seed).integers(0, n_actions, size=steps)
    life_loss = wrapper_kwargs.get("terminal_on_life_loss", True)
    game = env_id.split("NoFrameskip")[0].split("/")[-1].lower() + ("" if life_loss else "-no-life-loss")
    obs_name, final_name = f"atari_{game}_obs.u8", f"atari_{game}_final.u8"
    obs = venv.reset()
    assert obs.shape == (1, 4, 84, 84) and obs.dtype == np.uint8, obs.shape
    first = obs[0].copy()
    rewards, dones, episodes = [], [], []
    since_game = 0
    with open(os.path.join(out_dir, obs_name), "wb") as obs_file, open(
        os.path.join(out_dir, final_name), "wb"
    ) as final_file:
        for t in range(steps):
            obs, reward, done, infos = venv.step(np.array([actions[t]]))
            since_game += 1
            obs_file.write(np.ascontiguousarray(obs[0], np.uint8).tobytes())
            rewards.append(float(reward[0]))
            dones.append(bool(done[0]))
            info = infos[0]
            if done[0]:
                final = info["terminal_observation"]
                assert final.shape == (4, 84, 84) and final.dtype == np.uint8, final.shape
                final_file.write(np.ascontiguousarray(final).tobytes())
            if "episode" in info:
                episodes.append(
                    {
                        "step": t,
                        "score": float(info["episode"]["r"]),
                        "frames": int(info["episode"]["l"]),
                        "agent_steps": since_game,
                    }
                )
                since_game = 0
    venv.close()
    lives_lost = sum(dones) - len(episodes)
    return {
        "id": env_id,
        "terminal_on_life_loss": life_loss,
        "seed": seed,
        "steps": steps,
        "actions": [int(a) for a in actions],
        "reset_obs": first.ravel().tolist(),
        "reward": rewards,
        "done": dones,
        "episodes": episodes,
        "obs_file": obs_name,
        "final_file": final_name,
        "done_without_game_over": lives_lost,
    }


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: atari_reference.py OUT_DIR")
    out_dir = sys.argv[1]
    os.makedirs(out_dir, exist_ok=True)
    import ale_py
    import gymnasium

    gymnasium.register_envs(ale_py)
    helpers = import_sb3()
    games = [record(*helpers, *game, out_dir) for game in GAMES]
    breakout, no_life_loss = games[0], games[2]
    if breakout["done_without_game_over"] < 1 or not breakout["episodes"]:
        sys.exit("the Breakout run has no life loss or no finished game: choose another seed")
    if no_life_loss["done_without_game_over"] != 0 or not no_life_loss["episodes"]:
        sys.exit("the Breakout run without life loss must end games only: choose another seed")
    versions = {
        name: importlib.metadata.version(name)
        for name in ["stable_baselines3", "ale_py", "gymnasium", "numpy", "opencv-python-headless"]
    }
    with open(os.path.join(out_dir, "atari_reference.json"), "w") as f:
        json.dump({"versions": versions, "games": games}, f)
    for g in games:
        print(
            f"{g['id']}: {g['steps']} steps, {sum(g['done'])} dones, "
            f"{len(g['episodes'])} games {[(e['score'], e['frames'], e['agent_steps']) for e in g['episodes']]}"
        )


if __name__ == "__main__":
    main()
