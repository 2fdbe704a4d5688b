//! The sweep's results table, `DIR/table.csv` and `DIR/table.md`: one row per cell (env, algo,
//! grid values) with each seed's final return (`summary.json`'s `final_return_mean`, SB3's
//! `ep_rew_mean` at the end), their mean ± std, the success count where the task has a
//! threshold ([`super::paper::threshold`]) and the paper's number ([`super::paper`]).
use super::grid::Plan;
use super::paper::{paper_result, threshold, PaperResult, Threshold};
use super::state::finished_summary;
use anyhow::{Context, Result};
use soap_common::config::{Algo, TrainConfig};
use soap_common::loss::PpocVariant;
use soap_envs::gym::gym_id;
use soap_envs::mujoco::MujocoTask;
use std::path::Path;

/// One row of the table.
#[derive(Clone, Debug, PartialEq)]
pub struct TableRow {
    /// Environment id.
    pub env: String,
    /// Algorithm id.
    pub algo: String,
    /// The cell's grid values, as TOML, in the plan's key order.
    pub grid: Vec<String>,
    /// The runs' budget.
    pub steps: u64,
    /// Final return per seed (plan order); `None` for a run that has not finished (or
    /// finished no episode).
    pub returns: Vec<Option<f64>>,
    /// Mean and population standard deviation of the returns there are.
    pub mean_std: Option<(f64, f64)>,
    /// Seeds at or above the task's threshold, of those with a return.
    pub success: Option<(usize, usize)>,
    /// The paper's figure for this env and algo.
    pub paper: Option<PaperResult>,
    /// Mean wall-clock seconds of the finished runs.
    pub wall_s: Option<f64>,
}

/// The rows of `plan`'s table, from the summaries of its finished runs.
pub fn rows(plan: &Plan) -> Vec<TableRow> {
    plan.cells
        .iter()
        .enumerate()
        .map(|(index, cell)| {
            let runs: Vec<_> = plan.runs.iter().filter(|r| r.cell == index).collect();
            let summaries: Vec<_> = runs.iter().map(|r| finished_summary(r)).collect();
            let returns: Vec<Option<f64>> = summaries
                .iter()
                .map(|s| s.as_ref().and_then(|s| s.final_return_mean))
                .collect();
            let have: Vec<f64> = returns.iter().flatten().copied().collect();
            let walls: Vec<f64> = summaries.iter().flatten().map(|s| s.wall_s).collect();
            let (algo, paper) = match runs.first() {
                Some(run) => labelled(&run.config, &cell.algo),
                None => (cell.algo.clone(), paper_result(&cell.env, &cell.algo)),
            };
            TableRow {
                env: cell.env.clone(),
                algo,
                grid: cell.grid.iter().map(|(_, v)| v.to_string()).collect(),
                steps: runs.first().map_or(0, |r| r.config.total_steps),
                mean_std: mean_std(&have),
                success: threshold(&cell.env)
                    .map(|t| (have.iter().filter(|&&r| r >= t.min_return).count(), have.len())),
                paper,
                wall_s: mean_std(&walls).map(|(m, _)| m),
                returns,
            }
        })
        .collect()
}

/// Mean and population standard deviation (numpy's default, defined for one seed too).
pub fn mean_std(xs: &[f64]) -> Option<(f64, f64)> {
    if xs.is_empty() {
        return None;
    }
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    Some((mean, var.sqrt()))
}

/// Writes `out/table.csv` and `out/table.md`.
pub fn write(plan: &Plan, out: &Path) -> Result<()> {
    let rows = rows(plan);
    write_csv(plan, &rows, &out.join("table.csv"))?;
    let md = markdown(plan, &rows);
    std::fs::write(out.join("table.md"), md).with_context(|| format!("cannot write {}", out.join("table.md").display()))
}

/// The column names shared by both files (the markdown joins mean and std).
fn header(plan: &Plan) -> Vec<String> {
    let mut h: Vec<String> = vec!["env".into(), "algo".into()];
    h.extend(plan.grid_keys.iter().cloned());
    h.push("steps".into());
    h.extend(plan.seeds.iter().map(|s| format!("s{s}")));
    h
}

fn write_csv(plan: &Plan, rows: &[TableRow], path: &Path) -> Result<()> {
    let mut w = csv::Writer::from_path(path).with_context(|| format!("cannot write {}", path.display()))?;
    let mut h = header(plan);
    h.extend(
        ["mean", "std", "successes", "seeds", "paper", "paper_steps", "wall_s"]
            .iter()
            .map(|s| s.to_string()),
    );
    w.write_record(&h)?;
    let opt = |x: Option<f64>| x.map_or(String::new(), |x| x.to_string());
    for row in rows {
        let mut rec: Vec<String> = vec![row.env.clone(), row.algo.clone()];
        rec.extend(row.grid.iter().cloned());
        rec.push(row.steps.to_string());
        rec.extend(row.returns.iter().map(|&r| opt(r)));
        rec.push(opt(row.mean_std.map(|m| m.0)));
        rec.push(opt(row.mean_std.map(|m| m.1)));
        rec.push(row.success.map_or(String::new(), |s| s.0.to_string()));
        rec.push(row.returns.iter().flatten().count().to_string());
        rec.push(opt(row.paper.map(|p| p.mean_return)));
        rec.push(row.paper.map_or(String::new(), |p| p.steps.to_string()));
        rec.push(opt(row.wall_s));
        w.write_record(&rec)?;
    }
    w.flush().with_context(|| format!("cannot write {}", path.display()))
}

/// The table as markdown, with notes on where the numbers come from.
pub fn markdown(plan: &Plan, rows: &[TableRow]) -> String {
    let mut h = header(plan);
    h.extend(
        ["mean ± std", "success", "paper", "wall s"]
            .iter()
            .map(|s| s.to_string()),
    );
    let mut md = format!("| {} |\n|{}\n", h.join(" | "), " --- |".repeat(h.len()));
    for row in rows {
        let mut cols: Vec<String> = vec![row.env.clone(), row.algo.clone()];
        cols.extend(row.grid.iter().cloned());
        cols.push(row.steps.to_string());
        cols.extend(row.returns.iter().map(|r| r.map_or("–".into(), num)));
        cols.push(
            row.mean_std
                .map_or("–".into(), |(m, s)| format!("{} ± {}", num(m), num_as(s, m))),
        );
        cols.push(row.success.map_or(String::new(), |(k, n)| format!("{k}/{n}")));
        cols.push(row.paper.map_or("–".into(), |p| {
            if p.steps == row.steps {
                num(p.mean_return)
            } else {
                format!("{} (at {} steps)", num(p.mean_return), p.steps)
            }
        }));
        cols.push(row.wall_s.map_or("–".into(), |w| format!("{w:.0}")));
        md.push_str(&format!("| {} |\n", cols.join(" | ")));
    }
    md.push_str(
        "\nReturns: each run's `final_return_mean` (mean training return of its last 100 episodes, \
         SB3's `ep_rew_mean`) at the end of the budget; mean ± population std over the seeds that \
         finished (– = not finished). paper: Ishida & Henriques, SOAP-RL (TMLR 2024), appendix \
         table, mean over the paper's seeds (experiments/paper_results.csv). wall s: mean wall-clock \
         seconds per run.\n",
    );
    let mut sources: Vec<Threshold> = Vec::new();
    for row in rows {
        if let Some(t) = threshold(&row.env) {
            if !sources.contains(&t) {
                sources.push(t);
            }
        }
    }
    for t in sources {
        md.push_str(&format!("Success: {}.\n", t.source));
    }
    let mujoco = |env: &str| MujocoTask::from_id(gym_id(env).unwrap_or(env)).is_some();
    if rows.iter().any(|row| mujoco(&row.env) && row.paper.is_some()) {
        md.push_str(
            "MuJoCo: ours are gymnasium's v5 tasks on MuJoCo 3 over the seeds shown; the paper's numbers \
             are the v3 tasks (Reacher v2) on mujoco-py, mean over 3 seeds.\n",
        );
    }
    md
}

/// A cell's algorithm label and the paper's number beside it: this project's PPOC variant is
/// named as such and never stands beside the paper's PPOC figure, which the authors' form
/// (`--algo ppoc`'s default) reproduces.
fn labelled(config: &TrainConfig, algo: &str) -> (String, Option<PaperResult>) {
    if config.algo == Algo::Ppoc && config.options.ppoc_variant == PpocVariant::SoapRl {
        return (format!("{algo} (soap-rl variant)"), None);
    }
    (algo.to_string(), paper_result(&config.env, algo))
}

/// A return printed to the precision its size needs: 0.93, 27.4, 4962.
fn num(x: f64) -> String {
    num_as(x, x)
}

/// `x` with the decimals a number the size of `like` gets (a std as precise as its mean).
fn num_as(x: f64, like: f64) -> String {
    let decimals = match like.abs() {
        a if a < 10.0 => 3,
        a if a < 1000.0 => 1,
        _ => 0,
    };
    format!("{x:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_population_std() {
        let (m, s) = mean_std(&[1.0, 0.0, 1.0, 0.0]).unwrap();
        assert_eq!((m, s), (0.5, 0.5));
        assert_eq!(mean_std(&[3.0]), Some((3.0, 0.0)));
        assert_eq!(mean_std(&[]), None);
        assert_eq!(num(0.9312), "0.931");
        assert_eq!(num(-27.44), "-27.4");
        assert_eq!(num(4962.48), "4962");
        assert_eq!(num_as(0.0, 500.0), "0.0");
    }

    #[test]
    fn the_soap_rl_ppoc_variant_is_labelled_and_has_no_paper_number() {
        let mut config = soap_common::config::ConfigLayers::new()
            .flag("env", "corridor-l3")
            .flag("algo", "ppoc")
            .build()
            .unwrap();
        let (label, paper) = labelled(&config, "ppoc");
        assert_eq!((label.as_str(), paper.map(|p| p.mean_return)), ("ppoc", Some(0.76)));
        config.options.ppoc_variant = PpocVariant::SoapRl;
        assert_eq!(labelled(&config, "ppoc"), ("ppoc (soap-rl variant)".to_string(), None));
    }
}
