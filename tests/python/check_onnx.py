"""Runs an exported soap-rl policy (ONNX) under onnxruntime over the reference trajectory that
`learner export --reference` recorded with the Rust acting mirror, and prints one JSON line:
the largest absolute difference per output and the largest difference relative to
max(1, |reference|) (float32 holds a value of 30 to 2e-6 only), whether the greedy actions agree, and whether a
free-running replay (the graph's own state fed back, episode starts as recorded) takes the
same actions.

usage: check_onnx.py POLICY.onnx REFERENCE.safetensors
"""
import json
import sys

import numpy as np
from safetensors import safe_open

import soap_rl


def main(model_path, reference_path):
    agent = soap_rl.Agent(model_path)
    with safe_open(reference_path, framework="numpy") as f:
        ref = {k: f.get_tensor(k) for k in f.keys()}
        meta = f.metadata()
    steps = ref["obs"].shape[0]
    obs = ref["obs"].reshape((steps,) + agent.obs_shape)
    start = ref["episode_start"].astype(bool)
    # Teacher-forced: every step from its recorded state, all steps as one batch.
    out = agent.step(obs, ref["state"], start, deterministic=True)
    n = agent.n_options
    pairs = {
        "state_out": (out["state_out"], ref["state_out"]),
        "values": (out["values"].reshape(steps, -1), ref["values"]),
    }
    if "zeta" in out:
        pairs["zeta"] = (out["zeta"], ref["zeta"])
    if agent.discrete:
        log_probs = ref["log_probs"].reshape(out["log_probs"].shape)
        pairs["log_probs"] = (out["log_probs"], log_probs)
        probs = np.exp(log_probs)
        zeta = ref["zeta"].reshape(steps, -1) if not agent.signature["recurrent"] else np.ones((steps, 1))
        pairs["action_probs"] = (out["action_probs"], (zeta[:, :, None] * probs).sum(axis=1))
        greedy = bool((out["action"] == ref["action"][:, 0].astype(np.int64)).all())
    else:
        pairs["mean"] = (out["mean"], ref["mean"].reshape(out["mean"].shape))
        pairs["log_std"] = (out["log_std"].reshape(-1), ref["log_std"])
        pairs["action"] = (out["action"], ref["action"])
    diffs = {k: np.abs(a - b).max() for k, (a, b) in pairs.items()}
    rel = {k: (np.abs(a - b) / np.maximum(1.0, np.abs(b))).max() for k, (a, b) in pairs.items()}
    if not agent.discrete:
        greedy = bool(rel["action"] <= 1e-5)
    # Free-running: the graph carries its own state from step to step.
    state = agent.initial_state(1)
    free = True
    for t in range(steps):
        o = agent.step(obs[t : t + 1], state, start[t : t + 1], deterministic=True)
        if agent.discrete:
            free &= int(o["action"][0]) == int(ref["action"][t, 0])
        else:
            free &= bool(np.abs(o["action"][0] - ref["action"][t]).max() <= 1e-4)
        state = o["state_out"]
    print(
        json.dumps(
            {
                "steps": steps,
                "env": agent.env_id,
                "algo": agent.algo,
                "options": n,
                "max_abs": {k: float(v) for k, v in diffs.items()},
                "max_rel": {k: float(v) for k, v in rel.items()},
                "greedy_actions_equal": greedy,
                "free_running_actions_equal": bool(free),
                "seed": int(meta.get("seed", "0")),
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
