"""The driver of `make bench-peers`: our PPO against Stable-Baselines3's PPO at identical settings.

For each workload it asks our learner for the resolved config (`--print-config`: the per-env
defaults of common/src/config/env_defaults.toml), rounds the budget up to a whole number of
rollouts (n_envs x n_steps; both sides would otherwise round up on their own, and the linear
schedules would end below zero), and then runs alternating pairs, ours first, each a fresh
process at the same config and seed:

- ours: `learner --env ENV --algo ppo --total-steps N --seed S --run-dir DIR --quiet`, with the
  binary's default threads and backend (RAYON_NUM_THREADS left for the binary to set);
- SB3: `sb3_ppo.py CONFIG.toml DIR` in the SB3 venv, torch at its default thread count.

Each run's whole-process wall time is measured here, and its CPU time (user + sys of the child,
from os.wait4). A run that exits nonzero, leaves no summary, or did not do exactly the budget's
env steps (ours: summary.json `env_steps`; SB3: `model.num_timesteps`) stops the bench with an
error. Our run's own config.toml must equal the config given to SB3. The medians per side and
SB3/ours go to stdout and to OUT/table.md and OUT/table.json, with every run, the versions and
the 1-minute load average at the start of each run. Python 3.11+ (tomllib), standard library only.

Usage: run.py --learner PATH --sb3-python PATH [--pairs N] [--out DIR] [--quick] [--only NAME]
"""

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass

HERE = os.path.dirname(os.path.abspath(__file__))
SB3_SCRIPT = os.path.join(HERE, "sb3_ppo.py")
# Variables that would set either side's thread count from outside: each side keeps its default.
THREAD_VARS = ("RAYON_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class Workload:
    """One comparison: an env id of our learner, its budget, the budget of `--quick`, and a label
    with the settings that set its cost (envs x steps per rollout, the network)."""

    name: str
    env: str
    steps: int
    quick_steps: int
    what: str


WORKLOADS = [
    Workload("cartpole", "CartPole-v1", 100_000, 2_048, "CartPole-v1 (8 x 32, MLP 64x64 tanh)"),
    Workload("breakout", "gym:BreakoutNoFrameskip-v4", 20_480, 1_024, "Breakout (8 x 128, NatureCNN, 4 frames)"),
    Workload("halfcheetah", "HalfCheetah-v5", 50_000, 1_024, "HalfCheetah-v5 (1 x 512, 256x256 ReLU, VecNormalize)"),
]


def load1():
    """The 1-minute load average."""
    with open("/proc/loadavg") as f:
        return float(f.read().split()[0])


def child_env():
    """This process's environment without the thread-count variables."""
    return {k: v for k, v in os.environ.items() if k not in THREAD_VARS}


def capture(cmd):
    """stdout of `cmd`, which must succeed."""
    done = subprocess.run(cmd, env=child_env(), capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"bench-peers: {' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")
    return done.stdout


def resolve(learner, workload, steps, seed):
    """Our resolved config for `workload` at a budget of `steps` rounded up to whole rollouts."""
    base = [learner, "--env", workload.env, "--algo", "ppo", "--seed", str(seed), "--print-config"]
    first = tomllib.loads(capture(base + ["--total-steps", str(steps)]))
    rollout = first["ppo"]["n_envs"] * first["ppo"]["n_steps"]
    budget = math.ceil(steps / rollout) * rollout
    text = capture(base + ["--total-steps", str(budget)])
    config = tomllib.loads(text)
    assert config["total_steps"] == budget, (config["total_steps"], budget)
    return budget, text, config


def timed(cmd, log_path):
    """Runs `cmd` with its output in `log_path`, in the log's directory (where MuJoCo's warning
    log lands); returns (exit code, wall s, user s, sys s, max RSS MB)."""
    with open(log_path, "w") as log:
        started = time.perf_counter()
        proc = subprocess.Popen(cmd, env=child_env(), cwd=os.path.dirname(log_path), stdout=log, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - started
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, wall, usage.ru_utime, usage.ru_stime, usage.ru_maxrss / 1024


def fail(what, log_path):
    """Stops the bench, showing the end of the run's log."""
    try:
        with open(log_path) as f:
            tail = f.read()[-3000:]
    except OSError:
        tail = "(no log)"
    sys.exit(f"bench-peers: {what}\n--- {log_path} (end) ---\n{tail}")


def run_child(cmd, run_dir, what):
    """Runs one side's process into `run_dir`, failing loudly unless it exits 0 and leaves a
    readable summary.json; returns its timings, the load at its start and that summary."""
    log = run_dir + ".log"
    load = load1()
    code, wall, user, sys_s, rss = timed(cmd, log)
    if code != 0:
        fail(f"{what} exited {code}", log)
    try:
        with open(os.path.join(run_dir, "summary.json")) as f:
            summary = json.load(f)
    except (OSError, ValueError) as e:
        fail(f"{what} left no readable summary.json: {e}", log)
    record = {"wall_s": wall, "user_s": user, "sys_s": sys_s, "cpu_s": user + sys_s, "max_rss_mb": rss, "load1_start": load}
    return record, summary, log


def run_ours(args, workload, budget, config_text, run_dir, pair):
    """One run of our learner; returns its record."""
    cmd = [args.learner, "--env", workload.env, "--algo", "ppo", "--total-steps", str(budget), "--seed", str(args.seed),
           "--run-dir", run_dir, "--quiet"]
    what = f"our run of {workload.name}"
    record, summary, log = run_child(cmd, run_dir, what)
    try:
        with open(os.path.join(run_dir, "config.toml"), "rb") as f:
            used = tomllib.load(f)
    except (OSError, ValueError) as e:
        fail(f"{what} left no readable config.toml: {e}", log)
    if summary["env_steps"] != budget:
        fail(f"{what} did {summary['env_steps']} env steps, not {budget}", log)
    if used != tomllib.loads(config_text):
        fail(f"{what} trained a config other than the one given to SB3", log)
    return record | {
        "pair": pair, "side": "ours", "train_s": summary["wall_s"], "env_steps": summary["env_steps"],
        "final_return_mean": summary["final_return_mean"], "threads": summary.get("learner_threads"),
        "backend": summary.get("learner_backend"), "phases_s": summary.get("time"),
    }


def run_sb3(args, workload, budget, config_path, run_dir, pair):
    """One run of the SB3 script; returns its record."""
    what = f"the SB3 run of {workload.name}"
    record, summary, log = run_child([args.sb3_python, SB3_SCRIPT, config_path, run_dir], run_dir, what)
    if summary["num_timesteps"] != budget:
        fail(f"{what} did {summary['num_timesteps']} env steps, not {budget}", log)
    return record | {
        "pair": pair, "side": "sb3", "train_s": summary["learn_s"], "env_steps": summary["num_timesteps"],
        "final_return_mean": summary["final_return_mean"], "threads": summary["versions"]["torch_threads"],
        "backend": "torch",
    }


def median_of(runs, side, key):
    return statistics.median(r[key] for r in runs if r["side"] == side)


def summarise(workload, budget, runs):
    """The medians of one workload and SB3/ours."""
    row = {"workload": workload.name, "env": workload.env, "what": workload.what, "env_steps": budget}
    for key in ("wall_s", "cpu_s", "train_s"):
        ours, sb3 = median_of(runs, "ours", key), median_of(runs, "sb3", key)
        row[f"ours_{key}"], row[f"sb3_{key}"], row[f"ratio_{key}"] = ours, sb3, sb3 / ours
    return row


def fmt_return(x):
    return "–" if x is None else f"{x:.1f}"


def markdown(report):
    """The report as markdown: the medians, then every run."""
    v = report["versions"]
    lines = [
        f"Peer benchmark: our PPO against Stable-Baselines3 {v['stable_baselines3']} (torch {v['torch']}, "
        f"{v['torch_threads']} threads; gymnasium {v['gymnasium']}, ale-py {v['ale_py']}, mujoco {v['mujoco']}, "
        f"Python {v['python']}); alternating pairs per workload, ours first: {report['pairs']}, seed {report['seed']}, "
        f"medians of whole-process wall time and CPU time (user + sys). Ours: {report['learner']}. "
        f"1-minute load average at the start: {report['load1_start']:.2f}, at the end: {report['load1_end']:.2f}.",
        "",
        "| workload | env steps | ours wall | SB3 wall | SB3 / ours | ours CPU | SB3 CPU | SB3 / ours CPU |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in report["rows"]:
        lines.append(
            f"| {r['what']} | {r['env_steps']:,} | {r['ours_wall_s']:.1f} s | {r['sb3_wall_s']:.1f} s | "
            f"{r['ratio_wall_s']:.2f} | {r['ours_cpu_s']:.1f} s | {r['sb3_cpu_s']:.1f} s | {r['ratio_cpu_s']:.2f} |"
        )
    lines += [
        "",
        "Env steps: the budget rounded up to whole rollouts (n_envs x n_steps), done exactly by every run. "
        "Every run (train: ours summary.json `wall_s`, SB3 the time in `learn()`; the rest of the wall "
        "time is start-up, env construction and the final save):",
        "",
        "| workload | pair | side | wall | CPU | train | threads | max RSS | final return | load at start |",
        "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, runs in report["runs"].items():
        for r in runs:
            lines.append(
                f"| {name} | {r['pair']} | {r['side']} | {r['wall_s']:.1f} s | {r['cpu_s']:.1f} s | {r['train_s']:.1f} s | "
                f"{r['threads']} | {r['max_rss_mb']:.0f} MB | {fmt_return(r['final_return_mean'])} | {r['load1_start']:.2f} |"
            )
    return "\n".join(lines) + "\n"


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--learner", required=True, help="our learner binary")
    p.add_argument("--sb3-python", required=True, help="the Python of the SB3 venv")
    p.add_argument("--pairs", type=int, default=None, help="alternating pairs per workload (default 2; 1 with --quick)")
    p.add_argument("--out", default=".build/peers", help="where the runs, table.md and table.json go")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--quick", action="store_true", help="tiny budgets, to check the whole bench end to end")
    p.add_argument("--only", action="append", choices=[w.name for w in WORKLOADS], help="run only this workload (repeatable)")
    args = p.parse_args(argv)
    if args.pairs is None:
        args.pairs = 1 if args.quick else 2
    if args.pairs < 1:
        p.error("--pairs must be at least 1")
    return args


def main(argv):
    args = parse_args(argv)
    args.learner = os.path.abspath(args.learner)
    args.out = os.path.abspath(args.out)
    args.sb3_python = os.path.abspath(args.sb3_python)
    versions = json.loads(capture([args.sb3_python, SB3_SCRIPT, "--versions"]))
    learner_version = capture([args.learner, "--version"]).strip()
    runs_dir = os.path.join(args.out, "runs")
    shutil.rmtree(runs_dir, ignore_errors=True)
    os.makedirs(runs_dir)
    report = {
        "versions": versions, "learner": learner_version, "pairs": args.pairs, "seed": args.seed,
        "quick": args.quick, "load1_start": load1(), "rows": [], "runs": {}, "configs": {},
    }
    print(f"bench-peers: SB3 {versions['stable_baselines3']}, torch {versions['torch']} ({versions['torch_threads']} threads), "
          f"gymnasium {versions['gymnasium']}, ale-py {versions['ale_py']}; {learner_version}; load {report['load1_start']:.2f}",
          flush=True)
    for workload in WORKLOADS:
        if args.only and workload.name not in args.only:
            continue
        budget, text, config = resolve(args.learner, workload, workload.quick_steps if args.quick else workload.steps, args.seed)
        config_path = os.path.join(runs_dir, f"{workload.name}.toml")
        with open(config_path, "w") as f:
            f.write(text)
        report["configs"][workload.name] = config
        runs = []
        for pair in range(1, args.pairs + 1):
            for side, run in (("ours", run_ours), ("sb3", run_sb3)):
                run_dir = os.path.join(runs_dir, f"{workload.name}-{side}-{pair}")
                arg = text if side == "ours" else config_path
                record = run(args, workload, budget, arg, run_dir, pair)
                runs.append(record)
                print(f"  {workload.name} pair {pair} {side}: {record['wall_s']:.1f} s wall, {record['cpu_s']:.1f} s CPU, "
                      f"{record['env_steps']} env steps (load {record['load1_start']:.2f})", flush=True)
        report["runs"][workload.name] = runs
        report["rows"].append(summarise(workload, budget, runs))
    report["load1_end"] = load1()
    table = markdown(report)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "table.md"), "w") as f:
        f.write(table)
    with open(os.path.join(args.out, "table.json"), "w") as f:
        json.dump(report, f, indent=2)
    print()
    print(table, end="")
    print(f"bench-peers: wrote {os.path.join(args.out, 'table.md')} and table.json")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
