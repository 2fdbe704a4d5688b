//! The paper's published results (experiments/paper_results.csv, compiled in) and each task's
//! success threshold: what a sweep table prints beside our numbers.

use soap_envs::gym::gym_id;

/// The paper's appendix results table, transcribed (see the file's header).
const PAPER_RESULTS: &str = include_str!("../../../experiments/paper_results.csv");

/// The paper's figure for one env and algorithm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PaperResult {
    /// Final return, mean over the paper's seeds.
    pub mean_return: f64,
    /// The paper's training budget for the env.
    pub steps: u64,
}

/// The paper's result for `env` (our id) and `algo` (soap, ppoem, ppo, ppo-lstm), if it reports one.
pub fn paper_result(env: &str, algo: &str) -> Option<PaperResult> {
    let name = paper_env_name(env)?;
    let column = match algo {
        "soap" => "SOAP",
        "ppoem" => "PPOEM",
        "ppo" => "PPO",
        "ppoc" => "PPOC",
        "dac" => "DAC",
        "ppo-lstm" => "PPO-LSTM",
        _ => return None,
    };
    let mut reader = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .from_reader(PAPER_RESULTS.as_bytes());
    let headers = reader.headers().ok()?.clone();
    let column_of = |name: &str| headers.iter().position(|h| h == name);
    let (env_col, steps_col, algo_col) = (column_of("environment")?, column_of("steps")?, column_of(column)?);
    reader.records().filter_map(Result::ok).find_map(|record| {
        if record.get(env_col)? != name {
            return None;
        }
        Some(PaperResult {
            mean_return: record.get(algo_col)?.parse().ok()?,
            steps: record.get(steps_col)?.parse().ok()?,
        })
    })
}

/// Our env id → the paper's row name: corridor-l20 → CorridorL20, CartPole-v1 → CartPole,
/// HalfCheetah-v5 → HalfCheetah (the paper's configs name the v3 MuJoCo tasks), Walker2d →
/// Walker; a bridged `gym:ID` reads the row of ID; an Atari id names its game
/// (`BreakoutNoFrameskip-v4`, `ALE/Breakout-v5` → Breakout).
fn paper_env_name(env: &str) -> Option<String> {
    let env = gym_id(env).unwrap_or(env);
    let env = env.strip_prefix("ALE/").unwrap_or(env);
    if let Some((game, _)) = env.split_once("NoFrameskip-v") {
        return Some(game.into());
    }
    if let Some(len) = env.strip_prefix("corridor-l") {
        return Some(format!("CorridorL{len}"));
    }
    let (base, _version) = env.rsplit_once("-v")?;
    Some(if base == "Walker2d" {
        "Walker".into()
    } else {
        base.into()
    })
}

/// A task's success threshold on the final return, and where it comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Threshold {
    /// A run succeeds when its final return is at least this.
    pub min_return: f64,
    /// The source, for the table's notes.
    pub source: &'static str,
}

/// The success threshold of `env`, for tasks that have one: the corridor counts as solved at a
/// return of 0.8 (this project's count; the paper reports means only), CartPole-v1 at
/// gymnasium's `reward_threshold` of 475.
/// MuJoCo tasks have none here (their returns are compared with the paper's instead).
pub fn threshold(env: &str) -> Option<Threshold> {
    let env = gym_id(env).unwrap_or(env);
    if env.starts_with("corridor-l") {
        return Some(Threshold {
            min_return: 0.8,
            source: "corridor: return >= 0.8, this project's count of a solved corridor (the paper reports means only)",
        });
    }
    match env {
        "CartPole-v1" => Some(Threshold {
            min_return: 475.0,
            source: "CartPole-v1: return >= 475, gymnasium's reward_threshold for CartPole-v1",
        }),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atari_ids_read_their_games_row() {
        for id in ["gym:BreakoutNoFrameskip-v4", "gym:ALE/Breakout-v5"] {
            let r = paper_result(id, "soap").unwrap();
            assert_eq!((r.mean_return, r.steps), (345.68, 10_000_000), "{id}");
        }
        assert_eq!(
            paper_result("gym:PongNoFrameskip-v4", "ppo").unwrap().mean_return,
            20.74
        );
    }

    #[test]
    fn the_paper_table_is_read_for_our_env_ids() {
        let r = paper_result("corridor-l20", "soap").unwrap();
        assert_eq!(
            r,
            PaperResult {
                mean_return: 0.78,
                steps: 100_000
            }
        );
        assert_eq!(paper_result("corridor-l10", "ppoem").unwrap().mean_return, 0.66);
        assert_eq!(paper_result("CartPole-v1", "ppo").unwrap().mean_return, 499.65);
        assert_eq!(paper_result("corridor-l3", "ppoc").unwrap().mean_return, 0.76);
        assert_eq!(paper_result("corridor-l20", "dac").unwrap().mean_return, 0.34);
        assert_eq!(paper_result("corridor-l10", "ppo-lstm").unwrap().mean_return, 0.37);
        assert_eq!(paper_result("HalfCheetah-v5", "soap").unwrap().mean_return, 4962.48);
        assert_eq!(paper_result("Walker2d-v5", "ppo").unwrap().mean_return, 2960.18);
        assert_eq!(paper_result("Hopper-v5", "soap"), None, "the paper has no Hopper row");
        assert_eq!(paper_result("corridor-l5", "soap"), None);
        assert_eq!(threshold("corridor-l3").unwrap().min_return, 0.8);
        assert_eq!(threshold("CartPole-v1").unwrap().min_return, 475.0);
        assert_eq!(threshold("Ant-v5"), None);
        assert_eq!(paper_result("gym:Ant-v5", "ppo").unwrap().mean_return, 2258.28);
        assert_eq!(threshold("gym:CartPole-v1").unwrap().min_return, 475.0);
    }
}
