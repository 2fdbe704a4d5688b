#!/usr/bin/env bash
# Checkpoint hashes of a fixed list of short runs: the guard of a restructuring that must not
# change behaviour. Run it on the commit before and after, on the same machine, and diff the
# output: every line must be equal (same seed, same bytes).
#
#   tests/golden/hashes.sh [OUT_FILE]      (default: print to stdout)
#
# Each line: NAME  sha256(model.safetensors)  sha256(optimizer.safetensors). state.json is left
# out because it carries the wall-clock time. Needs the release build with the MuJoCo and gym
# features (`make build`) and the venv of `make setup` for gym:CartPole-v1.
set -euo pipefail

root=$(cd "$(dirname "$0")/../.." && pwd)
learner=$root/target/release/learner
[ -x "$learner" ] || { echo "hashes.sh: $learner is missing (make build)" >&2; exit 1; }
scratch=$(mktemp -d "${TMPDIR:-/tmp}/soap-golden.XXXXXX")
trap 'rm -rf "$scratch"' EXIT
export RAYON_NUM_THREADS=1
out=${1:-/dev/stdout}

# name | learner arguments (the run dir is added)
runs=(
  "corridor-soap|--env corridor-l10 --algo soap --seed 1 --total-steps 8192"
  "corridor-ppoem|--env corridor-l10 --algo ppoem --seed 1 --total-steps 8192"
  "corridor-ppo|--env corridor-l10 --algo ppo --seed 1 --total-steps 8192"
  "corridor-ppoc|--env corridor-l10 --algo ppoc --seed 1 --total-steps 8192"
  "corridor-dac|--env corridor-l10 --algo dac --seed 1 --total-steps 8192"
  "corridor-ppo-lstm|--env corridor-l10 --algo ppo-lstm --seed 1 --total-steps 8192"
  "cartpole-ppo|--env CartPole-v1 --algo ppo --seed 2 --total-steps 8192"
  "cartpole-soap|--env CartPole-v1 --algo soap --seed 2 --total-steps 8192"
  "cartpole-soap-candle|--env CartPole-v1 --algo soap --seed 2 --total-steps 4096 --backend candle"
  "halfcheetah-soap|--env HalfCheetah-v5 --algo soap --seed 3 --total-steps 4096"
  "gym-cartpole-ppo|--env gym:CartPole-v1 --algo ppo --seed 4 --total-steps 4096"
  "corridor-soap-sync-2-actors|--env corridor-l10 --algo soap --seed 5 --total-steps 8192 --set ppo.n_envs=2 --sync --listen 127.0.0.1:0 --local-actors 2"
)

for entry in "${runs[@]}"; do
    name=${entry%%|*}
    # shellcheck disable=SC2206 # the arguments are a word list on purpose
    args=(${entry#*|})
    dir=$scratch/$name
    if ! "$learner" "${args[@]}" --run-dir "$dir" --quiet >"$scratch/$name.log" 2>&1; then
        echo "hashes.sh: $name failed:" >&2
        tail -20 "$scratch/$name.log" >&2
        exit 1
    fi
    model=$(sha256sum "$dir/checkpoint/model.safetensors" | cut -d' ' -f1)
    optim=$(sha256sum "$dir/checkpoint/optimizer.safetensors" | cut -d' ' -f1)
    printf '%-28s %s %s\n' "$name" "$model" "$optim"
done >"$out"
