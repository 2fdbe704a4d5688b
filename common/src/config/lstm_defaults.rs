//! Per-environment settings of `ppo-lstm` (data in `lstm_defaults.toml`): the entries of the paper's
//! `benchmark/config/ppo_lstm.yml` (sb3-contrib RecurrentPPO on rl-zoo's `ppo_lstm.yml`) for
//! every env the service supports, on top of RecurrentPPO's own class defaults where they
//! differ from PPO's (`n_steps` 128, `batch_size` 128: every key an entry leaves out takes
//! them) and of [`env_defaults`] (docs/comparison-algorithms.md, "PPO-LSTM settings").
//!
//! - `corridor-l{L}`: the PPO corridor settings (1 env, n_steps 64, batch 256, λ = 1, no
//!   entropy bonus, 8k/40k/100k steps) with the paper's `policy_kwargs`: ReLU, `ortho_init =
//!   False`, `lstm_hidden_size = 64`, `net_arch` pi [64] / vf [64].
//! - `CartPole-v1`: rl-zoo's entry (8 envs, n_steps 32, batch 256, λ 0.8, γ 0.98, 20 epochs,
//!   lr lin_1e-3, clip lin_0.2, `normalize: True`) with the same `policy_kwargs`.
//! - `LunarLander-v3` (the yml's `LunarLander-v2`): 32 envs, n_steps 512, batch 128, λ 0.98,
//!   γ 0.999, 4 epochs, ent 0.01, `normalize: True`, the same `policy_kwargs`, 1M steps.
//! - MuJoCo v5: the yml's v3 entries are the PPO ones [`env_defaults`] already has (including
//!   their `policy_kwargs`); they set no `lstm_hidden_size`, so it stays sb3-contrib's 256.
//!   Ant's entry sets only `normalize`, so it runs 128-step rollouts in minibatches of 128.
//! - Atari: the `atari` entry, PPO's with `policy_kwargs` `enable_critic_lstm=False` (the critic
//!   a linear layer on the CNN features), `lstm_hidden_size=128`, and
//!   `AtariWrapper(terminal_on_life_loss=False)` (`gym.terminal_on_life_loss = false`, unless
//!   the run turns the preprocessing off).
//! - Any other id: [`env_defaults`], the class defaults and the 256-wide LSTM.
use super::env_defaults::{env_defaults, is_atari_id, EnvDefaults};

/// The table at `path` (dotted) of `lstm_defaults.toml`.
fn table(path: &str) -> toml::Table {
    static FILE: std::sync::OnceLock<toml::Table> = std::sync::OnceLock::new();
    let file = FILE.get_or_init(|| {
        include_str!("lstm_defaults.toml")
            .parse()
            .expect("lstm_defaults.toml is valid TOML")
    });
    path.split('.')
        .try_fold(file, |t, key| t.get(key).and_then(toml::Value::as_table))
        .cloned()
        .unwrap_or_else(|| panic!("lstm_defaults.toml has no [{path}]"))
}

/// Defaults of `ppo-lstm` on `env_id`.
pub fn ppo_lstm_env_defaults(env_id: &str) -> EnvDefaults {
    let mut d = env_defaults(env_id);
    let id = soap_envs::gym::gym_id(env_id).unwrap_or(env_id);
    for (key, value) in table("recurrent_ppo") {
        d.ppo.entry(key).or_insert(value);
    }
    if is_atari_id(id) {
        d.model.extend(table("atari.model"));
        d.gym = table("atari.gym");
    }
    let paper_net = if id.starts_with("corridor-l") {
        true
    } else if id == "CartPole-v1" {
        d.ppo.insert("normalize".into(), toml::Value::Boolean(true));
        true
    } else if id == "LunarLander-v3" {
        d.ppo = table("lunar_lander_ppo");
        true
    } else {
        false
    };
    if paper_net {
        d.model = table("paper_model");
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ModelParams, NetArch, PpoParams};
    use crate::model::activation::Activation;

    fn parse(id: &str) -> (PpoParams, ModelParams, u64) {
        let d = ppo_lstm_env_defaults(id);
        let ppo = toml::Value::Table(d.ppo).try_into().unwrap();
        let model = toml::Value::Table(d.model).try_into().unwrap();
        (ppo, model, d.total_steps)
    }

    #[test]
    fn paper_settings_for_corridor_cartpole_and_mujoco() {
        let (ppo, model, steps) = parse("corridor-l20");
        assert_eq!(
            (ppo.n_envs, ppo.n_steps, ppo.batch_size, ppo.gae_lambda),
            (1, 64, 256, 1.0)
        );
        assert_eq!(steps, 100_000);
        assert_eq!(model.net_arch.pi, vec![64]);
        assert_eq!(model.net_arch.vf, vec![64]);
        assert_eq!(
            (model.activation, model.ortho_init, model.lstm_hidden_size),
            (Activation::Relu, false, 64)
        );
        let (cart, cart_model, _) = parse("CartPole-v1");
        assert!(cart.normalize);
        assert_eq!(
            (cart.n_envs, cart.n_steps, cart.n_epochs, cart.gamma),
            (8, 32, 20, 0.98)
        );
        assert_eq!(cart_model.lstm_hidden_size, 64);
        let (cheetah, cheetah_model, _) = parse("HalfCheetah-v5");
        assert_eq!(cheetah.log_std_init, -2.0);
        assert_eq!(cheetah_model.net_arch, NetArch::shared(vec![256, 256]));
        assert_eq!(cheetah_model.lstm_hidden_size, 256, "sb3-contrib default");
        let (lunar, _, _) = parse("gym:LunarLander-v3");
        assert_eq!((lunar.n_envs, lunar.n_steps, lunar.batch_size), (32, 512, 128));
    }
}
