"""An exported soap-rl policy behind Stable-Baselines3's ``predict`` signature.

The graph (see the soap-export crate) computes one acting step: from an observation, the
carried memory (the option belief zeta, a committed option, or LSTM states) and an
episode-start flag, it returns the action and the memory for the next step. Sampling noise is
an input: zeros give the deterministic policy, Gumbel and normal draws sample it.
"""
import json
import os
import shutil
import subprocess

import numpy as np
import onnxruntime as ort

POLICY_FILE = "policy.onnx"
SIGNATURE_KEY = "soap_rl"


class Agent:
    """A policy loaded from an exported ONNX graph.

    ``signature`` describes the run (env id, algorithm, spaces, the state's width); the graph
    runs on onnxruntime's CPU provider.
    """

    def __init__(self, path, seed=None):
        options = ort.SessionOptions()
        options.log_severity_level = 3
        self.session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        if SIGNATURE_KEY not in meta:
            raise ValueError(f"{path} is not a soap-rl policy (no '{SIGNATURE_KEY}' metadata)")
        self.signature = json.loads(meta[SIGNATURE_KEY])
        self.env_id = self.signature["env"]
        self.algo = self.signature["algo"]
        self.n_options = self.signature["n_options"]
        self.state_dim = self.signature["state_dim"]
        self.obs_shape = tuple(self.signature["obs_shape"])
        self.discrete = self.signature["discrete_actions"] is not None
        self.outputs = [o.name for o in self.session.get_outputs()]
        self.rng = np.random.default_rng(seed)

    def make_env(self, **kwargs):
        """The gymnasium env of the run, with the run's gym settings (an ALE game preprocessed
        and stacked as the learner trained on it)."""
        from .envs import make_env

        return make_env(self.env_id, self.signature.get("gym"), **kwargs)

    def initial_state(self, n_envs=1):
        """The memory of ``n_envs`` envs at an episode start."""
        if self.signature["recurrent"]:
            return np.zeros((n_envs, self.state_dim), np.float32)
        return np.full((n_envs, self.state_dim), 1.0 / self.n_options, np.float32)

    def step(self, obs, state, episode_start, deterministic=True):
        """One graph call on a batch: a dict of every output (``action``, ``state_out``,
        ``values``, ``log_probs``/``action_probs`` or ``mean``/``log_std``, ``zeta``)."""
        obs = np.asarray(obs, np.float32).reshape((-1,) + self.obs_shape)
        batch = obs.shape[0]
        width = self.signature["discrete_actions"] or len(self.signature["action_low"])
        if deterministic:
            action_noise = np.zeros((batch, width), np.float32)
            option_noise = np.zeros((batch, 2, self.n_options), np.float32)
        else:
            option_noise = self.rng.gumbel(size=(batch, 2, self.n_options)).astype(np.float32)
            if self.discrete:
                action_noise = self.rng.gumbel(size=(batch, width)).astype(np.float32)
            else:
                action_noise = self.rng.standard_normal((batch, width)).astype(np.float32)
        feeds = {
            "obs": obs,
            "state": np.asarray(state, np.float32).reshape(batch, self.state_dim),
            "episode_start": np.asarray(episode_start, bool).reshape(batch),
            "action_noise": action_noise,
            "option_noise": option_noise,
        }
        return dict(zip(self.outputs, self.session.run(None, feeds)))

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        """Stable-Baselines3's ``model.predict``: the action(s) and the next state.

        A single observation gives a single action; a batch (leading axis) gives one per row.
        ``state=None`` starts every env's episode; ``episode_start`` (bools, one per env) resets
        the memory of the envs whose observation is an episode's first. Continuous actions are
        clipped to the action space's bounds, as SB3 does.
        """
        obs = np.asarray(observation, np.float32)
        single = obs.shape == self.obs_shape or (obs.ndim == 0 and self.obs_shape == (1,))
        obs = obs.reshape((-1,) + self.obs_shape)
        batch = obs.shape[0]
        if state is None:
            state = self.initial_state(batch)
            episode_start = np.ones(batch, bool)
        elif episode_start is None:
            episode_start = np.zeros(batch, bool)
        out = self.step(obs, state, np.asarray(episode_start, bool).reshape(batch), deterministic)
        action = out["action"]
        if not self.discrete:
            low = np.asarray(self.signature["action_low"], np.float32)
            high = np.asarray(self.signature["action_high"], np.float32)
            action = np.clip(action, low, high)
        if single:
            action = action[0]
        return action, out["state_out"]


def load(run_dir, export=True, seed=None):
    """The agent of ``run_dir``: its ``policy.onnx``, exported first with ``learner export``
    when it is missing and ``export`` is true (the ``learner`` binary from ``$SOAP_LEARNER`` or
    the PATH). A path to an ``.onnx`` file is loaded as it is. ``seed`` seeds the sampling of
    ``predict(deterministic=False)``."""
    path = run_dir if str(run_dir).endswith(".onnx") else os.path.join(run_dir, POLICY_FILE)
    if not os.path.exists(path):
        learner = os.environ.get("SOAP_LEARNER") or shutil.which("learner")
        if not export or learner is None:
            raise FileNotFoundError(
                f"{path} does not exist: run `learner export --run-dir {run_dir}` first"
            )
        subprocess.run([learner, "export", "--run-dir", str(run_dir)], check=True, capture_output=True)
    return Agent(path, seed=seed)
