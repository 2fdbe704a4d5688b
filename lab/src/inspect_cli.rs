//! `learner inspect --run-dir DIR`: what each option of a run's checkpoint does at each
//! observation (docs/results/soap-seed-search.md, "Why seeds miss"). Prints, for the most visited observations, every
//! option's
//! action probabilities π_θ(a|s,z), its value V(s,z), how often ζ holds it on arrival (overall
//! and by the episode's first observation, the cue of a memory task) and the option transition
//! Ψ the taken actions produced; writes the whole table to `DIR/inspect.json`.
use crate::cli::InspectArgs;
use anyhow::{Context, Result};
use serde_json::json;
use soap_common::acting::{option_table, OptionTable};
use soap_train::played::{load_policy, Checkpointed};
use std::fmt::Write as _;

/// Inspects the checkpoint in `args.run_dir`.
pub fn run(args: &InspectArgs) -> Result<()> {
    let Checkpointed {
        config,
        policy,
        normalizer,
        ..
    } = load_policy(&args.run_dir)?;
    let table = option_table(
        &config.env,
        &policy,
        normalizer.as_ref(),
        args.episodes as usize,
        args.seed,
        args.deterministic,
    )
    .context("inspection")?;
    let returns: Vec<f64> = table.episodes.iter().map(|e| e.ret).collect();
    let n = returns.len().max(1) as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let report = json!({
        "env": config.env, "algo": config.algo.to_string(), "seed": args.seed,
        "episodes": returns.len(), "return_mean": mean, "returns": returns, "table": table,
    });
    soap_train::run_file::write_atomic(
        &args.run_dir.join("inspect.json"),
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    let how = if args.deterministic { "argmax" } else { "sampled" };
    println!(
        "{} {}: {} episodes ({how} actions), return {mean:.4}",
        config.algo,
        config.env,
        returns.len()
    );
    print!("{}", render(&table, args.top));
    Ok(())
}

/// First observations whose ζ split is printed per observation (all are in inspect.json): a
/// memory task has a few cues, an env with random starts many.
const GROUPS_SHOWN: usize = 8;

/// The text report of the `top` most visited observations.
pub fn render(table: &OptionTable, top: usize) -> String {
    let (n, a_len) = (table.n_options, table.n_actions);
    let total: u64 = table.rows.iter().map(|r| r.visits).sum::<u64>() + table.untabulated_visits;
    let mut s = String::new();
    let order = table.by_visits();
    for &i in order.iter().take(top) {
        let row = &table.rows[i];
        let share = row.visits as f64 / total.max(1) as f64;
        let _ = writeln!(
            s,
            "\nobs #{i} {} — {} visits ({:.1}%)",
            short(&row.obs),
            row.visits,
            100.0 * share
        );
        let actions: String = (0..a_len).map(|a| format!(" a{a:<5}")).collect();
        let to: String = (0..n).map(|z| format!(" →z{z:<3}")).collect();
        let _ = writeln!(s, "  option  ζ arrive  V(s,z)  π(a|s,z):{actions}  Ψ[z,·]:{to}");
        for z in 0..n {
            let pi: String = row.pi[z * a_len..(z + 1) * a_len]
                .iter()
                .map(|p| format!(" {p:<6.3}"))
                .collect();
            let psi: String = row.psi[z * n..(z + 1) * n]
                .iter()
                .map(|p| format!(" {p:<5.2}"))
                .collect();
            let _ = writeln!(
                s,
                "  z{z:<5}  {:<8.3}  {:<6.3}  {:9}{pi}  {:7}{psi}",
                row.zeta[z], row.values[z], "", ""
            );
        }
        if row.zeta_by_first.len() > 1 {
            let _ = writeln!(s, "  ζ on arrival by the episode's first observation:");
            for g in row.zeta_by_first.iter().take(GROUPS_SHOWN) {
                let zeta: String = g.zeta.iter().map(|p| format!(" {p:.3}")).collect();
                let _ = writeln!(s, "    first obs #{} ({} visits):{zeta}", g.first, g.visits);
            }
        }
    }
    if order.len() > top {
        let _ = writeln!(s, "\n({} more observations in inspect.json)", order.len() - top);
    }
    if table.untabulated_visits > 0 {
        let _ = writeln!(
            s,
            "({} visits to observations past the first {} were not tabulated)",
            table.untabulated_visits,
            soap_common::acting::MAX_OBSERVATIONS
        );
    }
    s
}

/// An observation for a heading: its values, the first eight of a longer one.
fn short(obs: &[f32]) -> String {
    let shown: Vec<String> = obs.iter().take(8).map(|x| format!("{x}")).collect();
    let more = if obs.len() > 8 { ", …" } else { "" };
    format!("[{}{more}]", shown.join(", "))
}
