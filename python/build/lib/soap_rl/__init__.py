"""Play soap-rl policies from Python.

`load(run_dir)` returns an :class:`Agent` over the run's exported ONNX graph, with
Stable-Baselines3's ``predict(obs, state, episode_start, deterministic)``; `make_env(env_id)`
builds the gymnasium env a run's id names (the paper's corridor is implemented here).
"""
from .agent import Agent, load
from .envs import make_env

__all__ = ["Agent", "load", "make_env"]
