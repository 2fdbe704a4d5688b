//! Wall time of whole in-process training runs, the candle backend against the fast one in
//! the same process, one after the other (ARCHITECTURE.md, "The fast learner"): SOAP for 100k env steps on
//! corridor-l20 and CartPole-v1 (`TRAIN_WALL_STEPS` changes the budget), seed 1, the fast path
//! on every available core. Prints one line per run and the candle/fast ratio per env.
//!
//! `RAYON_NUM_THREADS=1 cargo bench -p soap-train --bench train_wall`
use std::time::Instant;

use soap_common::config::ConfigLayers;
use soap_train::engine::{default_threads, Backend};
use soap_train::run::{run, Acting, RunOptions};

fn main() -> anyhow::Result<()> {
    let steps: i64 = std::env::var("TRAIN_WALL_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let threads = default_threads();
    let scratch = std::env::temp_dir().join(format!("soap-train-wall-{}", std::process::id()));
    println!("SOAP, {steps} env steps, seed 1, fast backend on {threads} threads");
    for env in ["corridor-l20", "CartPole-v1"] {
        let config = ConfigLayers::new()
            .flag("env", env)
            .flag("algo", "soap")
            .flag("seed", 1i64)
            .flag("total_steps", steps)
            .build()?;
        let mut walls = Vec::new();
        for backend in [Backend::Candle, Backend::Fast] {
            let opts = RunOptions {
                run_dir: scratch.join(format!("{env}-{backend}")),
                resume: false,
                stop_at: None,
                checkpoint_every: 0,
                quiet: true,
                backend,
                threads,
                acting_lanes: threads,
                device: Default::default(),
                eval: None,
            };
            let started = Instant::now();
            let summary = run(&config, &opts, &Acting::InProcess)?;
            let wall = started.elapsed().as_secs_f64();
            println!(
                "{env:<13} {backend:<6} {wall:7.2} s  final_return_mean {:?}",
                summary.final_return_mean
            );
            walls.push(wall);
        }
        println!("{env:<13} candle/fast wall ratio {:.2}", walls[0] / walls[1]);
    }
    std::fs::remove_dir_all(&scratch).ok();
    Ok(())
}
