//! `learner sweep SPEC.toml --jobs N --out DIR`: a grid of training runs (env × algo × seed ×
//! any config key), each its own `learner` process, then the grid's table and figures
//! (ARCHITECTURE.md, "Sweeps, tables and figures").
//!
//! - [`spec`]: the spec file; [`grid`]: its runs and their configs;
//! - [`state`]: what a run directory already holds (done, resumable, fresh);
//! - [`runner`]: the child processes, `jobs` at a time, signals; [`progress`]: the one line;
//! - [`table`], [`paper`]: `table.md` / `table.csv` with the paper's numbers beside ours;
//! - figures: one PNG per env through [`crate::plot`].
//!
//! Layout of DIR: `runs/NAME/` (each run's dir, with `learner.log`), `table.md`, `table.csv`,
//! `ENV.png` (the env id as a file name: `gym:ID` → `gym_ID.png`).
pub mod grid;
pub mod paper;
pub mod progress;
pub mod runner;
pub mod spec;
pub mod state;
pub mod table;

use crate::cli::SweepArgs;
use anyhow::Context;
use grid::Plan;
use runner::Outcome;
use spec::{Spec, SpecError};
use std::path::Path;

/// Why a sweep could not run at all.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The spec is wrong (exit code 2).
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// Anything else (exit code 1).
    #[error(transparent)]
    Other(#[from] anyhow::Error),
}

/// Runs the sweep `args` names; returns how its runs ended (failures are reported in it, not as
/// an error, so the table and figures are written either way).
pub fn run(args: &SweepArgs) -> Result<Outcome, SweepError> {
    let spec = Spec::load(&args.spec)?;
    let plan = Plan::new(&spec, &args.spec, &args.out)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    tracing::info!(
        "[sweep] {}: {} runs ({} cells × {} seeds), {} at a time, into {}",
        args.spec.display(),
        plan.runs.len(),
        plan.cells.len(),
        plan.seeds.len(),
        jobs,
        args.out.display()
    );
    let outcome = runner::run_all(&plan, jobs, args.quiet)?;
    table::write(&plan, &args.out)?;
    figures(&plan, &args.out)?;
    if !args.quiet {
        print!("{}", table::markdown(&plan, &table::rows(&plan)));
    }
    println!(
        "sweep: table in {}, figures in {}",
        args.out.join("table.md").display(),
        args.out.display()
    );
    Ok(outcome)
}

/// One PNG per env: each cell's finished seeds as one band, labelled by algo and grid values.
fn figures(plan: &Plan, out: &Path) -> anyhow::Result<()> {
    let mut envs: Vec<&str> = Vec::new();
    for cell in &plan.cells {
        if !envs.contains(&cell.env.as_str()) {
            envs.push(&cell.env);
        }
    }
    for env in envs {
        let mut groups = Vec::new();
        for (index, cell) in plan.cells.iter().enumerate().filter(|(_, c)| c.env == env) {
            let curves: Vec<crate::plot::Curve> = plan
                .runs
                .iter()
                .filter(|r| r.cell == index && state::finished_summary(r).is_some())
                .filter_map(|r| crate::plot::load_run(&r.dir).ok().map(|c| c.points))
                .collect();
            if !curves.is_empty() {
                groups.push((cell.label(), curves));
            }
        }
        if groups.is_empty() {
            continue;
        }
        let path = out.join(format!("{}.png", grid::sanitize(env)));
        crate::plot::figure(&path, env, &groups, (1000, 620))?;
    }
    Ok(())
}
