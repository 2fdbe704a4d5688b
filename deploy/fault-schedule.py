#!/usr/bin/env python3
"""Seeded random fault schedule against the docker-compose cluster.

`make fault-schedule` (about 10 minutes) and `make fault-schedule-short` (about 2 minutes; `make
test` runs it when a Docker daemon is reachable). Python 3 standard library only; it drives
docker and compose through subprocess and must run as root (it mounts a tmpfs).

What it does
  0. builds the image (deploy/build-image.sh: docker import, no registry);
  1. a reference run without faults, for the final return to compare with: either the same
     compose cluster with the same settings and seed (`--reference cluster`, the long version),
     or the host's target/release/learner in-process with the same env, algo, seed, n_envs and
     steps (`--reference inprocess`, the short version: a second cluster run would double its
     time, the in-process run takes ~15 s; it trains in sync mode, the cluster in async mode,
     which is why the return is compared with a tolerance, not for equality);
  2. mounts a small tmpfs on the host (owned by uid 10001, the image's user) and starts the
     cluster (learner + 2 actors, CartPole-v1, ppo, async, 1 env per actor, a random token)
     under its own compose project with deploy/docker-compose.faults.yml, which puts the
     learner's /var/lib/soaprl on that tmpfs: the host can fill the learner's disk and read its
     run dir, and a host mount outlives container restarts;
  3. draws the schedule from random.Random(seed) and prints it: N faults, each at an env-step
     mark (a fraction of the run, so the schedule fits the run whatever the machine's speed;
     a fault whose mark has passed fires as soon as the previous one is healed and checked;
     one not fired by 85% of the run is a FAIL asking for more --steps),
     with a kind, a target and a hold time. The kinds (every kind once before any repeats):
       kill-actor    kill -9 of an actor: either of the actor process by its host pid (a crash:
                     the restart policy `on-failure` restarts the container) or `docker kill -s
                     KILL` of the container (Docker treats a container it was told to kill as
                     ended by hand and does not restart it, so it is `docker start`ed, as
                     deploy/cluster-test.sh does);
       kill-learner  the same two ways for the learner; it resumes from its checkpoint;
       partition     `docker network disconnect` of an actor, held, then reconnected;
       disk-full     a filler file on the learner's tmpfs leaves 0 bytes free, held, then
                     removed: the learner may survive or crash and be restarted (it resumes);
       pause-actor   the hung env: `docker pause` of an actor (its env steps and heartbeats
                     freeze), held, then `docker unpause`. The containers have no Python, so a
                     gym env whose step() hangs cannot run there; that case itself is covered by
                     the Rust tests (tests/ gym_bridge hung-env tests); here the learner must
                     mark the frozen actor lost, train on, and take it back once it thaws.
  4. after each fault is healed, and at the end, checks the invariants (PASS/FAIL, with times);
  5. always tears down (compose down -v, unpause, filler removed, tmpfs unmounted), prints the
     total wall time and one summary line; exits 1 on any FAIL.

Invariants
  - heal: learner Status reachable, healthy, not finished, both actors connected over gRPC,
    env steps advancing (past where they stood, and past the checkpoint after a learner
    restart, whose updates must not go back before it); a partitioned or paused actor is first
    seen lost, and the victim of any actor fault registers again (new id) and sends chunks;
  - checkpoints: every checkpoint on disk (checkpoint/, and checkpoint.old/ when present;
    checkpoint.tmp/ only when checkpoint/ is missing, as the learner's loader does) is copied
    (through a directory fd: one consistent directory even while the learner renames) into a
    scratch run dir as its `checkpoint/` alone, so no fallback can hide it, and loaded with the
    host's `target/release/learner eval --run-dir DIR --episodes 1` (it reads state.json and
    validates the config, every parameter (finite) and the Adam moments, builds the network and
    plays an episode);
  - progress.csv: the header, every row parseable, updates 1, 2, ... consecutive (no row lost
    or duplicated), env steps strictly increasing; the checkpoint's (updates, env steps) equal
    that update's row; rows up to a checkpoint seen at an earlier check never change (a
    resume trims only rows past its checkpoint); a torn last line (a row being written) is
    ignored while the learner runs and is a FAIL at the end;
  - learner RSS: VmRSS of the learner process (the child of the container's docker-init, by its
    host pid) sampled every second stays below --rss-mib; the maximum is printed. The bound:
    fault-free cluster runs here peak at ~42-44 MiB, faulted ones at ~50 MiB (the model, Adam
    moments, rollout buffers and the gRPC streams of 2 actors); 256 MiB leaves room for the
    allocator and queued chunks after reconnects (~5x the peak), and a learner that leaks a
    chunk queue, a registration or a weights copy per fault or reconnect goes past it over the
    long schedule;
  - end: the learner exited 0, summary.json has env_steps >= total_steps (= --steps) and
    updates = the rows of progress.csv, both actors exited 0 (training over), and
    final_return_mean >= --tolerance x the reference's. Tolerance 0.5: CartPole-v1 ppo reaches
    the maximum return 500 by ~100k steps and a healthy run, faulted or not, ends at or near 500
    (the mean of the last 100 episodes); a learner training on broken data or weights (NaN,
    random weights reloaded late, actors stuck on stale weights) ends far below 250, while the
    spread of healthy async runs (a few % below 500 at worst here) stays well above it.

Settings (flags; each also from an environment variable):
  --preset long|short     (FAULT_PRESET, long) defaults for the four below
  --seed N                (FAULT_SEED, 1) the schedule's seed (training seed: SOAP_SEED 1)
  --seconds S             (FAULT_SECONDS; long 1800, short 600) hard deadline of the whole test:
                          about 5x the wall time measured here (364 s and 88-121 s), since
                          machines of this kind differ by up to 4x
  --steps N               (FAULT_STEPS; long 2400000, short 800000) env steps of each run
  --faults N              (FAULT_COUNT; long 12, short 3) faults in the schedule
  --reference cluster|inprocess  (FAULT_REFERENCE; long cluster, short inprocess)
  --kinds a,b             (FAULT_KINDS, all five) the kinds to draw from
  --tolerance X           (FAULT_TOLERANCE, 0.5) final return >= X x reference
  --rss-mib M             (FAULT_RSS_MIB, 256) bound of the learner's RSS
  --project P             (FAULT_PROJECT, soaprl-faults) compose project name
  --keep                  (SOAPRL_KEEP=1) leave the cluster and the tmpfs up at the end
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import random
import re
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LEARNER_BIN = ROOT / "target" / "release" / "learner"
COMPOSE_FILES = [ROOT / "deploy" / "docker-compose.yml", ROOT / "deploy" / "docker-compose.faults.yml"]
HEADER = ["env_steps", "updates", "episodes", "ep_return_mean", "ep_len_mean", "sps", "policy_loss",
          "value_loss", "entropy", "approx_kl", "clipfrac", "explained_variance"]
KINDS = ("kill-actor", "kill-learner", "partition", "disk-full", "pause-actor")
PRESETS = {
    "long": {"seconds": 1800, "steps": 2_400_000, "faults": 12, "reference": "cluster"},
    "short": {"seconds": 600, "steps": 800_000, "faults": 3, "reference": "inprocess"},
}
TRAIN_SEED = 1
ACTOR_TIMEOUT = 3  # the learner's --actor-timeout: a silent actor is lost after this
CHECKPOINT_EVERY = 50
TMPFS_SIZE = "64m"
ADVANCE = 3000  # env steps past the heal point that count as "training goes on"
HEAL_TIMEOUT = 75.0
MARKS = (0.05, 0.70)  # fault marks, as fractions of the run's env steps
LAST_FIRE = 0.85  # a fault not fired by this fraction of the run is a FAIL (raise --steps)
TEARDOWN_RESERVE = 25.0  # seconds of the deadline kept for the end checks' teardown


class DeadlineExceeded(Exception):
    pass


class Clock:
    """Elapsed time, the hard deadline, and the PASS/FAIL record."""

    def __init__(self, seconds: float):
        self.t0 = time.monotonic()
        self.deadline = self.t0 + seconds
        self.passed = 0
        self.failed: list[str] = []

    def elapsed(self) -> float:
        return time.monotonic() - self.t0

    def left(self) -> float:
        return self.deadline - time.monotonic()

    def check_deadline(self):
        if self.left() <= 0:
            raise DeadlineExceeded()

    def log(self, msg: str):
        print(f"[{self.elapsed():6.1f}s] {msg}", flush=True)

    def result(self, ok: bool, what: str, since: float, detail: str = ""):
        tag = "PASS" if ok else "FAIL"
        print(f"{tag}  {what}{': ' + detail if detail else ''} ({time.monotonic() - since:.1f} s)", flush=True)
        if ok:
            self.passed += 1
        else:
            self.failed.append(what)
        return ok


def run(cmd, timeout=60.0, env=None, check=False, input_=None) -> subprocess.CompletedProcess:
    try:
        p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, env=env,
                           input=input_)
    except subprocess.TimeoutExpired as e:
        p = subprocess.CompletedProcess(e.cmd, 124, e.stdout or "", (e.stderr or "") + "\n(timed out)")
    if check and p.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed ({p.returncode}): {p.stderr.strip()[-800:]}")
    return p


def until(clock: Clock, timeout: float, probe, period=1.0):
    """Calls probe() until it returns something truthy (returned) or timeout (None)."""
    end = min(time.monotonic() + timeout, clock.deadline)
    while True:
        v = probe()
        if v:
            return v
        if time.monotonic() >= end:
            clock.check_deadline()
            return None
        time.sleep(period)


# --- the learner's disk ----------------------------------------------------------------------
class Disk:
    """A tmpfs on the host, bind-mounted as the learner's /var/lib/soaprl."""

    def __init__(self, project: str):
        self.path = Path(tempfile.gettempdir()) / f"{project}-learner-disk"
        self.filler = self.path / "filler"
        self.mounted = False

    def is_mounted(self) -> bool:
        return os.path.ismount(self.path)

    def mount(self):
        if self.is_mounted():  # left over from an aborted run
            run(["umount", "-l", self.path])
        self.path.mkdir(exist_ok=True)
        run(["mount", "-t", "tmpfs", "-o", f"size={TMPFS_SIZE},mode=0755", "tmpfs", self.path], check=True)
        self.mounted = True
        self.wipe()

    def wipe(self):
        for p in self.path.iterdir():
            shutil.rmtree(p) if p.is_dir() else p.unlink()
        (self.path / "run").mkdir()
        for p in (self.path, self.path / "run"):
            os.chown(p, 10001, 10001)

    @property
    def run_dir(self) -> Path:
        return self.path / "run"

    def free_bytes(self) -> int:
        st = os.statvfs(self.path)
        return st.f_bavail * st.f_frsize

    def fill(self) -> int:
        """Leaves 0 bytes free: fallocate what is free, then write until ENOSPC."""
        fd = os.open(self.filler, os.O_CREAT | os.O_WRONLY | os.O_APPEND, 0o600)
        try:
            try:
                os.posix_fallocate(fd, 0, max(self.free_bytes(), 1))
            except OSError:
                pass
            block = b"\0" * 4096
            while True:
                try:
                    os.write(fd, block)
                except OSError:
                    break
        finally:
            os.close(fd)
        return self.free_bytes()

    def free(self):
        self.filler.unlink(missing_ok=True)

    def unmount(self):
        if self.is_mounted():
            self.free()
            if run(["umount", self.path]).returncode != 0:
                run(["umount", "-l", self.path])
        try:
            self.path.rmdir()
        except OSError:
            pass


# --- the cluster -----------------------------------------------------------------------------
class Cluster:
    def __init__(self, project: str, disk: Disk, steps: int):
        self.project = project
        self.disk = disk
        self.steps = steps
        if run(["docker", "compose", "version"]).returncode == 0:
            self.dc = ["docker", "compose"]
        else:
            self.dc = ["docker-compose"]
        self.dc += ["-p", project] + sum((["-f", str(f)] for f in COMPOSE_FILES), [])
        self.env = dict(os.environ)
        self.env.update({
            "SOAP_ENV": "CartPole-v1", "SOAP_ALGO": "ppo", "SOAP_SEED": str(TRAIN_SEED), "SOAP_MODE": "async",
            "SOAP_N_ENVS": "2", "SOAP_ACTOR_ENVS": "1", "SOAP_TRANSPORT": "auto",
            "SOAP_TOTAL_STEPS": str(steps), "SOAP_TOKEN": secrets.token_hex(16),
            "SOAP_LEARNER_ARGS": f"--actor-timeout {ACTOR_TIMEOUT} --checkpoint-every {CHECKPOINT_EVERY}",
            "SOAPRL_FAULT_RUN_DIR": str(disk.path),
        })
        self._init_pid: dict[str, int] = {}
        self._ids: dict[str, list[str]] = {}

    def compose(self, *args, timeout=120.0, check=False):
        if args and args[0] in ("up", "down"):
            self._ids = {}
        return run(self.dc + list(args), timeout=timeout, env=self.env, check=check)

    def up(self):
        self.compose("up", "-d", timeout=180, check=True)

    def down(self):
        # Paused containers are thawed first: stopping a frozen process would wait for nothing.
        paused = run(["docker", "ps", "-q", "--filter", f"label=com.docker.compose.project={self.project}",
                      "--filter", "status=paused"]).stdout.split()
        for c in paused:
            run(["docker", "unpause", c])
        self.compose("down", "-v", "--remove-orphans", "-t", "5", timeout=180)

    def ids(self, service: str) -> list[str]:
        """Container ids of a service, by name; cached while the cluster is up (a restart keeps
        the id, and compose ps costs a Python start of docker-compose)."""
        if service in self._ids:
            return self._ids[service]
        out = self.compose("ps", "-q", service, timeout=30).stdout.split()
        named = []
        for cid in out:
            name = run(["docker", "inspect", "-f", "{{.Name}}", cid]).stdout.strip().lstrip("/")
            named.append((name, cid))
        ids = [cid for _, cid in sorted(named)]
        if ids:
            self._ids[service] = ids
        return ids

    def learner(self) -> str:
        ids = self.ids("learner")
        return ids[0] if ids else ""

    def name(self, cid: str) -> str:
        return run(["docker", "inspect", "-f", "{{.Name}}", cid]).stdout.strip().lstrip("/")

    def state(self, cid: str) -> dict:
        fmt = ('{"status": "{{.State.Status}}", "exit": {{.State.ExitCode}}, "restarts": {{.RestartCount}}, '
               '"pid": {{.State.Pid}}, "finished_at": "{{.State.FinishedAt}}", '
               '"health": "{{if .State.Health}}{{.State.Health.Status}}{{end}}"}')
        p = run(["docker", "inspect", "-f", fmt, cid], timeout=20)
        try:
            return json.loads(p.stdout)
        except ValueError:
            return {"status": "missing", "exit": -1, "restarts": -1, "pid": 0, "finished_at": "", "health": ""}

    def binary_pid(self, cid: str) -> int:
        """Host pid of the learner/actor process: the child of the container's docker-init."""
        init = self._init_pid.get(cid, 0)
        if not init or not _comm(init).startswith("docker-init"):
            init = self.state(cid)["pid"]
            self._init_pid[cid] = init
        if not init:
            return 0
        try:
            children = Path(f"/proc/{init}/task/{init}/children").read_text().split()
        except OSError:
            return 0
        for c in children:
            if _comm(int(c)) in ("learner", "actor"):
                return int(c)
        return 0

    def status(self) -> dict | None:
        lid = self.learner()
        if not lid:
            return None
        p = run(["docker", "exec", lid, "/usr/local/bin/learner", "status", "--connect", "http://127.0.0.1:50051",
                 "--json"], timeout=15)
        if p.returncode != 0:
            return None
        try:
            return json.loads(p.stdout)
        except ValueError:
            return None

    def logs(self, cid: str, tail: int | None = None) -> str:
        args = ["docker", "logs"] + (["--tail", str(tail)] if tail else []) + [cid]
        p = run(args, timeout=30)
        return p.stdout + p.stderr


def _comm(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return ""


def grpc_connected(s: dict) -> int:
    return sum(1 for r in s.get("actors", []) if r.get("connected") and r.get("transport") == "grpc")


def actor_row(s: dict, host: str) -> dict:
    rows = [r for r in s.get("actors", []) if r.get("host") == host]
    return rows[-1] if rows else {}


class RssSampler(threading.Thread):
    """VmRSS of the learner process, every second; keeps the maximum per learner pid."""

    def __init__(self, cluster: Cluster, period=1.0):
        super().__init__(daemon=True)
        self.cluster, self.period = cluster, period
        self.halt = threading.Event()
        self.max_kib = 0
        self.by_pid: dict[int, int] = {}
        self.samples = 0
        self.lock = threading.Lock()
        self.learner_id = ""

    def run(self):
        while not self.halt.wait(self.period):
            try:
                if not self.learner_id:
                    self.learner_id = self.cluster.learner()
                pid = self.cluster.binary_pid(self.learner_id) if self.learner_id else 0
                if not pid:
                    continue
                m = re.search(r"VmRSS:\s+(\d+) kB", Path(f"/proc/{pid}/status").read_text())
                if not m:
                    continue
                kib = int(m.group(1))
                if kib == 0:  # a process being torn down
                    continue
                with self.lock:
                    self.samples += 1
                    self.max_kib = max(self.max_kib, kib)
                    self.by_pid[pid] = max(self.by_pid.get(pid, 0), kib)
            except Exception:  # a process gone between reads: the next sample finds the new one
                continue

    def summary(self) -> str:
        with self.lock:
            per = ", ".join(f"{v / 1024:.0f}" for v in self.by_pid.values())
            return f"max {self.max_kib / 1024:.1f} MiB over {self.samples} samples, {len(self.by_pid)} learner process(es) [{per}] MiB"


# --- the run dir's invariants ----------------------------------------------------------------
def snapshot_dir(src: Path, dst: Path) -> bool:
    """Copies the files of directory src into dst through a directory fd, so a rename of src
    mid-copy (checkpoint -> checkpoint.old) still yields one directory's files; a file removed
    under us (the next save deletes checkpoint.old) restarts the copy."""
    for _ in range(20):
        try:
            fd = os.open(src, os.O_RDONLY | os.O_DIRECTORY)
        except FileNotFoundError:
            return False
        try:
            if dst.exists():
                shutil.rmtree(dst)
            dst.mkdir(parents=True)
            for name in os.listdir(fd):
                with open(name, "rb", opener=lambda p, f: os.open(p, f, dir_fd=fd)) as fh:
                    (dst / name).write_bytes(fh.read())
            return True
        except FileNotFoundError:
            time.sleep(0.05)
        finally:
            os.close(fd)
    return False


class RunDirChecks:
    def __init__(self, clock: Clock, disk: Disk, scratch: Path):
        self.clock, self.disk, self.scratch = clock, disk, scratch
        self.stable: dict[int, str] = {}  # update -> its row, for rows at or before a checkpoint
        self.n = 0

    def checkpoints(self, label: str) -> dict | None:
        """Loads every checkpoint on disk; returns checkpoint/'s state (or None)."""
        t = time.monotonic()
        rd = self.disk.run_dir
        names = [n for n in ("checkpoint", "checkpoint.old") if (rd / n).is_dir()]
        if not (rd / "checkpoint").is_dir() and (rd / "checkpoint.tmp").is_dir():
            names.insert(0, "checkpoint.tmp")
        if not names:
            self.clock.result(False, f"{label}: a checkpoint on disk", t, f"none in {sorted(os.listdir(rd))}")
            return None
        current = None
        for name in names:
            t = time.monotonic()
            self.n += 1
            scratch_run = self.scratch / f"ckpt-{self.n}"
            if not snapshot_dir(rd / name, scratch_run / "checkpoint"):
                if name == "checkpoint.old":  # removed by a save between listing and copy: fine
                    continue
                self.clock.result(False, f"{label}: copy {name}/", t, "it kept changing or vanished")
                continue
            try:
                state = json.loads((scratch_run / "checkpoint" / "state.json").read_text())
                what = f"update {state['updates']}, env steps {state['env_steps']}"
            except (OSError, ValueError, KeyError) as e:
                state, what = None, f"state.json unreadable: {e}"
            p = run([LEARNER_BIN, "eval", "--run-dir", scratch_run, "--episodes", "1"], timeout=120)
            m = re.search(r"return (-?[\d.]+)", p.stdout)
            ok = p.returncode == 0 and m is not None and state is not None
            detail = f"{what}; eval return {m.group(1)}" if ok else f"{what}; eval rc {p.returncode}: {(p.stderr or p.stdout).strip()[-400:]}"
            self.clock.result(ok, f"{label}: {name}/ loads (learner eval --episodes 1)", t, detail)
            shutil.rmtree(scratch_run, ignore_errors=True)
            if name != "checkpoint.old" and ok:
                current = state
        return current

    def progress(self, label: str, ckpt: dict | None, final: bool) -> list[dict]:
        t = time.monotonic()
        path = self.disk.run_dir / "progress.csv"
        problems: list[str] = []
        try:
            data = path.read_bytes()
        except OSError as e:
            self.clock.result(False, f"{label}: progress.csv", t, str(e))
            return []
        whole = data.rfind(b"\n") + 1
        torn = data[whole:]
        if torn and final:
            problems.append(f"torn last line {torn[:60]!r}")
        text = data[:whole].decode("utf-8", "replace")
        lines = text.splitlines()
        if not lines or lines[0].split(",") != HEADER:
            problems.append(f"header {lines[0] if lines else '(empty file)'!r}")
        rows: list[dict] = []
        for i, line in enumerate(lines[1:], start=2):
            fields = next(csv.reader([line]))
            try:
                if len(fields) != len(HEADER):
                    raise ValueError(f"{len(fields)} fields")
                vals = dict(zip(HEADER, map(float, fields)))
                vals["env_steps"], vals["updates"] = int(fields[0]), int(fields[1])
                vals["_line"] = line
                rows.append(vals)
            except ValueError as e:
                problems.append(f"line {i} unparseable ({e}): {line[:80]!r}")
                break
        for i, r in enumerate(rows):
            if r["updates"] != i + 1:
                problems.append(f"row {i + 1} has updates {r['updates']} (lost or duplicated rows around it)")
                break
        for a, b in zip(rows, rows[1:]):
            if not a["env_steps"] < b["env_steps"]:
                problems.append(f"env steps not increasing: update {a['updates']} {a['env_steps']} -> "
                                f"update {b['updates']} {b['env_steps']}")
                break
        by_update = {r["updates"]: r for r in rows}
        changed = [u for u, line in self.stable.items() if by_update.get(u, {}).get("_line") != line]
        if changed:
            problems.append(f"{len(changed)} rows at or before an earlier checkpoint changed or vanished "
                            f"(first: update {min(changed)})")
        if ckpt is not None:
            u, e = ckpt["updates"], ckpt["env_steps"]
            row = by_update.get(u)
            if row is None:
                problems.append(f"no row for the checkpoint's update {u}")
            elif row["env_steps"] != e:
                problems.append(f"checkpoint at update {u} has env steps {e}, its row {row['env_steps']}")
            if not problems:
                for r in rows:
                    if r["updates"] <= u:
                        self.stable.setdefault(r["updates"], r["_line"])
        last = rows[-1] if rows else {"updates": 0, "env_steps": 0}
        self.clock.result(not problems, f"{label}: progress.csv rows", t,
                          "; ".join(problems) if problems else
                          f"{len(rows)} rows, updates 1..{last['updates']} consecutive, env steps strictly "
                          f"increasing to {last['env_steps']}, {len(self.stable)} checkpointed rows unchanged"
                          + (", torn last line ignored (being written)" if torn and not final else ""))
        return rows


# --- the schedule ----------------------------------------------------------------------------
def draw_schedule(seed: int, n: int, kinds: list[str], steps: int) -> list[dict]:
    rng = random.Random(seed)
    order: list[str] = []
    while len(order) < n:
        batch = list(kinds)
        rng.shuffle(batch)
        order += batch
    order = order[:n]
    # One mark in each of n equal slots of 5%..70% of the run: a fault's hold and heal use up
    # env steps (actors keep stepping), so each gets room before the next; the last 30% lets a
    # healed cluster finish with every actor there to hear that training is over.
    lo, hi = MARKS
    marks = [lo + (hi - lo) * (i + rng.random()) / n for i in range(n)]
    faults = []
    for i, (kind, frac) in enumerate(zip(order, marks), start=1):
        f = {"n": i, "kind": kind, "at_steps": int(frac * steps) // 1000 * 1000}
        if kind in ("kill-actor", "partition", "pause-actor"):
            f["target"] = rng.randrange(2)
        if kind in ("kill-actor", "kill-learner"):
            f["how"] = rng.choice(["kill -9 pid", "docker kill"])
        if kind in ("partition", "pause-actor"):
            f["hold"] = round(rng.uniform(ACTOR_TIMEOUT + 3, ACTOR_TIMEOUT + 4.5), 1)
        if kind == "disk-full":
            f["hold"] = round(rng.uniform(3, 8), 1)
        faults.append(f)
    return faults


def describe(f: dict) -> str:
    target = f"actor #{f['target'] + 1}" if "target" in f else "learner"
    bits = [f"{f['kind']:<12}", f"{target:<9}"]
    if "how" in f:
        bits.append(f"by {f['how']}")
    if "hold" in f:
        bits.append(f"held {f['hold']} s")
    return " ".join(bits)


class Runner:
    def __init__(self, args, clock: Clock):
        self.args, self.clock = args, clock
        self.disk = Disk(args.project)
        self.cluster = Cluster(args.project, self.disk, args.steps)
        self.scratch = Path(tempfile.mkdtemp(prefix=f"{args.project}-scratch-"))
        self.checks = RunDirChecks(clock, self.disk, self.scratch)
        self.rss: RssSampler | None = None
        self.done: list[dict] = []
        self.aborted = False

    # -- helpers --
    def wait_status(self, timeout: float, pred, period=1.0):
        def probe():
            s = self.cluster.status()
            return s if s is not None and pred(s) else None
        return until(self.clock, timeout, probe, period)

    def checkpoint_state(self) -> dict | None:
        try:
            return json.loads((self.disk.run_dir / "checkpoint" / "state.json").read_text())
        except (OSError, ValueError):
            return None

    def actors_brief(self) -> str:
        out = []
        for cid in self.cluster.ids("actor"):
            st = self.cluster.state(cid)
            out.append(f"{cid[:12]}={st['status']}:{st['exit']} (restarts {st['restarts']})")
        return ", ".join(out)

    def up_and_training(self, label: str) -> bool:
        t = time.monotonic()
        self.cluster.compose("down", "-v", "--remove-orphans", "-t", "2", timeout=120)
        self.disk.wipe()
        self.cluster.up()
        s = self.wait_status(90, lambda s: s["env_steps"] > 0 and grpc_connected(s) >= 2
                             and all(r["chunks"] > 2 for r in s["actors"] if r["connected"]))
        actors = self.cluster.ids("actor")
        ok = s is not None and len(actors) == 2
        self.clock.result(ok, f"{label}: cluster up, 2 actors training over gRPC", t,
                          f"env steps {s['env_steps']}, actors {[a[:12] for a in actors]}" if ok else
                          f"status {s}, actors {self.actors_brief()}")
        return ok

    def wait_finished(self, label: str, timeout: float) -> tuple[bool, dict | None]:
        t = time.monotonic()
        lid = self.cluster.learner()
        st = until(self.clock, timeout, lambda: (lambda x: x if x["status"] == "exited" else None)(
            self.cluster.state(lid)), period=2.0)
        ok = st is not None and st["exit"] == 0
        self.clock.result(ok, f"{label}: the run finishes, learner exits 0", t,
                          f"learner {st['status']} {st['exit']}" if st else "still running at the timeout")
        summary = None
        try:
            summary = json.loads((self.disk.run_dir / "summary.json").read_text())
        except (OSError, ValueError):
            pass
        return ok, summary

    # -- the reference --
    def reference(self) -> float | None:
        t = time.monotonic()
        steps = self.args.steps
        if self.args.reference == "inprocess":
            self.clock.log(f"... reference: target/release/learner in-process, CartPole-v1 ppo seed {TRAIN_SEED}, "
                           f"n_envs 2, {steps} steps (no faults)")
            rd = self.scratch / "reference"
            p = run([LEARNER_BIN, "--env", "CartPole-v1", "--algo", "ppo", "--seed", TRAIN_SEED, "--set",
                     "ppo.n_envs=2", "--total-steps", steps, "--run-dir", rd, "--quiet", "--checkpoint-every",
                     CHECKPOINT_EVERY], timeout=max(10.0, self.clock.left() - 60))
            try:
                s = json.loads((rd / "summary.json").read_text())
            except (OSError, ValueError):
                self.clock.result(False, "reference run (in-process)", t, f"rc {p.returncode}: {p.stderr[-400:]}")
                return None
            self.clock.result(p.returncode == 0, "reference run (in-process)", t,
                              f"final_return_mean {s['final_return_mean']:.2f}, {s['env_steps']} env steps, "
                              f"{s['sps']:.0f} steps/s")
            shutil.rmtree(rd, ignore_errors=True)
            return s["final_return_mean"] if p.returncode == 0 else None
        self.clock.log(f"... reference: the same cluster without faults, {steps} steps")
        if not self.up_and_training("reference"):
            return None
        sampler = RssSampler(self.cluster)
        sampler.start()
        ok, s = self.wait_finished("reference", max(30.0, self.clock.left() - 200))
        sampler.halt.set()
        self.clock.log(f"reference learner RSS: {sampler.summary()}")
        self.cluster.compose("down", "-v", "--remove-orphans", "-t", "2", timeout=120)
        if not ok or not s:
            return None
        self.clock.result(True, "reference run (cluster, no faults)", t,
                          f"final_return_mean {s['final_return_mean']:.2f}, {s['env_steps']} env steps, "
                          f"{s['sps']:.0f} steps/s, wall {s['wall_s']:.1f} s")
        return s["final_return_mean"]

    # -- the faults --
    def fire(self, f: dict):
        c, clock = self.cluster, self.clock
        # Wait for the fault's mark (the learner may be restarting from an earlier fault).
        t = time.monotonic()
        s = self.wait_status(max(5.0, clock.left() - TEARDOWN_RESERVE),
                             lambda s: s["env_steps"] >= f["at_steps"] or s["finished"], period=0.5)
        if s is None:
            clock.result(False, f"fault #{f['n']} {f['kind']}: the learner reaches its mark", t,
                         f"no Status at or past env step {f['at_steps']} before the deadline")
            self.aborted = True
            return
        if s["finished"] or s["env_steps"] >= LAST_FIRE * self.args.steps:
            clock.result(False, f"fault #{f['n']} {f['kind']}: fired before {LAST_FIRE:.0%} of the run", t,
                         f"env steps {s['env_steps']} of {self.args.steps}, finished {s['finished']}: the "
                         "faults before it used up the run; raise --steps")
            self.aborted = True
            return
        actors = c.ids("actor")
        victim = actors[f["target"]] if "target" in f else c.learner()
        host = victim[:12]
        old_id = actor_row(s, host).get("id")
        f["fired_s"], f["fired_steps"] = round(clock.elapsed(), 1), s["env_steps"]
        clock.log(f"--- fault #{f['n']}: {describe(f)} ({c.name(victim)}) at env steps {s['env_steps']}")
        t = time.monotonic()
        base_steps = s["env_steps"]
        min_updates = 0
        lost_ok = True
        before = c.state(victim)
        if f["kind"] in ("kill-actor", "kill-learner"):
            if f["how"] == "kill -9 pid":
                pid = c.binary_pid(victim)
                if not pid:
                    clock.result(False, f"fault #{f['n']}: the host pid of {host}'s process", t)
                    self.aborted = True
                    return
                os.kill(pid, signal.SIGKILL)
                clock.log(f"kill -9 {pid} ({_comm(pid) or 'gone'}): the restart policy restarts the container")
            else:
                run(["docker", "kill", "-s", "KILL", victim], check=True)
                until(clock, 20, lambda: c.state(victim)["status"] == "exited", period=0.2)
                clock.log(f"docker kill -s KILL: {c.state(victim)['status']}; docker start (a container killed "
                          "by docker is not restarted by its policy)")
                run(["docker", "start", victim], check=True)
            if f["kind"] == "kill-learner":
                ck = self.checkpoint_state()
                min_updates = ck["updates"] if ck else 0
                base_steps = max(base_steps if ck is None else ck["env_steps"], 0)
                clock.log(f"checkpoint on disk after the kill: update {min_updates}")
        elif f["kind"] in ("partition", "pause-actor"):
            if f["kind"] == "partition":
                net = run(["docker", "inspect", "-f", "{{range $k, $v := .NetworkSettings.Networks}}{{$k}}{{end}}",
                           victim]).stdout.strip()
                run(["docker", "network", "disconnect", net, victim], check=True)
                heal = ["docker", "network", "connect", net, victim]
            else:
                run(["docker", "pause", victim], check=True)
                heal = ["docker", "unpause", victim]
            end = time.monotonic() + f["hold"]
            lost = self.wait_status(f["hold"], lambda s: actor_row(s, host).get("connected") is False)
            lost_ok = clock.result(lost is not None, f"fault #{f['n']}: {host} seen lost by the learner", t,
                                   f"lost_actors {lost['lost_actors']}, env steps {lost['env_steps']}"
                                   if lost else f"still connected after {f['hold']} s")
            time.sleep(max(0.0, end - time.monotonic()))
            s2 = c.status()
            base_steps = max(base_steps, s2["env_steps"] if s2 else 0)
            run(heal, check=True)
            clock.log(f"healed: {' '.join(heal[:3])}")
        elif f["kind"] == "disk-full":
            free = self.disk.fill()
            clock.log(f"disk filled: {free} bytes free on the learner's tmpfs; holding {f['hold']} s")
            time.sleep(f["hold"])
            mid = c.state(victim)
            self.disk.free()
            ck = self.checkpoint_state()
            min_updates = ck["updates"] if ck else 0
            clock.log(f"filler removed ({self.disk.free_bytes() >> 20} MiB free); learner was {mid['status']} "
                      f"(restarts {before['restarts']} -> {mid['restarts']}); checkpoint at update {min_updates}")
        # Healed: the learner trains with both actors again.
        t_heal = time.monotonic()

        def healthy(s):
            if s["finished"]:
                return True
            if grpc_connected(s) < 2 or s["env_steps"] < base_steps + ADVANCE or s["updates"] < min_updates:
                return False
            if "target" in f:
                r = actor_row(s, host)
                if not (r.get("connected") and r.get("id") != old_id and r.get("chunks", 0) > 2):
                    return False
            return c.state(c.learner())["health"] == "healthy"

        s = self.wait_status(HEAL_TIMEOUT, healthy)
        after = c.state(victim)
        f["healed_s"] = round(time.monotonic() - t_heal, 1)
        if s is not None:
            how = ""
            if f["kind"] in ("kill-learner", "disk-full"):
                how = (f"learner survived, " if after["restarts"] == before["restarts"] and f["kind"] == "disk-full"
                       else f"learner {'started again' if f.get('how') == 'docker kill' else 'restarted by its policy'} "
                       f"(restart count {before['restarts']} -> {after['restarts']}), "
                       f"resumed at or after update {min_updates}, ")
            if "target" in f:
                how += f"{host} back as id {actor_row(s, host).get('id')} (was {old_id}), "
            f["result"] = "PASS" if lost_ok else "FAIL"
            clock.result(True, f"fault #{f['n']} {f['kind']}: healed, training goes on", t_heal,
                         f"{how}env steps {s['env_steps']} (from {base_steps}), updates {s['updates']}, "
                         f"{grpc_connected(s)} grpc actors" + (", run finished meanwhile" if s["finished"] else ""))
        else:
            s = c.status()
            f["result"] = "FAIL"
            lst = c.state(c.learner())
            clock.result(False, f"fault #{f['n']} {f['kind']}: healed, training goes on", t_heal,
                         f"after {HEAL_TIMEOUT:.0f} s: learner {lst['status']} {lst['health']} (restarts "
                         f"{lst['restarts']}); status "
                         + (f"env steps {s['env_steps']} (needed {base_steps + ADVANCE}), updates {s['updates']} "
                            f"(needed {min_updates}), actors {[(r['id'], r['host'], r['connected'], r['chunks']) for r in s['actors']]}"
                            if s else "unreachable")
                         + f"; actor containers {self.actors_brief()}")
            self.aborted = True
        self.after_checks(f"after fault #{f['n']}")

    def after_checks(self, label: str, final=False) -> list[dict]:
        ck = self.checks.checkpoints(label)
        rows = self.checks.progress(label, ck, final)
        if self.rss:
            t = time.monotonic()
            self.clock.result(self.rss.max_kib <= self.args.rss_mib * 1024, f"{label}: learner RSS below "
                              f"{self.args.rss_mib:.0f} MiB", t, self.rss.summary())
        return rows

    # -- the whole test --
    def main(self) -> None:
        a, clock = self.args, self.clock
        t = time.monotonic()
        p = run([ROOT / "deploy" / "build-image.sh"], timeout=max(30.0, clock.left() - 60))
        for line in (p.stdout + p.stderr).strip().splitlines()[:3]:
            print(f"    {line}")
        if not clock.result(p.returncode == 0, "image built (deploy/build-image.sh)", t):
            return
        if not LEARNER_BIN.exists():
            clock.result(False, "target/release/learner exists (make build)", t)
            return
        schedule = draw_schedule(a.seed, a.faults, a.kinds, a.steps)
        print(f"schedule: seed {a.seed}, {len(schedule)} faults over a run of {a.steps} env steps "
              f"(CartPole-v1 ppo async, 2 actors x 1 env), deadline {a.seconds:.0f} s, reference {a.reference}:")
        for f in schedule:
            print(f"  #{f['n']:<2} at env step {f['at_steps']:>8}  {describe(f)}")
        sys.stdout.flush()
        self.disk.mount()
        clock.log(f"learner disk: tmpfs {TMPFS_SIZE} at {self.disk.path} (uid 10001), compose project {a.project}")
        ref = self.reference()
        if ref is None:
            clock.result(False, "a reference final return", time.monotonic())
            return
        if not self.up_and_training("faulted run"):
            return
        self.rss = RssSampler(self.cluster)
        self.rss.start()
        for f in schedule:
            self.fire(f)
            self.done.append(f)
            if self.aborted:
                clock.log("schedule aborted after a FAIL; going to the end checks")
                break
        # The end.
        ok, summary = self.wait_finished("end", max(10.0, clock.left() - TEARDOWN_RESERVE)
                                         if not self.aborted else min(60.0, max(10.0, clock.left() - TEARDOWN_RESERVE)))
        t = time.monotonic()
        if summary is not None:
            good = summary["env_steps"] >= summary["total_steps"] == a.steps
            clock.result(good, "end: summary.json env_steps >= total_steps", t,
                         f"env_steps {summary['env_steps']}, total_steps {summary['total_steps']}, updates "
                         f"{summary['updates']}, final_return_mean {summary['final_return_mean']:.2f}")
        else:
            clock.result(False, "end: summary.json present", t)
        t = time.monotonic()
        actors = self.cluster.ids("actor")
        done = until(clock, 30, lambda: all(self.cluster.state(x)["status"] == "exited" and
                                            self.cluster.state(x)["exit"] == 0 for x in actors))
        clock.result(bool(done), "end: both actors exit 0", t, self.actors_brief())
        if self.rss:
            self.rss.halt.set()
        rows = self.after_checks("end", final=True)
        if summary is not None:
            t = time.monotonic()
            clock.result(len(rows) == summary["updates"], "end: one progress row per update of summary.json", t,
                         f"{len(rows)} rows, summary updates {summary['updates']}")
            t = time.monotonic()
            got = summary["final_return_mean"]
            clock.result(got >= a.tolerance * ref, f"end: final return within tolerance of the reference", t,
                         f"faulted {got:.2f} vs reference {ref:.2f} ({a.reference}); needs >= "
                         f"{a.tolerance} x {ref:.2f} = {a.tolerance * ref:.2f}")

    def teardown(self):
        if self.rss:
            self.rss.halt.set()
        if self.clock.failed:
            for cid in self.cluster.ids("learner") + self.cluster.ids("actor"):
                print(f"--- last log lines of {self.cluster.name(cid)} ---")
                for line in self.cluster.logs(cid, 12).strip().splitlines():
                    print(f"    {line[:300]}")
        if self.args.keep:
            self.clock.log(f"--keep: cluster {self.args.project} and the tmpfs {self.disk.path} left up "
                           f"({' '.join(self.cluster.dc)} down -v; umount {self.disk.path})")
        else:
            self.cluster.down()
            self.disk.unmount()
            self.clock.log(f"torn down: project {self.args.project} (containers, network, volume), tmpfs unmounted")
        shutil.rmtree(self.scratch, ignore_errors=True)
        if self.done:
            print("faults:")
            for f in self.done:
                print(f"  #{f['n']:<2} {describe(f)}  fired at {f.get('fired_s', '-')} s (env step "
                      f"{f.get('fired_steps', '-')}), healed in {f.get('healed_s', '-')} s: {f.get('result', 'not run')}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog="see the top of this file")
    env = os.environ.get
    ap.add_argument("--preset", choices=sorted(PRESETS), default=env("FAULT_PRESET", "long"))
    ap.add_argument("--seed", type=int, default=int(env("FAULT_SEED", "1")))
    ap.add_argument("--seconds", type=float, default=float(env("FAULT_SECONDS")) if env("FAULT_SECONDS") else None)
    ap.add_argument("--steps", type=int, default=int(env("FAULT_STEPS")) if env("FAULT_STEPS") else None)
    ap.add_argument("--faults", type=int, default=int(env("FAULT_COUNT")) if env("FAULT_COUNT") else None)
    ap.add_argument("--reference", choices=["cluster", "inprocess"], default=env("FAULT_REFERENCE"))
    ap.add_argument("--kinds", default=env("FAULT_KINDS", ",".join(KINDS)))
    ap.add_argument("--tolerance", type=float, default=float(env("FAULT_TOLERANCE", "0.5")))
    ap.add_argument("--rss-mib", type=float, default=float(env("FAULT_RSS_MIB", "256")))
    ap.add_argument("--project", default=env("FAULT_PROJECT", "soaprl-faults"))
    ap.add_argument("--keep", action="store_true", default=env("SOAPRL_KEEP", "0") == "1")
    a = ap.parse_args()
    for k, v in PRESETS[a.preset].items():
        if getattr(a, k) is None:
            setattr(a, k, v)
    a.kinds = [k.strip() for k in a.kinds.split(",") if k.strip()]
    bad = [k for k in a.kinds if k not in KINDS]
    if bad or not a.kinds:
        ap.error(f"unknown fault kinds {bad}; choose from {','.join(KINDS)}")
    if os.geteuid() != 0:
        print("fault-schedule: must run as root (it mounts a tmpfs for the learner's disk)", file=sys.stderr)
        return 2
    clock = Clock(a.seconds)
    runner = Runner(a, clock)

    def on_signal(signum, _frame):
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGALRM, on_signal)
    # A watchdog past the deadline: whatever hangs, the teardown below still runs.
    signal.alarm(int(a.seconds + 60))
    print(f"fault-schedule: seed {a.seed}, preset {a.preset}, {a.faults} faults, {a.steps} steps, "
          f"deadline {a.seconds:.0f} s, project {a.project}", flush=True)
    try:
        runner.main()
    except DeadlineExceeded:
        clock.result(False, f"the hard deadline of {a.seconds:.0f} s", clock.t0)
    except (KeyboardInterrupt, SystemExit) as e:
        clock.result(False, f"interrupted ({e!r})", clock.t0)
    except Exception as e:  # noqa: BLE001 - a crash of this script is a FAIL, and still tears down
        clock.result(False, f"fault-schedule itself: {type(e).__name__}: {e}", clock.t0)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        try:
            runner.teardown()
        finally:
            verdict = "PASS" if not clock.failed else f"FAIL ({len(clock.failed)} failed: {'; '.join(clock.failed)})"
            print(f"fault-schedule: seed {a.seed}: {verdict}; {clock.passed} checks passed, wall {clock.elapsed():.1f} s",
                  flush=True)
    return 0 if not clock.failed else 1


if __name__ == "__main__":
    sys.exit(main())
