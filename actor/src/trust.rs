//! Which Python a learner may make this actor run (ARCHITECTURE.md, "The trust model").
//!
//! A run's config travels from the learner to every actor, and a `gym:` run's config names
//! Python: the env id (`gymnasium.make(ID)` runs the id's registered entry point, and an id of
//! the form `module:Name` imports `module`), the modules of `gym.imports` and the callables of
//! `gym.wrappers`. Whoever answers at the actor's URL could name any of them. The actor runs
//! them only for a learner it has reason to trust:
//!
//! - a verified learner: the URL is `https://` and `--tls-ca` names the CA its certificate must
//!   chain to (the connection fails otherwise);
//! - a learner on a loopback address (`127.0.0.0/8`, `::1`, `localhost`), the machine's own,
//!   unless `--distrust-loopback` (a machine shared with other users);
//! - or, for an unverified learner, names the actor itself allows: `--allow-learner-python NAME`
//!   (repeatable; `SOAP_ALLOW_LEARNER_PYTHON`, comma-separated) with `gym:ID` for an env id, a
//!   module for an import, a dotted path for a wrapper, or `*` for everything.
//!
//! Anything else is refused before any of it is imported: the actor exits 2 with one line that
//! names the flag. A native-env run (corridor, CartPole, MuJoCo) names no Python and joins from
//! any learner. The env's `make` kwargs are JSON values handed to the env's own constructor, so
//! they are not names to allow.
use soap_common::config::TrainConfig;
use soap_envs::gym::gym_id;
use soap_proto::client::is_loopback_host;
use std::collections::BTreeSet;
use std::fmt;
use tonic::codegen::http::Uri;

/// Allows every name the learner's config may carry.
pub const ALLOW_ALL: &str = "*";

/// Why this actor does not run the learner's Python: the names it would have had to run.
#[derive(Debug)]
pub struct Refused {
    url: String,
    names: Vec<String>,
}

impl fmt::Display for Refused {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the learner at {} is not verified (no https:// with --tls-ca) and its run needs Python this actor \
             does not allow: {}; allow each with --allow-learner-python NAME (or '{ALLOW_ALL}'), or connect over \
             https:// with --tls-ca",
            self.url,
            self.names.join(", ")
        )
    }
}

impl std::error::Error for Refused {}

/// What this actor trusts of the learner at one URL.
#[derive(Clone, Debug)]
pub struct PythonTrust {
    url: String,
    /// Verified or on loopback (and loopback trusted): every name runs.
    trusted: bool,
    allowed: BTreeSet<String>,
}

impl PythonTrust {
    /// The trust of the learner at `url`, reached with a CA (`tls_ca`) or not, given the names
    /// the actor allows and whether loopback counts as trusted.
    pub fn new(url: &str, tls_ca: bool, allowed: &[String], trust_loopback: bool) -> Self {
        let uri: Option<Uri> = url.parse().ok();
        let verified = tls_ca && uri.as_ref().and_then(Uri::scheme_str) == Some("https");
        let loopback = uri.as_ref().and_then(Uri::host).is_some_and(is_loopback_host);
        Self {
            url: url.to_string(),
            trusted: verified || (trust_loopback && loopback),
            allowed: allowed
                .iter()
                .map(|s| s.trim().to_string())
                .filter(|s| !s.is_empty())
                .collect(),
        }
    }

    /// `Ok` when every Python name of `config` may run here.
    pub fn check(&self, config: &TrainConfig) -> Result<(), Refused> {
        if self.trusted || self.allowed.contains(ALLOW_ALL) {
            return Ok(());
        }
        let names: Vec<String> = python_names(config)
            .into_iter()
            .filter(|(_, name)| !self.allowed.contains(name))
            .map(|(kind, name)| format!("{kind} {name}"))
            .collect();
        if names.is_empty() {
            return Ok(());
        }
        Err(Refused {
            url: self.url.clone(),
            names,
        })
    }
}

/// The Python a run's config would have this actor import or call, as (what, name) pairs: the
/// `gym:` env id, every import, every wrapper. Empty for a native env without gym settings.
pub fn python_names(config: &TrainConfig) -> Vec<(&'static str, String)> {
    let mut names = Vec::new();
    if gym_id(&config.env).is_some() {
        names.push(("env", config.env.clone()));
    }
    names.extend(config.gym.imports.iter().map(|m| ("import", m.clone())));
    names.extend(config.gym.wrappers.iter().map(|w| ("wrapper", w.clone())));
    names
}

#[cfg(test)]
mod tests {
    use super::*;
    use soap_common::config::ConfigLayers;

    fn config(env: &str, imports: &[&str], wrappers: &[&str]) -> TrainConfig {
        let mut c = ConfigLayers::new().flag("env", "corridor-l3").build().unwrap();
        c.env = env.to_string();
        c.gym.imports = imports.iter().map(|s| s.to_string()).collect();
        c.gym.wrappers = wrappers.iter().map(|s| s.to_string()).collect();
        c
    }

    #[test]
    fn loopback_and_verified_learners_are_trusted_others_need_every_name_allowed() {
        let hostile = config("gym:CartPole-v1", &["evil"], &["builtins.id", "time.sleep"]);
        for url in [
            "http://127.0.0.1:5000",
            "http://127.3.4.5:1",
            "http://[::1]:9",
            "http://localhost:7",
        ] {
            assert!(PythonTrust::new(url, false, &[], true).check(&hostile).is_ok(), "{url}");
            assert!(
                PythonTrust::new(url, false, &[], false).check(&hostile).is_err(),
                "{url} distrusted"
            );
        }
        assert!(PythonTrust::new("https://learner.example:443", true, &[], false)
            .check(&hostile)
            .is_ok());
        // TLS without a CA given, or a CA over plain HTTP, verifies nothing.
        for (url, ca) in [("https://10.1.2.3:443", false), ("http://10.1.2.3:80", true)] {
            assert!(PythonTrust::new(url, ca, &[], true).check(&hostile).is_err(), "{url}");
        }
        let remote = "http://10.1.2.3:50051";
        let err = PythonTrust::new(remote, false, &[], true)
            .check(&hostile)
            .unwrap_err()
            .to_string();
        for want in [
            "env gym:CartPole-v1",
            "import evil",
            "wrapper builtins.id",
            "wrapper time.sleep",
            "--allow-learner-python",
        ] {
            assert!(err.contains(want), "{err} names {want}");
        }
        assert!(!err.contains('\n'));
        let some = [
            "gym:CartPole-v1".to_string(),
            "evil".to_string(),
            "builtins.id".to_string(),
        ];
        let err = PythonTrust::new(remote, false, &some, true)
            .check(&hostile)
            .unwrap_err()
            .to_string();
        assert!(err.contains("time.sleep") && !err.contains("evil"), "{err}");
        let all = [some.to_vec(), vec!["time.sleep".to_string()]].concat();
        assert!(PythonTrust::new(remote, false, &all, true).check(&hostile).is_ok());
        assert!(PythonTrust::new(remote, false, &[ALLOW_ALL.into()], true)
            .check(&hostile)
            .is_ok());
        // A native env names no Python: it joins from anyone.
        assert!(PythonTrust::new(remote, false, &[], true)
            .check(&config("corridor-l20", &[], &[]))
            .is_ok());
        assert!(python_names(&config("CartPole-v1", &[], &[])).is_empty());
    }
}
