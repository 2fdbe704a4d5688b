//! The paper's per-environment hyperparameters (SB3 defaults plus rl-zoo's tuned settings), as
//! data in `env_defaults.toml`.
//!
//! Corridor: the paper's settings (n_envs 1, n_steps 64, batch 256, λ = 1, no entropy bonus) and
//! budgets 8k/40k/100k for L = 3/10/20. CartPole-v1: rl-zoo's `ppo.yml` entry. LunarLander-v3
//! (`gym:`): rl-zoo's `LunarLander-v2` entry, which the paper's code uses (16 envs, n_steps 1024,
//! batch 64, γ 0.999, λ 0.98, 4 epochs, ent 0.01, 1M steps). Any other id, bridged ones
//! included: SB3's PPO defaults (1 env, n_steps 2048, batch 64, 10 epochs, γ 0.99, λ 0.95) and
//! 1M steps.
//!
//! MuJoCo v5: the entries of the paper's `benchmark/config/{soap,ppo}.yml` for the v3 envs it
//! trained on, which are rl-zoo's `ppo.yml` ones (tuned values for HalfCheetah, Hopper,
//! Walker2d, Humanoid, Reacher; `normalize: true` on SB3 defaults for Ant; for Swimmer
//! γ = 0.9999, 4 envs × 1024 steps, batch 256, lr 6e-4, λ = 0.98), all with `normalize = true`
//! and the paper's 1M-step budget (its Humanoid entry says 1e7; the paper reports 1M).
//!
//! Atari (`gym:ALE/…` and `gym:…NoFrameskip-v4` ids): the paper's `atari` entry, rl-zoo's
//! (8 envs, n_steps 128, batch 256, 4 epochs, lr lin_2.5e-4, clip lin_0.1, vf 0.5, ent 0.01,
//! 10M steps), with CnnPolicy's default `net_arch = []`: the heads read the NatureCNN's 512
//! features directly.
//!
//! HalfCheetah, Hopper and Humanoid also take those entries' `policy_kwargs`: `log_std_init = -2`
//! (`[ppo]`) and `[model]` 256×256 ReLU trunks for `pi` and `vf` without orthogonal init; the
//! transition trunk follows `pi` as in the paper's code, and the ReLU also applies to the
//! transition feature mixer (ARCHITECTURE.md, "The option policy network"). Every other env keeps
//! [`super::ModelParams`]'s
//! default 64×64 tanh orthogonal net.

/// Overrides applied on top of [`super::PpoParams::default`] and [`super::ModelParams::default`],
/// as TOML tables, plus the budget.
pub struct EnvDefaults {
    /// `[ppo]` keys to override.
    pub ppo: toml::Table,
    /// `[model]` keys to override.
    pub model: toml::Table,
    /// `[gym]` keys to set (the Atari wrapper's flags; empty for every PPO-family entry here).
    pub gym: toml::Table,
    /// Default `total_steps` (the paper's training budget for this environment).
    pub total_steps: u64,
}

/// Whether a gymnasium id names an Atari game of ale-py (`ALE/Pong-v5`, `PongNoFrameskip-v4`).
pub fn is_atari_id(gym_id: &str) -> bool {
    gym_id.starts_with("ALE/") || gym_id.contains("NoFrameskip-v")
}

/// The entries of `env_defaults.toml`, parsed once.
fn entries() -> &'static toml::Table {
    static ENTRIES: std::sync::OnceLock<toml::Table> = std::sync::OnceLock::new();
    ENTRIES.get_or_init(|| {
        include_str!("env_defaults.toml")
            .parse()
            .expect("env_defaults.toml is valid TOML")
    })
}

/// One entry of `env_defaults.toml`: its `total_steps` and its `ppo`, `model`, `gym` tables.
fn entry(t: &toml::Table) -> EnvDefaults {
    let table = |key: &str| t.get(key).and_then(toml::Value::as_table).cloned().unwrap_or_default();
    EnvDefaults {
        ppo: table("ppo"),
        model: table("model"),
        gym: table("gym"),
        total_steps: steps(t.get("total_steps")),
    }
}

fn steps(v: Option<&toml::Value>) -> u64 {
    let steps = v
        .and_then(toml::Value::as_integer)
        .expect("every entry has total_steps");
    u64::try_from(steps).expect("total_steps is positive")
}

/// The entry named `key` at the top of `env_defaults.toml`.
fn named(key: &str) -> &'static toml::Table {
    entries()
        .get(key)
        .and_then(toml::Value::as_table)
        .expect("env_defaults.toml has the corridor, atari and default entries")
}

/// Defaults for an env id; ids without tuned settings get SB3's defaults and 1M steps.
///
/// A bridged id `gym:ID` gets the settings of `ID` (so `gym:CartPole-v1` trains exactly as the
/// native `CartPole-v1`); `LunarLander-v3` gets rl-zoo's `LunarLander-v2` entry, the paper's.
pub fn env_defaults(env_id: &str) -> EnvDefaults {
    let env_id = soap_envs::gym::gym_id(env_id).unwrap_or(env_id);
    if let Some(len) = env_id.strip_prefix("corridor-l").and_then(|l| l.parse::<u64>().ok()) {
        let corridor = named("corridor");
        let mut d = entry(corridor);
        let budget = corridor
            .get("budget")
            .and_then(toml::Value::as_array)
            .into_iter()
            .flatten();
        if let Some(row) = budget.filter_map(toml::Value::as_table).find(|row| {
            row.get("up_to")
                .and_then(toml::Value::as_integer)
                .is_some_and(|up_to| len as i64 <= up_to)
        }) {
            d.total_steps = steps(row.get("total_steps"));
        }
        return d;
    }
    if is_atari_id(env_id) {
        return entry(named("atari"));
    }
    let listed = entries()
        .get("env")
        .and_then(|e| e.get(env_id))
        .and_then(toml::Value::as_table);
    entry(listed.unwrap_or_else(|| named("default")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ModelParams, NetArch, PpoParams};
    use crate::model::activation::Activation;
    use soap_envs::mujoco::MujocoTask;

    #[test]
    fn mujoco_envs_get_rl_zoo_settings_with_normalisation() {
        for task in MujocoTask::ALL {
            let d = env_defaults(task.id());
            assert_eq!(d.total_steps, 1_000_000, "{}", task.id());
            let ppo: PpoParams = toml::Value::Table(d.ppo).try_into().expect("valid PpoParams keys");
            let model: ModelParams = toml::Value::Table(d.model).try_into().expect("valid ModelParams keys");
            let rl_zoo_net = matches!(task.id(), "HalfCheetah-v5" | "Hopper-v5" | "Humanoid-v5");
            assert!(ppo.normalize, "{}", task.id());
            assert_eq!(
                ppo.n_envs,
                if task.id() == "Swimmer-v5" { 4 } else { 1 },
                "{}",
                task.id()
            );
            if rl_zoo_net {
                assert_eq!(model.net_arch, NetArch::shared(vec![256, 256]), "{}", task.id());
                assert_eq!((model.activation, model.ortho_init), (Activation::Relu, false));
                assert_eq!(ppo.log_std_init, -2.0, "{}", task.id());
            } else {
                assert_eq!(model, ModelParams::default(), "{}", task.id());
                assert_eq!(ppo.log_std_init, 0.0, "{}", task.id());
            }
        }
        let cheetah: PpoParams = toml::Value::Table(env_defaults("HalfCheetah-v5").ppo)
            .try_into()
            .unwrap();
        assert_eq!((cheetah.n_steps, cheetah.batch_size, cheetah.n_epochs), (512, 64, 20));
        assert_eq!(
            (cheetah.gamma, cheetah.gae_lambda, cheetah.max_grad_norm),
            (0.98, 0.92, 0.8)
        );
        assert_eq!(cheetah.log_std_init, -2.0, "rl-zoo policy_kwargs log_std_init");
        let swimmer: PpoParams = toml::Value::Table(env_defaults("Swimmer-v5").ppo).try_into().unwrap();
        assert_eq!(
            (swimmer.gamma, swimmer.n_steps, swimmer.batch_size, swimmer.gae_lambda),
            (0.9999, 1024, 256, 0.98)
        );
        assert_eq!(swimmer.learning_rate, crate::optim::Schedule::Constant(6e-4));
        assert_eq!(
            (swimmer.n_epochs, swimmer.clip_range),
            (10, crate::optim::Schedule::Constant(0.2)),
            "SB3 defaults otherwise"
        );
        assert!(!env_defaults("CartPole-v1").ppo.contains_key("normalize"));
        assert!(env_defaults("CartPole-v1").model.is_empty() && env_defaults("corridor-l3").model.is_empty());
    }

    #[test]
    fn bridged_ids_get_the_settings_of_their_gymnasium_id() {
        let ppo = |id: &str| -> PpoParams { toml::Value::Table(env_defaults(id).ppo).try_into().unwrap() };
        assert_eq!(ppo("gym:CartPole-v1"), ppo("CartPole-v1"));
        let lunar = ppo("gym:LunarLander-v3");
        assert_eq!(
            (lunar.n_envs, lunar.n_steps, lunar.batch_size, lunar.n_epochs),
            (16, 1024, 64, 4)
        );
        assert_eq!((lunar.gamma, lunar.gae_lambda, lunar.ent_coef), (0.999, 0.98, 0.01));
        assert_eq!(env_defaults("gym:LunarLander-v3").total_steps, 1_000_000);
        assert_eq!(ppo("gym:popgym-RepeatPreviousEasy-v0"), PpoParams::default());
    }

    #[test]
    fn atari_ids_get_the_papers_atari_entry() {
        for id in ["gym:BreakoutNoFrameskip-v4", "gym:ALE/Pong-v5"] {
            let defaults = env_defaults(id);
            let ppo: PpoParams = toml::Value::Table(defaults.ppo).try_into().unwrap();
            assert_eq!(
                (ppo.n_envs, ppo.n_steps, ppo.batch_size, ppo.n_epochs),
                (8, 128, 256, 4),
                "{id}"
            );
            assert_eq!((ppo.vf_coef, ppo.ent_coef), (0.5, 0.01));
            assert_eq!(ppo.learning_rate.initial(), 2.5e-4);
            assert_eq!(defaults.total_steps, 10_000_000);
            let model: crate::config::ModelParams = toml::Value::Table(defaults.model).try_into().unwrap();
            assert!(
                model.net_arch.pi.is_empty() && model.net_arch.vf.is_empty(),
                "CnnPolicy's net_arch = []"
            );
        }
        assert!(!is_atari_id("CartPole-v1") && !is_atari_id("MiniGrid-MemoryS7-v0"));
    }
}
