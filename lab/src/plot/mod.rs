//! Learning-curve figures (`learner plot RUN_DIR... --out FILE.png`, and one per env from
//! every sweep): each run's `progress.csv` (env steps, `ep_return_mean`) grouped by series —
//! the algorithm, or a sweep cell's label — and drawn as the paper draws its curves ([`band`],
//! [`chart`]). Which env and algorithm a run is comes from its `config.toml`. With `--eval`
//! the curves are the runs' evaluations during training instead (`eval.csv`: `mean_reward`, its
//! band reaching from the lowest mean − std to the highest mean + std over the seeds).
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
    /// `(env_steps, ep_return_mean)` per update, or `(env_steps, mean_reward)` per evaluation.
    pub points: Curve,
    /// Each evaluation's `std_reward`, one per point; empty for a training curve.
    pub std: Vec<f64>,
}

/// Reads `dir/config.toml` and `dir/progress.csv`.
pub fn load_run(dir: &Path) -> Result<RunCurve, String> {
    let config = load_config(dir)?;
    let rows = soap_train::progress::read(&dir.join("progress.csv")).map_err(|e| format!("{e:#}"))?;
    Ok(RunCurve {
        env: config.env,
        algo: config.algo.to_string(),
        points: rows.iter().map(|r| (r.env_steps as f64, r.ep_return_mean)).collect(),
        std: Vec::new(),
    })
}

/// Reads `dir/config.toml` and `dir/eval.csv` (a run trained with `--eval-every`).
pub fn load_eval(dir: &Path) -> Result<RunCurve, String> {
    use soap_train::evaluation::{EvalRow, FILE, HEADER};
    let config = load_config(dir)?;
    let path = dir.join(FILE);
    if !path.exists() {
        return Err(format!(
            "{} has no {FILE}: evaluations are written by a run trained with --eval-every",
            dir.display()
        ));
    }
    let rows: Vec<EvalRow> = soap_train::progress::read_rows(&path, &HEADER).map_err(|e| format!("{e:#}"))?;
    Ok(RunCurve {
        env: config.env,
        algo: config.algo.to_string(),
        points: rows.iter().map(|r| (r.env_steps as f64, r.mean_reward)).collect(),
        std: rows.iter().map(|r| r.std_reward).collect(),
    })
}

/// Reads `dir/config.toml`, the run's config.
fn load_config(dir: &Path) -> Result<TrainConfig, String> {
    let config_path = dir.join("config.toml");
    let text = std::fs::read_to_string(&config_path).map_err(|e| {
        format!(
            "{} is not a run directory: cannot read {}: {e}",
            dir.display(),
            config_path.display()
        )
    })?;
    toml::from_str(&text).map_err(|e| format!("malformed {}: {}", config_path.display(), e.message()))
}

/// Draws `groups` (label → its seeds' curves) into `path`; a group whose curves share no
/// range (or have no finished episode) is left out with a warning.
pub fn figure(path: &Path, title: &str, groups: &[Group], size: (u32, u32)) -> Result<()> {
    let bands = groups
        .iter()
        .map(|(label, curves)| (label.clone(), band::band(curves, POINTS)))
        .collect();
    draw_bands(path, title, chart::TRAINING_Y, bands, size)
}

/// Draws each labelled band (`None`: left out with a warning) into `path`, `y_desc` naming the
/// y axis.
fn draw_bands(
    path: &Path,
    title: &str,
    y_desc: &str,
    bands: Vec<(String, Option<band::Band>)>,
    size: (u32, u32),
) -> Result<()> {
    let mut series = Vec::new();
    for (label, band) in bands {
        match band {
            Some(band) => series.push(chart::Series { label, band }),
            None => tracing::warn!(
                "{title}: {label} left out of {}: a run has no finished episode or the runs share no env steps",
                path.display()
            ),
        }
    }
    chart::draw(path, title, y_desc, &series, size)
}

/// `learner plot`: the runs grouped by algorithm, titled by their env ids.
pub fn run(args: &PlotArgs) -> Result<(), PlotError> {
    let mut runs = Vec::new();
    for dir in &args.run_dirs {
        let run = if args.eval { load_eval(dir) } else { load_run(dir) };
        runs.push(run.map_err(PlotError::Input)?);
    }
    let mut envs: Vec<String> = Vec::new();
    let mut groups: Vec<(String, Vec<RunCurve>)> = Vec::new();
    for run in runs {
        if !envs.contains(&run.env) {
            envs.push(run.env.clone());
        }
        match groups.iter_mut().find(|(label, _)| *label == run.algo) {
            Some((_, curves)) => curves.push(run),
            None => groups.push((run.algo.clone(), vec![run])),
        }
    }
    let title = args.title.clone().unwrap_or_else(|| envs.join(", "));
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .map_err(|e| PlotError::Input(format!("cannot create {}: {e}", parent.display())))?;
    }
    let size = (args.width, args.height);
    if args.eval {
        let bands = groups
            .into_iter()
            .map(|(label, runs)| {
                let curves: Vec<Vec<(f64, f64, f64)>> = runs
                    .iter()
                    .map(|r| r.points.iter().zip(&r.std).map(|(&(x, m), &s)| (x, m, s)).collect())
                    .collect();
                (label, band::with_spread(&curves, POINTS))
            })
            .collect();
        draw_bands(&args.out, &title, chart::EVAL_Y, bands, size)?;
    } else {
        let groups: Vec<Group> = groups
            .into_iter()
            .map(|(label, runs)| (label, runs.into_iter().map(|r| r.points).collect()))
            .collect();
        figure(&args.out, &title, &groups, size)?;
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
