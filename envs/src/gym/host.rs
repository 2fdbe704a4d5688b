//! Env host processes (ARCHITECTURE.md, "The gymnasium bridge"): bridged envs stepped in Python
//! processes of their own (`host.py`, the venv's interpreter), so that the envs of different
//! acting lanes step in parallel instead of taking turns in the one embedded interpreter.
//!
//! [`host_envs`] starts `n` hosts for the process; a vector env's member `i` of `E` then lives in
//! host `l` for the lane `l` that holds it (envs `l·E/L .. (l+1)·E/L`, the split of
//! `soap_common::acting::Lanes`), so each lane calls one host and the hosts never wait for each
//! other. A host runs the same `Bridge` code as the embedded interpreter, so an env gives the
//! same bits either way. The hosts die with this process (`PR_SET_PDEATHSIG`), a hung one
//! included, and ignore SIGINT, which the loop answers at its next rollout boundary.
use super::python::{ATARI_SOURCE, BRIDGE_SOURCE};
use super::settings::python_venv;
use crate::vec_env::part_of;
use std::io::{BufReader, BufWriter, Read, Write};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

/// The host's serve loop, compiled into the binary like the bridge.
const HOST_SOURCE: &str = include_str!("host.py");

/// Loads the three sources given as arguments as the modules they are, the host last (it
/// serves on import).
const BOOT: &str = "import sys, types
def load(name, source):
    module = types.ModuleType(name)
    module.__file__ = name + '.py'
    sys.modules[name] = module
    exec(compile(source, name + '.py', 'exec'), module.__dict__)
load('soap_gym_atari', sys.argv[1])
load('soap_gym_bridge', sys.argv[2])
load('soap_gym_host', sys.argv[3])
";

/// A request's kind (`host.py`'s constants).
#[derive(Clone, Copy, Debug)]
#[repr(u8)]
pub(super) enum Op {
    New = 1,
    Reset = 2,
    Step = 3,
    Render = 4,
    Close = 5,
}

/// One host process and the pipes to it.
#[derive(Debug)]
pub struct Host {
    child: Child,
    requests: BufWriter<ChildStdin>,
    replies: BufReader<ChildStdout>,
    /// Envs numbered so far (the next env's number).
    envs: u32,
    /// The last reply's payload.
    reply: Vec<u8>,
    /// Why the host can no longer answer, once it could not.
    broken: Option<String>,
}

/// A host shared by the envs that live in it.
pub type SharedHost = Arc<Mutex<Host>>;

/// The hosts of this process ([`host_envs`]); empty: envs are stepped in this process.
static HOSTS: Mutex<Vec<SharedHost>> = Mutex::new(Vec::new());

/// Starts `n` host processes for this process's bridged envs (0 or 1: none, envs are stepped
/// in this process, the bridge's default), ending the ones started before once no env uses
/// them. Call it from a thread that lives as long as the hosts (the main thread): a host ends
/// when the thread that started it does.
pub fn host_envs(n: usize) -> Result<(), String> {
    let mut hosts = HOSTS.lock().unwrap_or_else(PoisonError::into_inner);
    hosts.clear();
    if n > 1 {
        for _ in 0..n {
            hosts.push(Arc::new(Mutex::new(Host::spawn()?)));
        }
    }
    Ok(())
}

/// The process ids of this process's env hosts, in lane order.
pub fn pids() -> Vec<u32> {
    let hosts = HOSTS.lock().unwrap_or_else(PoisonError::into_inner);
    hosts.iter().map(|h| lock(h).child.id()).collect()
}

/// The host of member `index` of a vector env of `of` envs, when envs are hosted.
pub(super) fn host_of(index: usize, of: usize) -> Option<SharedHost> {
    let hosts = HOSTS.lock().unwrap_or_else(PoisonError::into_inner);
    if hosts.is_empty() || of == 0 {
        return None;
    }
    Some(hosts[part_of(index, of, hosts.len())].clone())
}

/// Locks a host (a panic while holding it leaves it usable: its state is the pipes').
pub(super) fn lock(host: &SharedHost) -> MutexGuard<'_, Host> {
    host.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Host {
    /// Starts the venv's Python on the serve loop.
    fn spawn() -> Result<Self, String> {
        let venv = python_venv().ok_or("env host processes need the Python venv (--python-venv)")?;
        let python = venv.join("bin").join("python");
        let mut command = Command::new(&python);
        command
            .args(["-c", BOOT, ATARI_SOURCE, BRIDGE_SOURCE, HOST_SOURCE])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        // SAFETY: prctl is async-signal-safe and touches nothing of the parent's.
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let mut child = command
            .spawn()
            .map_err(|e| format!("cannot start the env host {}: {e}", python.display()))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            return Err("the env host has no pipes".to_owned());
        };
        Ok(Self {
            child,
            requests: BufWriter::new(stdin),
            replies: BufReader::new(stdout),
            envs: 0,
            reply: Vec::new(),
            broken: None,
        })
    }

    /// A number for a new env of this host.
    pub(super) fn next_env(&mut self) -> u32 {
        self.envs += 1;
        self.envs - 1
    }

    /// Sends one request (`payload`, in parts) and reads its reply's payload; a Python error is
    /// its one line, a host that has exited says how.
    pub(super) fn call(&mut self, op: Op, env: u32, payload: &[&[u8]]) -> Result<&[u8], String> {
        if let Some(why) = &self.broken {
            return Err(why.clone());
        }
        match self.exchange(op, env, payload) {
            Ok(0) => Ok(&self.reply),
            Ok(_) => Err(String::from_utf8_lossy(&self.reply).into_owned()),
            Err(e) => {
                let why = self.exit_reason(e);
                self.broken = Some(why.clone());
                Err(why)
            }
        }
    }

    fn exchange(&mut self, op: Op, env: u32, payload: &[&[u8]]) -> std::io::Result<u8> {
        let length: usize = payload.iter().map(|p| p.len()).sum();
        let length = u32::try_from(length).map_err(|_| std::io::Error::other("request too large"))?;
        self.requests.write_all(&[op as u8])?;
        self.requests.write_all(&env.to_le_bytes())?;
        self.requests.write_all(&length.to_le_bytes())?;
        for part in payload {
            self.requests.write_all(part)?;
        }
        self.requests.flush()?;
        let mut head = [0u8; 5];
        self.replies.read_exact(&mut head)?;
        let length = u32::from_le_bytes([head[1], head[2], head[3], head[4]]) as usize;
        self.reply.resize(length, 0);
        self.replies.read_exact(&mut self.reply)?;
        Ok(head[0])
    }

    /// What to say of a host whose pipe failed with `error`.
    fn exit_reason(&mut self, error: std::io::Error) -> String {
        let status = match self.child.try_wait() {
            Ok(Some(status)) => Some(status),
            // A closed pipe of a host still exiting: give it a moment to be reaped.
            Ok(None) => {
                std::thread::sleep(std::time::Duration::from_millis(100));
                self.child.try_wait().ok().flatten()
            }
            Err(_) => None,
        };
        match status {
            Some(s) => match s.signal() {
                Some(signal) => format!("the env host process {} was killed by signal {signal}", self.child.id()),
                None => format!("the env host process {} exited ({s})", self.child.id()),
            },
            None => format!("the env host process {} stopped answering: {error}", self.child.id()),
        }
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
