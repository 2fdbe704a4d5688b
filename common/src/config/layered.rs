//! Builds a [`TrainConfig`] from layers: defaults, env settings, file, `--set`, flags.
//!
//! Layers are merged as TOML tables (deep merge, later wins) and deserialised once with unknown
//! keys rejected, so a typo in any layer is an error naming the key, not a silent default.
use super::{env_defaults, Algo, TrainConfig, LEGACY_NET_ARCH};
use soap_envs::gym::GymParams;
use std::path::{Path, PathBuf};
use toml::{Table, Value};

/// Why a configuration could not be built. Every message fits on one line.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The config file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the read said.
        source: std::io::Error,
    },
    /// The config file is not valid TOML/YAML.
    #[error("malformed config file {path}: {msg}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        msg: String,
    },
    /// A `--set` argument is not `key=value`.
    #[error("malformed --set '{0}': expected key=value, e.g. ppo.n_steps=128")]
    BadSet(String),
    /// No environment was given anywhere.
    #[error("no environment given: pass --env ID or set env in the config file")]
    MissingEnv,
    /// The environment id is not known.
    #[error("{0}")]
    UnknownEnv(String),
    /// The algorithm id is not known.
    #[error(transparent)]
    UnknownAlgo(#[from] super::algo::UnknownAlgo),
    /// A key or value that does not fit the schema.
    #[error("invalid config: {0}")]
    Invalid(String),
}

/// The layers the user supplied, in the order they apply.
#[derive(Clone, Debug, Default)]
pub struct ConfigLayers {
    file: Table,
    sets: Table,
    flags: Table,
    /// Build without making a `gym:` env to check its id ([`ConfigLayers::without_python`]).
    no_python: bool,
}

impl ConfigLayers {
    /// No layers yet: building now yields the defaults for whatever env/algo flags are set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a TOML (`.toml`) or YAML (`.yaml`/`.yml`) file.
    pub fn file(mut self, path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let parse_err = |msg: String| ConfigError::Parse {
            path: path.to_path_buf(),
            msg,
        };
        let is_yaml = matches!(path.extension().and_then(|e| e.to_str()), Some("yaml" | "yml"));
        let table: Table = if is_yaml {
            serde_yaml::from_str(&text).map_err(|e| parse_err(one_line(&e.to_string())))?
        } else {
            text.parse::<Table>().map_err(|e| parse_err(toml_error(&text, &e)))?
        };
        merge(&mut self.file, table);
        Ok(self)
    }

    /// Adds one `key=value` override; `key` is dotted (`ppo.n_steps`), `value` is a TOML value
    /// (bare words that are not TOML are taken as strings, so `learning_rate=lin_3e-4` works).
    pub fn set(mut self, assignment: &str) -> Result<Self, ConfigError> {
        let (key, raw) = assignment
            .split_once('=')
            .filter(|(k, _)| !k.trim().is_empty())
            .ok_or_else(|| ConfigError::BadSet(assignment.to_string()))?;
        let value = parse_value(raw.trim());
        insert_dotted(&mut self.sets, key.trim(), value);
        Ok(self)
    }

    /// Builds without running any Python: a `gym:` env id is not made to check it (that would
    /// import its module, `gym.imports` and `gym.wrappers`), so printing or planning a config
    /// someone else wrote runs none of its code; the run that trains it checks the id.
    pub fn without_python(mut self) -> Self {
        self.no_python = true;
        self
    }

    /// An explicit flag (`--env`, `--algo`, `--total-steps`, `--seed`): the top layer.
    pub fn flag(mut self, key: &str, value: impl Into<Value>) -> Self {
        insert_dotted(&mut self.flags, key, value.into());
        self
    }

    /// Merges the layers over the defaults of the chosen env and validates the result.
    pub fn build(self) -> Result<TrainConfig, ConfigError> {
        let mut user = env_table_form(self.file)?;
        merge(&mut user, env_table_form(self.sets)?);
        merge(&mut user, env_table_form(self.flags)?);
        if user.get("ppo").and_then(|p| p.get("net_arch")).is_some() {
            return Err(ConfigError::Invalid(format!(
                "{LEGACY_NET_ARCH} has moved to model.net_arch (a list like [64, 64], or \
                 {{ pi = [256, 256], vf = [256, 256], transition = [...] }})"
            )));
        }
        // `gym:` envs are built with the run's imports and kwargs, the probe below included.
        let gym: GymParams = match user.get("gym") {
            Some(v) => v
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| ConfigError::Invalid(format!("gym: {}", one_line(e.message()))))?,
            None => GymParams::default(),
        };
        soap_envs::gym::configure(&gym);

        let env = match user.get("env") {
            Some(Value::String(s)) => s.clone(),
            Some(other) => return Err(ConfigError::Invalid(format!("env must be a string, got {other}"))),
            None => return Err(ConfigError::MissingEnv),
        };
        if !(self.no_python && soap_envs::gym::gym_id(&env).is_some()) {
            soap_envs::make_env(&env).map_err(|e| ConfigError::UnknownEnv(one_line(&e.to_string())))?;
        }
        let algo: Algo = match user.get("algo") {
            Some(Value::String(s)) => s.parse()?,
            Some(other) => return Err(ConfigError::Invalid(format!("algo must be a string, got {other}"))),
            None => Algo::Soap,
        };

        let defaults = match algo {
            Algo::PpoLstm => super::ppo_lstm_env_defaults(&env),
            _ => env_defaults(&env),
        };
        let mut table = Table::new();
        table.insert("algo".into(), Value::String(algo.as_str().into()));
        table.insert("total_steps".into(), Value::Integer(defaults.total_steps as i64));
        table.insert("seed".into(), Value::Integer(0));
        table.insert("ppo".into(), Value::Table(defaults.ppo));
        table.insert("model".into(), Value::Table(defaults.model));
        // An env's `[gym]` defaults are the Atari wrapper's flags: moot once the run turns the
        // preprocessing off.
        if !defaults.gym.is_empty() && gym.atari != Some(false) {
            table.insert("gym".into(), Value::Table(defaults.gym));
        }
        merge(&mut table, user);
        table.insert("algo".into(), Value::String(algo.as_str().into()));

        let config: TrainConfig = Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Invalid(one_line(e.message())))?;
        config.validate().map_err(ConfigError::Invalid)?;
        Ok(config)
    }
}

/// A layer's `[env]` table (`id`, `kwargs`, `imports`, the `env.kwargs` spelling) as
/// the config's own keys: `env = id`, `[gym] kwargs`/`imports`. Per layer, so `--env gym:ID`
/// and `--set env.kwargs.size=11` combine.
fn env_table_form(mut layer: Table) -> Result<Table, ConfigError> {
    if !matches!(layer.get("env"), Some(Value::Table(_))) {
        return Ok(layer);
    }
    let Some(Value::Table(mut env)) = layer.remove("env") else {
        unreachable!("checked above")
    };
    if let Some(id) = env.remove("id") {
        layer.insert("env".into(), id);
    }
    let mut gym = Table::new();
    for key in ["kwargs", "imports", "wrappers"] {
        if let Some(v) = env.remove(key) {
            gym.insert(key.into(), v);
        }
    }
    if let Some(other) = env.keys().next() {
        return Err(ConfigError::Invalid(format!(
            "unknown key env.{other} (an [env] table has id, kwargs, imports, wrappers)"
        )));
    }
    merge(&mut layer, Table::from_iter([("gym".to_owned(), Value::Table(gym))]));
    Ok(layer)
}

/// Deep merge: tables merge key by key, anything else in `top` replaces what is in `base`.
fn merge(base: &mut Table, top: Table) {
    for (key, value) in top {
        match (base.get_mut(&key), value) {
            (Some(Value::Table(b)), Value::Table(t)) => merge(b, t),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

fn insert_dotted(table: &mut Table, key: &str, value: Value) {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().unwrap_or(key);
    let mut node = table;
    for part in parts {
        let entry = node
            .entry(part.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        if !entry.is_table() {
            *entry = Value::Table(Table::new());
        }
        node = entry.as_table_mut().expect("just made a table");
    }
    node.insert(last.to_string(), value);
}

fn parse_value(raw: &str) -> Value {
    format!("v = {raw}")
        .parse::<Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.to_string()))
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn toml_error(text: &str, e: &toml::de::Error) -> String {
    match e.span() {
        Some(span) => {
            let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
            format!("line {line}: {}", one_line(e.message()))
        }
        None => one_line(e.message()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layers() -> ConfigLayers {
        ConfigLayers::new().flag("env", "corridor-l20")
    }

    #[test]
    fn corridor_gets_the_paper_settings() {
        let c = layers().build().unwrap();
        assert_eq!((c.ppo.n_envs, c.ppo.n_steps, c.ppo.batch_size), (1, 64, 256));
        assert_eq!((c.ppo.gae_lambda, c.ppo.ent_coef, c.total_steps), (1.0, 0.0, 100_000));
        assert_eq!(c.ppo.n_epochs, 10, "SB3 default kept");
        assert_eq!(c.minibatch_size(), 64);
        assert_eq!(c.n_options(), 4);
    }

    #[test]
    fn layers_apply_in_order() {
        let dir = std::env::temp_dir().join(format!("soap-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("c.toml");
        std::fs::write(&file, "seed = 3\n[ppo]\nn_steps = 32\nn_epochs = 4\n").unwrap();
        let c = layers()
            .file(&file)
            .unwrap()
            .set("ppo.n_epochs=2")
            .unwrap()
            .set("ppo.learning_rate=lin_1e-3")
            .unwrap()
            .flag("seed", 7)
            .build()
            .unwrap();
        assert_eq!((c.ppo.n_steps, c.ppo.n_epochs, c.seed), (32, 2, 7));
        assert_eq!(c.ppo.learning_rate, crate::optim::Schedule::Linear(1e-3));
        let yaml = dir.join("c.yaml");
        std::fs::write(&yaml, "algo: ppo\nppo:\n  n_steps: 16\n").unwrap();
        let c = layers().file(&yaml).unwrap().build().unwrap();
        assert_eq!((c.algo, c.ppo.n_steps, c.n_options()), (Algo::Ppo, 16, 1));
    }

    #[test]
    fn errors_name_the_problem_on_one_line() {
        let dir = std::env::temp_dir().join(format!("soap-config-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bad = dir.join("bad.toml");
        std::fs::write(&bad, "seed = 1\n[ppo\nn_steps = 3\n").unwrap();
        let e = layers().file(&bad).unwrap_err().to_string();
        assert!(
            e.contains("bad.toml") && e.contains("line 2") && !e.contains('\n'),
            "{e}"
        );

        let e = layers().set("ppo.n_stepz=3").unwrap().build().unwrap_err().to_string();
        assert!(e.contains("n_stepz") && !e.contains('\n'), "{e}");
        let e = layers().flag("algo", "dqn").build().unwrap_err().to_string();
        assert!(e.contains("dqn"), "{e}");
        let e = ConfigLayers::new()
            .flag("env", "Pong-v9")
            .build()
            .unwrap_err()
            .to_string();
        assert!(e.contains("Pong-v9") && !e.contains('\n'), "{e}");
        let e = layers().set("ppo.gamma=1.5").unwrap().build().unwrap_err().to_string();
        assert!(e.contains("gamma"), "{e}");
        let e = layers()
            .set("ppo.net_arch=[32]")
            .unwrap()
            .build()
            .unwrap_err()
            .to_string();
        assert!(e.contains("model.net_arch") && !e.contains('\n'), "{e}");
        let e = layers()
            .set("model.net_arch.pi=[0]")
            .unwrap()
            .build()
            .unwrap_err()
            .to_string();
        assert!(e.contains("model.net_arch") && e.contains("vf"), "{e}");
        let e = layers()
            .set("model.net_arch=[64, 0]")
            .unwrap()
            .build()
            .unwrap_err()
            .to_string();
        assert!(e.contains("model.net_arch.pi") && e.contains("positive"), "{e}");
        for bad in ["0", "-1", "0.0", "101"] {
            let set = format!("options.transition_lr_scale={bad}");
            let e = layers().set(&set).unwrap().build().unwrap_err().to_string();
            assert!(
                e.contains("transition_lr_scale") && e.contains("(0, 100]"),
                "{bad}: {e}"
            );
        }
        let ok = layers().set("options.transition_lr_scale=3").unwrap().build().unwrap();
        assert_eq!(ok.options.transition_lr_scale, 3.0);
        let e = layers()
            .set("options.transition_lr_scale=3")
            .unwrap()
            .flag("algo", "ppo")
            .build()
            .unwrap_err()
            .to_string();
        assert!(e.contains("transition_lr_scale") && e.contains("ppo"), "{e}");
        assert!(layers().set("novalue").is_err());
    }

    #[test]
    fn model_section_layers_like_ppo() {
        let c = layers().build().unwrap();
        assert_eq!(
            c.model,
            crate::config::ModelParams::default(),
            "DESIGN's network by default"
        );
        let c = layers()
            .set("model.net_arch=[32, 32]")
            .unwrap()
            .set("model.activation=relu")
            .unwrap()
            .set("model.ortho_init=false")
            .unwrap()
            .build()
            .unwrap();
        assert_eq!(c.model.net_arch, crate::config::NetArch::shared(vec![32, 32]));
        let spec = c.policy_spec(soap_envs::Space::Discrete(5), soap_envs::Space::Discrete(2), None);
        assert_eq!((spec.activation.as_str(), spec.ortho_init), ("relu", false));
        assert_eq!(spec.transition_hidden, vec![32, 32]);
        let c = layers()
            .set("model.net_arch={ pi = [8], vf = [16] }")
            .unwrap()
            .build()
            .unwrap();
        let spec = c.policy_spec(soap_envs::Space::Discrete(5), soap_envs::Space::Discrete(2), None);
        assert_eq!(
            (spec.pi_hidden, spec.vf_hidden, spec.transition_hidden),
            (vec![8], vec![16], vec![8])
        );
    }

    #[test]
    fn saved_configs_round_trip_and_the_old_form_still_reads() {
        let c = layers()
            .set("model.net_arch={ pi = [8], vf = [16] }")
            .unwrap()
            .build()
            .unwrap();
        let toml_text = toml::to_string(&c).unwrap();
        assert!(toml_text.contains("[model"), "{toml_text}");
        assert_eq!(toml::from_str::<TrainConfig>(&toml_text).unwrap(), c);
        let json = serde_json::to_value(&c).unwrap();
        assert_eq!(serde_json::from_value::<TrainConfig>(json.clone()).unwrap(), c);
        // A checkpoint's state.json from before `[model]`: net_arch under ppo, no model section.
        let mut old = json;
        old.as_object_mut().unwrap().remove("model");
        old["ppo"]["net_arch"] = serde_json::json!([32, 16]);
        let read: TrainConfig = serde_json::from_value(old.clone()).unwrap();
        assert_eq!(read.model.net_arch, crate::config::NetArch::shared(vec![32, 16]));
        assert_eq!(read.model.activation, crate::model::activation::Activation::Tanh);
        assert!(read.model.ortho_init);
        // Both places at once is ambiguous.
        old["model"] = serde_json::json!({ "net_arch": [64] });
        let e = serde_json::from_value::<TrainConfig>(old).unwrap_err().to_string();
        assert!(e.contains("model.net_arch"), "{e}");
    }

    #[test]
    fn env_kwargs_and_imports_reach_the_gym_section() {
        let c = layers()
            .set("env.kwargs.size=11")
            .unwrap()
            .set("gym.imports=[\"popgym\"]")
            .unwrap()
            .build()
            .unwrap();
        assert_eq!(
            c.env, "corridor-l20",
            "the flag's id survives a kwargs-only [env] layer"
        );
        assert_eq!(c.gym.kwargs.get("size"), Some(&Value::Integer(11)));
        assert_eq!(c.gym.imports, ["popgym"]);
        let e = layers()
            .set("env.kwarg.size=1")
            .unwrap()
            .build()
            .unwrap_err()
            .to_string();
        assert!(e.contains("env.kwarg") && !e.contains('\n'), "{e}");
        let plain = layers().build().unwrap();
        assert!(plain.gym.is_empty() && !toml::to_string(&plain).unwrap().contains("gym"));
    }
}
