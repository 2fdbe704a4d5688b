//! The sweep spec file (`experiments/*.toml`): which envs, algorithms and seeds to cross, the
//! config keys every run shares (`[set]`) and the config keys to cross as well (`[grid]`).
//!
//! ```toml
//! envs = ["corridor-l3", "corridor-l10"]
//! algos = ["soap", "ppo"]
//! seeds = [1, 2, 3]
//! total_steps = 4096          # optional: default each env's paper budget
//! config = "presets/soap-robust.toml"  # optional: as `learner --config`, beside this file
//! [set]                       # optional: keys for every run, as `learner --set`
//! "ppo.n_envs" = 2
//! [grid]                      # optional: each key's values are crossed with the rest
//! "ppo.n_epochs" = [4, 10]
//! ```
//! Every mistake is a [`SpecError`]: one line, naming the file and the key (exit code 2).
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use toml::{Table, Value};

/// Why a spec cannot be run; the message is one line.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {msg}")]
pub struct SpecError {
    /// The spec file.
    pub path: PathBuf,
    /// What is wrong.
    pub msg: String,
}

/// The spec as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    envs: Vec<String>,
    algos: Vec<String>,
    seeds: Vec<u64>,
    total_steps: Option<u64>,
    config: Option<PathBuf>,
    #[serde(default)]
    set: Table,
    #[serde(default)]
    grid: Table,
}

/// A validated spec: non-empty, duplicate-free axes and flat `key → value` settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Spec {
    /// Environment ids.
    pub envs: Vec<String>,
    /// Algorithm ids.
    pub algos: Vec<String>,
    /// Seeds; every cell of the grid runs each of them.
    pub seeds: Vec<u64>,
    /// Budget of every run; `None` = each env's paper budget.
    pub total_steps: Option<u64>,
    /// A config file every run loads under its `[set]` and `[grid]` keys (`learner --config`),
    /// so specs that share a preset name it once instead of repeating its keys. [`Spec::load`]
    /// makes a relative path relative to the spec's own directory.
    pub config: Option<PathBuf>,
    /// Dotted config key → value, the same for every run.
    pub set: BTreeMap<String, Value>,
    /// Dotted config key → the values to cross, in the order given.
    pub grid: BTreeMap<String, Vec<Value>>,
}

/// Keys the spec's own axes set: a `[set]` or `[grid]` entry for them would fight the axes.
const AXIS_KEYS: [&str; 4] = ["env", "algo", "seed", "total_steps"];

impl Spec {
    /// Reads and validates `path` (the config keys themselves are checked when the runs are
    /// planned, by the same code the learner uses).
    pub fn load(path: &Path) -> Result<Self, SpecError> {
        let err = |msg: String| SpecError {
            path: path.to_path_buf(),
            msg,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read: {e}")))?;
        let mut spec = Self::parse(&text).map_err(err)?;
        if let Some(config) = spec.config.as_mut() {
            *config = path.parent().unwrap_or(Path::new("")).join(&*config);
            if !config.is_file() {
                return Err(err(format!(
                    "config {}: no such file (a relative path is read beside the spec)",
                    config.display()
                )));
            }
        }
        Ok(spec)
    }

    /// Validates the text of a spec.
    pub fn parse(text: &str) -> Result<Self, String> {
        let raw: RawSpec = toml::from_str(text).map_err(|e| {
            let at = e.span().map_or(String::new(), |span| {
                format!(
                    "line {}: ",
                    text[..span.start.min(text.len())].matches('\n').count() + 1
                )
            });
            format!("malformed spec: {at}{}", one_line(e.message()))
        })?;
        non_empty_unique("envs", &raw.envs)?;
        non_empty_unique("algos", &raw.algos)?;
        non_empty_unique("seeds", &raw.seeds)?;
        if raw.total_steps == Some(0) {
            return Err("total_steps must be at least 1".into());
        }
        let mut set = BTreeMap::new();
        flatten("", raw.set, &mut set);
        let mut grid_flat = BTreeMap::new();
        flatten("", raw.grid, &mut grid_flat);
        let mut grid = BTreeMap::new();
        for (key, value) in grid_flat {
            let Value::Array(values) = value else {
                return Err(format!("[grid] \"{key}\" must be a list of values, e.g. [4, 10]"));
            };
            if values.is_empty() {
                return Err(format!("[grid] \"{key}\" has no values"));
            }
            let shown: Vec<String> = values.iter().map(Value::to_string).collect();
            non_empty_unique(&format!("[grid] \"{key}\""), &shown)?;
            grid.insert(key, values);
        }
        for key in set.keys().chain(grid.keys()) {
            if AXIS_KEYS.contains(&key.as_str()) {
                return Err(format!(
                    "\"{key}\" is an axis of the sweep: use envs/algos/seeds/total_steps at the top level"
                ));
            }
            if grid.contains_key(key) && set.contains_key(key) {
                return Err(format!("\"{key}\" is in both [set] and [grid]"));
            }
        }
        Ok(Self {
            envs: raw.envs,
            algos: raw.algos,
            seeds: raw.seeds,
            total_steps: raw.total_steps,
            config: raw.config,
            set,
            grid,
        })
    }
}

/// `[set.ppo] n_epochs = 4` and `[set] "ppo.n_epochs" = 4` both become `ppo.n_epochs → 4`.
/// In `[grid]` an array is a leaf (the values), so is any non-table value.
fn flatten(prefix: &str, table: Table, out: &mut BTreeMap<String, Value>) {
    for (key, value) in table {
        let full = if prefix.is_empty() {
            key
        } else {
            format!("{prefix}.{key}")
        };
        match value {
            Value::Table(inner) => flatten(&full, inner, out),
            leaf => {
                out.insert(full, leaf);
            }
        }
    }
}

fn non_empty_unique<T: PartialEq + std::fmt::Display>(what: &str, items: &[T]) -> Result<(), String> {
    if items.is_empty() {
        return Err(format!("{what} is empty"));
    }
    for (i, item) in items.iter().enumerate() {
        if items[..i].contains(item) {
            return Err(format!("{what} lists {item} twice"));
        }
    }
    Ok(())
}

/// A message on one line (clap's and toml's span several).
pub(super) fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spec_with_set_and_grid_flattens_dotted_and_nested_keys() {
        let spec = Spec::parse(
            "envs = [\"corridor-l3\"]\nalgos = [\"soap\", \"ppo\"]\nseeds = [1, 2]\ntotal_steps = 512\n\
             [set]\n\"ppo.n_envs\" = 2\n[grid.ppo]\nn_epochs = [4, 10]\n",
        )
        .unwrap();
        assert_eq!(spec.total_steps, Some(512));
        assert_eq!(spec.set["ppo.n_envs"], Value::Integer(2));
        assert_eq!(spec.grid["ppo.n_epochs"], vec![Value::Integer(4), Value::Integer(10)]);
    }

    /// `make paper-*` runs the shipped specs, and `experiments/research/` holds the studies'
    /// specs: each must load (the preset directory holds configs, not specs).
    #[test]
    fn every_shipped_spec_loads() {
        for (sub, least) in [("../experiments", 6), ("../experiments/research", 10)] {
            let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(sub);
            let mut seen = 0;
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path.extension().is_some_and(|e| e == "toml") {
                    let spec = Spec::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                    assert!(!spec.envs.is_empty() && !spec.seeds.is_empty(), "{}", path.display());
                    seen += 1;
                }
            }
            assert!(seen >= least, "only {seen} specs in {}", dir.display());
        }
    }

    /// A spec's `config` is read beside the spec, wherever the sweep is started from, and a
    /// missing one is named before any run starts.
    #[test]
    fn a_spec_config_is_resolved_beside_the_spec() {
        let dir = std::env::temp_dir().join(format!("soap-spec-config-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("presets")).unwrap();
        std::fs::write(dir.join("presets/p.toml"), "[ppo]\nn_epochs = 3\n").unwrap();
        let text = "envs = [\"corridor-l3\"]\nalgos = [\"soap\"]\nseeds = [1]\nconfig = \"presets/p.toml\"\n";
        std::fs::write(dir.join("s.toml"), text).unwrap();
        let spec = Spec::load(&dir.join("s.toml")).unwrap();
        assert_eq!(spec.config, Some(dir.join("presets/p.toml")));
        std::fs::write(dir.join("bad.toml"), text.replace("p.toml", "q.toml")).unwrap();
        let e = Spec::load(&dir.join("bad.toml")).unwrap_err().to_string();
        assert!(
            e.contains("q.toml") && e.contains("no such file") && !e.contains('\n'),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_specs_name_the_problem_on_one_line() {
        let base = "envs = [\"corridor-l3\"]\nalgos = [\"soap\"]\nseeds = [1]\n";
        for (extra, needle) in [
            ("[grid]\n\"ppo.n_epochs\" = 4\n", "must be a list"),
            ("[grid]\n\"ppo.n_epochs\" = []\n", "has no values"),
            ("[set]\nseed = 3\n", "axis of the sweep"),
            ("colour = 1\n", "unknown field"),
            ("total_steps = 0\n", "at least 1"),
        ] {
            let e = Spec::parse(&format!("{base}{extra}")).unwrap_err();
            assert!(e.contains(needle) && !e.contains('\n'), "{extra:?}: {e}");
        }
        let e = Spec::parse("envs = []\nalgos = [\"soap\"]\nseeds = [1]\n").unwrap_err();
        assert!(e.contains("envs is empty"), "{e}");
        let e = Spec::parse("envs = [\"a\"]\nalgos = [\"soap\"]\nseeds = [1, 1]\n").unwrap_err();
        assert!(e.contains("twice"), "{e}");
    }
}
