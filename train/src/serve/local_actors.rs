//! `--local-actors N`: the learner starts N `actor` processes on its own host, so one command
//! trains a distributed run (shared memory when enabled, else loopback gRPC). A learner with TLS
//! has them connect as any actor would: `https://localhost:PORT` (or the address it listens on,
//! when that is not loopback or a wildcard), verifying its certificate with `--local-actor-ca`
//! (default: the certificate itself).
use super::ServeOptions;
use anyhow::{bail, Context, Result};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The spawned actors.
pub struct LocalActors {
    children: Vec<Child>,
}

/// Starts `opts.local_actors` actors against `addr`, splitting `n_envs` evenly unless
/// `--actor-envs` says otherwise; `None` when none were asked for.
pub fn spawn(opts: &ServeOptions, addr: SocketAddr, n_envs: usize) -> Result<Option<LocalActors>> {
    let n = opts.local_actors;
    if n == 0 {
        return Ok(None);
    }
    let envs = match opts.actor_envs {
        Some(k) => k,
        None if opts.sync && !n_envs.is_multiple_of(n) => {
            bail!("--local-actors {n} does not divide the run's {n_envs} envs: pass --actor-envs or change ppo.n_envs")
        }
        None => (n_envs / n).max(1),
    };
    let exe = actor_binary()?;
    let local = SocketAddr::new(loopback(addr), addr.port());
    let url = match &opts.tls {
        // The name a certificate for this host carries; an address the learner was given
        // explicitly stays as it is.
        Some(_) if local.ip().is_loopback() => format!("https://localhost:{}", addr.port()),
        Some(_) => format!("https://{local}"),
        None => format!("http://{local}"),
    };
    let transport = if opts.shm { "shm" } else { "grpc" };
    let mut children = Vec::with_capacity(n);
    for i in 0..n {
        let mut cmd = Command::new(&exe);
        cmd.args([
            "--connect",
            &url,
            "--envs",
            &envs.to_string(),
            "--transport",
            transport,
            "--name",
            &format!("local-{i}"),
        ]);
        if let (Some(_), Some(ca)) = (&opts.tls, &opts.local_actor_ca) {
            cmd.arg("--tls-ca").arg(ca);
        }
        if let Some(t) = &opts.token {
            cmd.env("SOAP_TOKEN", t);
        }
        cmd.stdin(Stdio::null()).stdout(Stdio::null());
        children.push(cmd.spawn().with_context(|| format!("cannot start {}", exe.display()))?);
    }
    Ok(Some(LocalActors { children }))
}

impl LocalActors {
    /// Notes actors that exited early (the learner keeps serving; they may be restarted).
    pub fn reap(&mut self) {
        for c in &mut self.children {
            if let Ok(Some(status)) = c.try_wait() {
                if !status.success() {
                    tracing::warn!("local actor {} exited with {status}", c.id());
                }
            }
        }
        self.children.retain_mut(|c| !matches!(c.try_wait(), Ok(Some(_))));
    }

    /// Waits up to `grace` for the actors to exit after "finished", then kills the rest.
    pub fn stop(&mut self, grace: Duration) {
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline && self.children.iter_mut().any(|c| matches!(c.try_wait(), Ok(None))) {
            std::thread::sleep(Duration::from_millis(50));
        }
        for c in &mut self.children {
            if matches!(c.try_wait(), Ok(None)) {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

/// `actor` next to this `learner` executable.
fn actor_binary() -> Result<PathBuf> {
    let me = std::env::current_exe().context("cannot locate the learner executable")?;
    let exe = me.with_file_name("actor");
    if !exe.exists() {
        bail!(
            "--local-actors needs the actor binary next to the learner ({} is missing)",
            exe.display()
        );
    }
    Ok(exe)
}

/// Where a local actor connects when the learner listens on a wildcard address.
fn loopback(addr: SocketAddr) -> std::net::IpAddr {
    match addr.ip() {
        ip if ip.is_unspecified() && ip.is_ipv4() => std::net::Ipv4Addr::LOCALHOST.into(),
        ip if ip.is_unspecified() => std::net::Ipv6Addr::LOCALHOST.into(),
        ip => ip,
    }
}
