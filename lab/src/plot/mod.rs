//! Learning-curve figures (`learner plot RUN_DIR... --out FILE.png`, and one per env from
//! every sweep): each run's `progress.csv` (env steps, `ep_return_mean`) grouped by series —
//! the algorithm, or a sweep cell's label — and drawn as the paper draws its curves ([`band`],
//! [`chart`]). Which env and algorithm a run is comes from its `config.toml`.
pub mod band;
pub mod chart;
pub mod font;

use crate::cli::PlotArgs;
use anyhow::Result;
use soap_common::config::TrainConfig;
use std::path::Path;

/// One run's `(env_steps, ep_return_mean)` rows.
pub type Curve = Vec<(f64, f64)>;
/// A series of the figure: its legend label and its seeds' curves.
pub type Group = (String, Vec<Curve>);

/// Grid points of a resampled curve at most (a 1000-pixel-wide figure shows no more).
pub const POINTS: usize = 400;

/// Why `learner plot` could not draw.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// A run directory the user named is not a run (exit code 2).
    #[error("{0}")]
    Input(String),
    /// Drawing or writing the PNG failed.
    #[error(transparent)]
    Draw(#[from] anyhow::Error),
}

/// One run's learning curve.
#[derive(Clone, Debug)]
pub struct RunCurve {
    /// Environment id.
    pub env: String,
    /// Algorithm id.
    pub algo: String,
    /// `(env_steps, ep_return_mean)` per update.
    pub points: Curve,
}

/// Reads `dir/config.toml` and `dir/progress.csv`.
pub fn load_run(dir: &Path) -> Result<RunCurve, String> {
    let config_path = dir.join("config.toml");
    let text = std::fs::read_to_string(&config_path).map_err(|e| {
        format!(
            "{} is not a run directory: cannot read {}: {e}",
            dir.display(),
            config_path.display()
        )
    })?;
    let config: TrainConfig =
        toml::from_str(&text).map_err(|e| format!("malformed {}: {}", config_path.display(), e.message()))?;
    let rows = soap_train::progress::read(&dir.join("progress.csv")).map_err(|e| format!("{e:#}"))?;
    Ok(RunCurve {
        env: config.env,
        algo: config.algo.to_string(),
        points: rows.iter().map(|r| (r.env_steps as f64, r.ep_return_mean)).collect(),
    })
}

/// Draws `groups` (label → its seeds' curves) into `path`; a group whose curves share no
/// range (or have no finished episode) is left out with a warning.
pub fn figure(path: &Path, title: &str, groups: &[Group], size: (u32, u32)) -> Result<()> {
    let mut series = Vec::new();
    for (label, curves) in groups {
        match band::band(curves, POINTS) {
            Some(band) => series.push(chart::Series {
                label: label.clone(),
                band,
            }),
            None => tracing::warn!(
                "{title}: {label} left out of {}: a run has no finished episode or the runs share no env steps",
                path.display()
            ),
        }
    }
    chart::draw(path, title, &series, size)
}

/// `learner plot`: the runs grouped by algorithm, titled by their env ids.
pub fn run(args: &PlotArgs) -> Result<(), PlotError> {
    let mut runs = Vec::new();
    for dir in &args.run_dirs {
        runs.push(load_run(dir).map_err(PlotError::Input)?);
    }
    let mut envs: Vec<String> = Vec::new();
    let mut groups: Vec<Group> = Vec::new();
    for run in runs {
        if !envs.contains(&run.env) {
            envs.push(run.env.clone());
        }
        match groups.iter_mut().find(|(label, _)| *label == run.algo) {
            Some((_, curves)) => curves.push(run.points),
            None => groups.push((run.algo, vec![run.points])),
        }
    }
    let title = args.title.clone().unwrap_or_else(|| envs.join(", "));
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .map_err(|e| PlotError::Input(format!("cannot create {}: {e}", parent.display())))?;
    }
    figure(&args.out, &title, &groups, (args.width, args.height))?;
    println!("wrote {}", args.out.display());
    Ok(())
}
