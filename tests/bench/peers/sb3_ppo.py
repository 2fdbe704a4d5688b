"""Stable-Baselines3's PPO at the settings of one of our runs: the SB3 side of `make bench-peers`.

Reads the resolved config our learner prints (`learner train ... --print-config`, TOML) and
builds the SB3 run that config describes, the way rl-zoo builds it from its `ppo.yml`:

- the env: `make_vec_env(id, n_envs, seed)` (a DummyVecEnv of Monitor-wrapped envs), or for an
  Atari id `make_atari_env` (SB3's AtariWrapper, with `gym.terminal_on_life_loss`) followed by
  `VecFrameStack` (`gym.frame_stack`, 4 by default for Atari); `VecNormalize` with the agent's
  gamma when `ppo.normalize` is set (rl-zoo passes the algorithm's gamma to it too);
- PPO with every `[ppo]` key (a `lin_X` schedule is rl-zoo's linear decay `progress * X`) and
  `policy_kwargs` from `[model]` (net_arch, activation, ortho_init) and `ppo.log_std_init`,
  Adam's eps from `ppo.adam_eps`; MlpPolicy, or CnnPolicy (NatureCNN) for image observations.

Any key this script cannot reproduce in SB3 with the value the config has is an error, so the
two sides cannot silently differ. The policy runs on the CPU with torch's default thread count.
After `learn(total_timesteps)` it saves the model (and the VecNormalize statistics), as rl-zoo
does at the end of a run, and writes a JSON summary: `num_timesteps` (the env steps done), the
seconds spent in `learn`, the last 100 episodes' mean return, the versions and torch's threads.

Usage: sb3_ppo.py CONFIG.toml OUT_DIR   (writes OUT_DIR/summary.json and OUT_DIR/model.zip)
       sb3_ppo.py --versions            (prints the versions as JSON)
"""

import json
import os
import sys
import time
import tomllib

# An Atari id of ale-py, as our learner recognises one (common/src/config/env_defaults.rs).
ATARI_MARKERS = ("ALE/", "NoFrameskip-v")
# SB3's fixed gain of the action head under ortho_init; ours is configurable.
SB3_ACTION_HEAD_GAIN = 0.01

# Keys of the config this script reads; any other key is refused (see `check_keys`).
KNOWN = {
    "": {"env", "algo", "total_steps", "seed", "ppo", "options", "model", "gym"},
    "ppo": {
        "learning_rate", "n_envs", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda",
        "clip_range", "norm_adv", "ent_coef", "vf_coef", "max_grad_norm", "target_kl",
        "adam_eps", "normalize", "log_std_init",
    },
    "model": {
        "net_arch", "activation", "ortho_init", "action_head_gain", "lstm_hidden_size",
        "enable_critic_lstm",
    },
    "gym": {"imports", "kwargs", "wrappers", "atari", "terminal_on_life_loss", "step_timeout", "frame_stack"},
}


def versions():
    """The versions of everything the SB3 side runs on, and torch's thread count."""
    import ale_py
    import gymnasium
    import mujoco
    import numpy
    import stable_baselines3
    import torch

    return {
        "python": sys.version.split()[0],
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "gymnasium": gymnasium.__version__,
        "ale_py": ale_py.__version__,
        "mujoco": mujoco.__version__,
        "numpy": numpy.__version__,
    }


def check_keys(config):
    """Refuses a config with a section or key this script does not know how to reproduce."""
    for section, keys in KNOWN.items():
        table = config if section == "" else config.get(section, {})
        unknown = set(table) - keys
        if unknown:
            raise SystemExit(f"sb3_ppo: config [{section or 'top'}] has keys this script does not map: {sorted(unknown)}")
    if config["algo"] != "ppo":
        raise SystemExit(f"sb3_ppo: only algo = ppo has an SB3 counterpart here, not {config['algo']!r}")


def schedule(value):
    """A constant or rl-zoo's `lin_X` (X times SB3's progress_remaining, 1 at the start, 0 at the end)."""
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[len("lin_"):])
        return lambda progress_remaining: progress_remaining * start
    if isinstance(value, str):
        return float(value)
    raise SystemExit(f"sb3_ppo: cannot read schedule {value!r}")


def is_atari(env_id, gym):
    """Whether our learner applies the Atari preprocessing to this id (gym.atari, else the id)."""
    flag = gym.get("atari")
    if flag is not None:
        return bool(flag)
    return any(marker in env_id for marker in ATARI_MARKERS)


def make_env(config):
    """The vectorised env the config trains on, as SB3 and rl-zoo build it."""
    import importlib

    import gymnasium
    from stable_baselines3.common.env_util import make_atari_env, make_vec_env
    from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize

    ppo, gym = config["ppo"], config.get("gym", {})
    env_id = config["env"].removeprefix("gym:")
    if gym.get("wrappers"):
        raise SystemExit(f"sb3_ppo: gym.wrappers {gym['wrappers']} are not reproduced here")
    for module in gym.get("imports", []):
        importlib.import_module(module)
    env_kwargs = dict(gym.get("kwargs", {}))
    n_envs, seed = ppo["n_envs"], config["seed"]
    if is_atari(env_id, gym):
        import ale_py

        gymnasium.register_envs(ale_py)
        wrapper_kwargs = {}
        if gym.get("terminal_on_life_loss") is not None:
            wrapper_kwargs["terminal_on_life_loss"] = bool(gym["terminal_on_life_loss"])
        if env_id.startswith("ALE/"):
            env_kwargs.setdefault("frameskip", 1)
        venv = make_atari_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, wrapper_kwargs=wrapper_kwargs)
        stack = gym.get("frame_stack") or 4
    else:
        if gym.get("terminal_on_life_loss") is not None:
            raise SystemExit("sb3_ppo: gym.terminal_on_life_loss without the Atari preprocessing")
        venv = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
        stack = gym.get("frame_stack") or 1
    if stack > 1:
        venv = VecFrameStack(venv, n_stack=stack)
    if ppo["normalize"]:
        venv = VecNormalize(venv, gamma=ppo["gamma"])
    return venv


def policy_kwargs(config, image):
    """SB3's policy_kwargs for the config's `[model]` and the Gaussian head's log_std_init."""
    import torch.nn as nn

    model, ppo = config["model"], config["ppo"]
    if model["ortho_init"] and model["action_head_gain"] != SB3_ACTION_HEAD_GAIN:
        raise SystemExit(f"sb3_ppo: SB3's action head gain is {SB3_ACTION_HEAD_GAIN}, the config has {model['action_head_gain']}")
    activation = {"tanh": nn.Tanh, "relu": nn.ReLU}[model["activation"]]
    arch = model["net_arch"]
    kwargs = {
        "net_arch": {"pi": list(arch["pi"]), "vf": list(arch["vf"])},
        "activation_fn": activation,
        "ortho_init": model["ortho_init"],
        "log_std_init": ppo["log_std_init"],
        "optimizer_kwargs": {"eps": ppo["adam_eps"]},
    }
    if image:
        # CnnPolicy shares its NatureCNN between policy and value, as our Atari policy does.
        kwargs["share_features_extractor"] = True
    return kwargs


def train(config, out_dir):
    """Trains the config's PPO in SB3 and writes `out_dir/summary.json`; returns the summary."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.preprocessing import is_image_space

    check_keys(config)
    ppo = config["ppo"]
    venv = make_env(config)
    image = is_image_space(venv.observation_space)
    model = PPO(
        "CnnPolicy" if image else "MlpPolicy",
        venv,
        learning_rate=schedule(ppo["learning_rate"]),
        n_steps=ppo["n_steps"],
        batch_size=ppo["batch_size"],
        n_epochs=ppo["n_epochs"],
        gamma=ppo["gamma"],
        gae_lambda=ppo["gae_lambda"],
        clip_range=schedule(ppo["clip_range"]),
        normalize_advantage=ppo["norm_adv"],
        ent_coef=ppo["ent_coef"],
        vf_coef=ppo["vf_coef"],
        max_grad_norm=ppo["max_grad_norm"],
        target_kl=ppo.get("target_kl"),
        policy_kwargs=policy_kwargs(config, image),
        seed=config["seed"],
        device="cpu",
        verbose=0,
    )
    started = time.perf_counter()
    model.learn(total_timesteps=config["total_steps"])
    learn_s = time.perf_counter() - started
    os.makedirs(out_dir, exist_ok=True)
    model.save(os.path.join(out_dir, "model.zip"))
    if ppo["normalize"]:
        venv.save(os.path.join(out_dir, "vecnormalize.pkl"))
    returns = [e["r"] for e in model.ep_info_buffer]
    summary = {
        "env": config["env"],
        "num_timesteps": int(model.num_timesteps),
        "total_steps": config["total_steps"],
        "learn_s": learn_s,
        "episodes_in_buffer": len(returns),
        "final_return_mean": sum(returns) / len(returns) if returns else None,
        "policy": "CnnPolicy" if image else "MlpPolicy",
        "versions": versions(),
    }
    with open(os.path.join(out_dir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    return summary


def main(argv):
    if argv == ["--versions"]:
        print(json.dumps(versions()))
        return 0
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    with open(argv[0], "rb") as f:
        config = tomllib.load(f)
    summary = train(config, argv[1])
    print(f"sb3 ppo {summary['env']}: {summary['num_timesteps']} env steps, learn {summary['learn_s']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
