//! A spec expanded into its runs: cells (env × algo × each combination of the `[grid]` values)
//! times seeds. Each run's config is built by the learner's own command line code from the
//! very arguments its child process will get, so what is planned here (and compared with a run
//! directory's `config.toml` on a re-run) is what the child trains.
use super::spec::{one_line, Spec, SpecError};
use clap::Parser;
use soap_common::config::TrainConfig;
use soap_train::cli::TrainArgs;
use std::path::{Path, PathBuf};
use toml::Value;

/// One row of the table: an env, an algorithm and one value per grid key.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// Environment id.
    pub env: String,
    /// Algorithm id.
    pub algo: String,
    /// `(key, value)` per grid key, in the plan's key order.
    pub grid: Vec<(String, Value)>,
}

impl Cell {
    /// The cell's name in file and run names: `ENV-ALGO[-key=value...]`.
    pub fn name(&self) -> String {
        let mut name = format!("{}-{}", self.env, self.algo);
        for (key, value) in &self.grid {
            name.push_str(&format!("-{key}={}", plain(value)));
        }
        sanitize(&name)
    }

    /// The legend label of the cell's curve: the algorithm and its grid values.
    pub fn label(&self) -> String {
        let mut label = self.algo.clone();
        for (key, value) in &self.grid {
            label.push_str(&format!(" {key}={}", plain(value)));
        }
        label
    }
}

/// One training run of the sweep.
#[derive(Clone, Debug)]
pub struct PlannedRun {
    /// `CELL-sSEED`, also the run directory's name.
    pub name: String,
    /// `OUT/runs/NAME`.
    pub dir: PathBuf,
    /// Index into [`Plan::cells`].
    pub cell: usize,
    /// Seed.
    pub seed: u64,
    /// The config the child trains.
    pub config: TrainConfig,
    /// The child's arguments for a fresh start (before `--run-dir`).
    pub args: Vec<String>,
}

/// Every run of a spec, in order: env, algo, grid values, seed.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The grid keys (table columns between algo and the returns).
    pub grid_keys: Vec<String>,
    /// The seeds, in the spec's order (the table's per-seed columns).
    pub seeds: Vec<u64>,
    /// Table rows.
    pub cells: Vec<Cell>,
    /// Runs, `seeds.len()` per cell.
    pub runs: Vec<PlannedRun>,
}

impl Plan {
    /// Expands `spec` into runs under `out/runs/`; a config any run cannot have (unknown env or
    /// algo, a key the config does not know, a bad value) is a [`SpecError`].
    pub fn new(spec: &Spec, spec_path: &Path, out: &Path) -> Result<Self, SpecError> {
        let grid_keys: Vec<String> = spec.grid.keys().cloned().collect();
        let mut combos: Vec<Vec<(String, Value)>> = vec![Vec::new()];
        for (key, values) in &spec.grid {
            combos = combos
                .into_iter()
                .flat_map(|combo| {
                    values.iter().map(move |v| {
                        let mut next = combo.clone();
                        next.push((key.clone(), v.clone()));
                        next
                    })
                })
                .collect();
        }
        let mut cells = Vec::new();
        for env in &spec.envs {
            for algo in &spec.algos {
                for combo in &combos {
                    cells.push(Cell {
                        env: env.clone(),
                        algo: algo.clone(),
                        grid: combo.clone(),
                    });
                }
            }
        }
        let mut runs = Vec::new();
        for (index, cell) in cells.iter().enumerate() {
            for &seed in &spec.seeds {
                let name = format!("{}-s{seed}", cell.name());
                let args = child_args(spec, cell, seed);
                let config = planned_config(&args).map_err(|msg| SpecError {
                    path: spec_path.to_path_buf(),
                    msg: format!("run {name}: {msg}"),
                })?;
                runs.push(PlannedRun {
                    dir: out.join("runs").join(&name),
                    name,
                    cell: index,
                    seed,
                    config,
                    args,
                });
            }
        }
        Ok(Self {
            grid_keys,
            seeds: spec.seeds.clone(),
            cells,
            runs,
        })
    }
}

/// `--env E --algo A --seed S [--total-steps N] [--config FILE] --set k=v...` for one run
/// (the learner layers `--set` over `--config`, so the spec's keys win over its config file's).
fn child_args(spec: &Spec, cell: &Cell, seed: u64) -> Vec<String> {
    let mut args: Vec<String> = vec![
        "--env".into(),
        cell.env.clone(),
        "--algo".into(),
        cell.algo.clone(),
        "--seed".into(),
        seed.to_string(),
    ];
    if let Some(n) = spec.total_steps {
        args.extend(["--total-steps".into(), n.to_string()]);
    }
    if let Some(config) = &spec.config {
        args.extend(["--config".into(), config.display().to_string()]);
    }
    let sets = spec.set.iter().chain(cell.grid.iter().map(|(k, v)| (k, v)));
    for (key, value) in sets {
        // TOML's own spelling of the value (strings quoted), which `--set` parses back as TOML.
        args.extend(["--set".into(), format!("{key}={value}")]);
    }
    args
}

/// The config `learner ARGS` would train, planned without running any Python (a `gym:` id is
/// checked by its run).
fn planned_config(args: &[String]) -> Result<TrainConfig, String> {
    let cli = TrainArgs::try_parse_from(std::iter::once("learner").chain(args.iter().map(String::as_str)))
        .map_err(|e| one_line(&e.to_string()))?;
    cli.planned_config().map_err(|e| e.to_string())
}

/// A value as a word: strings without their quotes.
fn plain(value: &Value) -> String {
    match value {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Keeps names portable file names: anything but letters, digits and `._=-` becomes `_`
/// (`gym:ID` → `gym_ID`, as the run directories and shm service names spell it).
pub(crate) fn sanitize(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._=-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_crosses_envs_algos_grid_values_and_seeds() {
        let spec = Spec::parse(
            "envs = [\"corridor-l3\", \"corridor-l10\"]\nalgos = [\"soap\", \"ppo\"]\nseeds = [1, 2]\n\
             [set]\n\"ppo.n_steps\" = 32\n[grid]\n\"ppo.n_epochs\" = [4, 10]\n\"ppo.learning_rate\" = [\"lin_3e-4\", 1e-3]\n",
        )
        .unwrap();
        let plan = Plan::new(&spec, Path::new("s.toml"), Path::new("out")).unwrap();
        assert_eq!(plan.cells.len(), 2 * 2 * 2 * 2);
        assert_eq!(plan.runs.len(), 32);
        let first = &plan.runs[0];
        assert_eq!(
            first.name,
            "corridor-l3-soap-ppo.learning_rate=lin_3e-4-ppo.n_epochs=4-s1"
        );
        assert_eq!(first.dir, Path::new("out/runs").join(&first.name));
        assert_eq!(first.config.ppo.n_steps, 32);
        assert_eq!(first.config.ppo.n_epochs, 4);
        assert_eq!(
            first.config.total_steps, 8_000,
            "the paper's budget when the spec gives none"
        );
        assert_eq!(plan.runs[31].config.env, "corridor-l10");
        assert_eq!(plan.runs[31].config.ppo.n_epochs, 10);
    }

    /// A spec that names the shipped preset trains the preset's keys, under its own `[set]`.
    #[test]
    fn a_spec_config_layers_under_set_and_grid() {
        let mut spec =
            Spec::parse("envs = [\"corridor-l20\"]\nalgos = [\"soap\"]\nseeds = [1]\n[set]\n\"ppo.n_epochs\" = 7\n")
                .unwrap();
        spec.config = Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/presets/soap-robust.toml"));
        let run = &Plan::new(&spec, Path::new("s.toml"), Path::new("out")).unwrap().runs[0];
        let p = &run.config.ppo;
        assert_eq!(
            (p.n_envs, p.batch_size, p.n_epochs),
            (2, 64, 7),
            "preset keys, [set] on top"
        );
        assert_eq!(p.ent_coef, 0.003);
    }

    #[test]
    fn a_config_no_run_can_have_is_a_spec_error() {
        for (text, needle) in [
            (
                "envs = [\"nowhere-v0\"]\nalgos = [\"soap\"]\nseeds = [1]\n",
                "nowhere-v0",
            ),
            ("envs = [\"corridor-l3\"]\nalgos = [\"sarsa\"]\nseeds = [1]\n", "sarsa"),
            (
                "envs = [\"corridor-l3\"]\nalgos = [\"soap\"]\nseeds = [1]\n[grid]\n\"ppo.n_epoch\" = [1]\n",
                "n_epoch",
            ),
        ] {
            let spec = Spec::parse(text).unwrap();
            let e = Plan::new(&spec, Path::new("s.toml"), Path::new("out")).unwrap_err();
            let msg = e.to_string();
            assert!(msg.contains(needle) && !msg.contains('\n'), "{msg}");
        }
    }
}
