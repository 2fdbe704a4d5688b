//! The paper's per-environment hyperparameters (SB3 defaults plus rl-zoo's tuned settings).
//!
//! Corridor: the paper's settings (n_envs 1, n_steps 64, batch 256, λ = 1, no entropy bonus) and
//! budgets 8k/40k/100k for L = 3/10/20. CartPole-v1: rl-zoo's `ppo.yml` entry.

/// Overrides applied on top of [`super::PpoParams::default`], as a TOML table, plus the budget.
pub struct EnvDefaults {
    /// `[ppo]` keys to override.
    pub ppo: toml::Table,
    /// Default `total_steps` (the paper's training budget for this environment).
    pub total_steps: u64,
}

/// Defaults for an env id; ids without tuned settings get SB3's defaults and 1M steps.
pub fn env_defaults(env_id: &str) -> EnvDefaults {
    let table = |s: &str| -> toml::Table { s.parse().expect("built-in defaults are valid TOML") };
    if let Some(len) = env_id.strip_prefix("corridor-l").and_then(|l| l.parse::<u64>().ok()) {
        let total_steps = match len {
            0..=3 => 8_000,
            4..=10 => 40_000,
            _ => 100_000,
        };
        return EnvDefaults {
            ppo: table("n_envs = 1\nn_steps = 64\nbatch_size = 256\ngae_lambda = 1.0\nent_coef = 0.0"),
            total_steps,
        };
    }
    match env_id {
        "CartPole-v1" => EnvDefaults {
            ppo: table(
                "n_envs = 8\nn_steps = 32\nbatch_size = 256\ngae_lambda = 0.8\ngamma = 0.98\n\
                 n_epochs = 20\nent_coef = 0.0\nlearning_rate = \"lin_1e-3\"\nclip_range = \"lin_0.2\"",
            ),
            total_steps: 100_000,
        },
        _ => EnvDefaults { ppo: toml::Table::new(), total_steps: 1_000_000 },
    }
}
