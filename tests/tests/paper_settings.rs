//! The effective config of every (algorithm, env) pair the paper's yml files cover, against
//! those files: the authors' `benchmark/config/{soap,ppoem,ppoc,dac,ppo}.yml` (one entry per env,
//! the same in all five) and `ppo_lstm.yml`, each entry on top of its class's own defaults (SB3's
//! `PPO`, sb3-contrib's `RecurrentPPO`, `MlpPolicy`/`CnnPolicy`/`MlpLstmPolicy`/`CnnLstmPolicy`).
//!
//! The tables below are transcriptions of those files (facts, not our output): each entry's keys
//! are written in this project's key names; an expected config is the class defaults, then the
//! entry, and the whole `TrainConfig` the layers build for `--env E --algo A` must equal it. The
//! yml's ids map to the ones served here: `LunarLander-v2` to `gym:LunarLander-v3`, the MuJoCo
//! `-v3`/`-v2` ids to `-v5`, `atari` to `gym:BreakoutNoFrameskip-v4`. One budget differs on
//! purpose and says so: Humanoid's entry has 1e7 steps, the paper reports 1M.
#![cfg(all(feature = "mujoco", feature = "gym"))]

use soap_common::config::{ConfigLayers, TrainConfig};

/// SB3 `PPO`'s class defaults for the keys the entries set, and `MlpPolicy`'s network.
const PPO_CLASS: &str = r#"
[ppo]
n_envs = 1
n_steps = 2048
batch_size = 64
n_epochs = 10
gamma = 0.99
gae_lambda = 0.95
learning_rate = 3e-4
clip_range = 0.2
ent_coef = 0.0
vf_coef = 0.5
max_grad_norm = 0.5
normalize = false
log_std_init = 0.0
[model]
net_arch = { pi = [64, 64], vf = [64, 64] }
activation = "tanh"
ortho_init = true
lstm_hidden_size = 256
enable_critic_lstm = true
"#;

/// sb3-contrib `RecurrentPPO`'s class defaults where they differ from PPO's.
const RECURRENT_CLASS: &str = "[ppo]\nn_steps = 128\nbatch_size = 128\n";

/// `CnnPolicy`/`CnnLstmPolicy`: no hidden layers after the NatureCNN features.
const CNN_POLICY: &str = "[model]\nnet_arch = []\n";

/// The recurrent `policy_kwargs` most `ppo_lstm.yml` entries share.
const LSTM_KWARGS: &str = r#"
[model]
net_arch = { pi = [64], vf = [64] }
activation = "relu"
ortho_init = false
lstm_hidden_size = 64
enable_critic_lstm = true
"#;

/// The MuJoCo entries' `policy_kwargs` (HalfCheetah, Hopper, Humanoid).
const MUJOCO_KWARGS: &str = r#"
[ppo]
log_std_init = -2.0
[model]
net_arch = { pi = [256, 256], vf = [256, 256] }
activation = "relu"
ortho_init = false
"#;

/// The corridor entries (L = 3, 10, 20), in both files.
const CORRIDOR: &str = "[ppo]\nn_envs = 1\nn_steps = 64\nbatch_size = 256\ngae_lambda = 1.0\nent_coef = 0.0\n";

/// `CartPole-v1`.
const CARTPOLE: &str = r#"
total_steps = 100000
[ppo]
n_envs = 8
n_steps = 32
batch_size = 256
gae_lambda = 0.8
gamma = 0.98
n_epochs = 20
ent_coef = 0.0
learning_rate = "lin_1e-3"
clip_range = "lin_0.2"
"#;

/// `atari` (PPO's; PPO-LSTM's adds its `policy_kwargs` and wrapper flag below).
const ATARI: &str = r#"
total_steps = 10000000
[ppo]
n_envs = 8
n_steps = 128
n_epochs = 4
batch_size = 256
learning_rate = "lin_2.5e-4"
clip_range = "lin_0.1"
vf_coef = 0.5
ent_coef = 0.01
"#;

/// `ppo_lstm.yml`'s `atari` additions.
const ATARI_LSTM: &str = r#"
[model]
enable_critic_lstm = false
lstm_hidden_size = 128
[gym]
terminal_on_life_loss = false
"#;

/// MuJoCo entries shared by both files (the yml's `-v3`/`-v2` ids), ppo keys only.
const MUJOCO: [(&str, &str); 7] = [
    (
        "HalfCheetah-v5",
        "n_envs = 1\nbatch_size = 64\nn_steps = 512\ngamma = 0.98\nlearning_rate = 2.0633e-05\n\
         ent_coef = 0.000401762\nclip_range = 0.1\nn_epochs = 20\ngae_lambda = 0.92\n\
         max_grad_norm = 0.8\nvf_coef = 0.58096",
    ),
    (
        "Hopper-v5",
        "n_envs = 1\nbatch_size = 32\nn_steps = 512\ngamma = 0.999\nlearning_rate = 9.80828e-05\n\
         ent_coef = 0.00229519\nclip_range = 0.2\nn_epochs = 5\ngae_lambda = 0.99\n\
         max_grad_norm = 0.7\nvf_coef = 0.835671",
    ),
    (
        "Humanoid-v5",
        "n_envs = 1\nbatch_size = 256\nn_steps = 512\ngamma = 0.95\nlearning_rate = 3.56987e-05\n\
         ent_coef = 0.00238306\nclip_range = 0.3\nn_epochs = 5\ngae_lambda = 0.9\n\
         max_grad_norm = 2.0\nvf_coef = 0.431892",
    ),
    (
        "Walker2d-v5",
        "n_envs = 1\nbatch_size = 32\nn_steps = 512\ngamma = 0.99\nlearning_rate = 5.05041e-05\n\
         ent_coef = 0.000585045\nclip_range = 0.1\nn_epochs = 20\ngae_lambda = 0.95\n\
         max_grad_norm = 1.0\nvf_coef = 0.871923",
    ),
    (
        "Reacher-v5",
        "n_envs = 1\nbatch_size = 32\nn_steps = 512\ngamma = 0.9\nlearning_rate = 0.000104019\n\
         ent_coef = 7.52585e-08\nclip_range = 0.3\nn_epochs = 5\ngae_lambda = 1.0\n\
         max_grad_norm = 0.9\nvf_coef = 0.950368",
    ),
    // `Ant-v3: &mujoco-defaults`: normalize and the budget only, the class's n_steps/batch_size.
    ("Ant-v5", ""),
    (
        "Swimmer-v5",
        "gamma = 0.9999\nn_envs = 4\nn_steps = 1024\nbatch_size = 256\nlearning_rate = 6e-4\ngae_lambda = 0.98",
    ),
];

/// `table` with `layer` merged over it, key by key (sub-tables merged, values replaced).
fn merge(table: &mut toml::Table, layer: &str) {
    let layer: toml::Table = layer.parse().expect("the transcription is valid TOML");
    for (key, value) in layer {
        match (table.get_mut(&key), value) {
            (Some(toml::Value::Table(dst)), toml::Value::Table(src)) => dst.extend(src),
            (_, value) => {
                table.insert(key, value);
            }
        }
    }
}

/// The config the yml gives for (`algo`, `env`): `class` then `layers`, with the budget.
fn expected(algo: &str, env: &str, total_steps: u64, layers: &[&str]) -> TrainConfig {
    let mut table = toml::Table::new();
    merge(&mut table, PPO_CLASS);
    if algo == "ppo-lstm" {
        merge(&mut table, RECURRENT_CLASS);
    }
    merge(
        &mut table,
        &format!("env = {env:?}\nalgo = {algo:?}\nseed = 0\ntotal_steps = {total_steps}"),
    );
    for layer in layers {
        merge(&mut table, layer);
    }
    toml::Value::Table(table)
        .try_into()
        .unwrap_or_else(|e| panic!("{algo} {env}: the expected config parses: {e}"))
}

fn effective(algo: &str, env: &str) -> TrainConfig {
    ConfigLayers::new()
        .flag("env", env)
        .flag("algo", algo)
        .build()
        .unwrap_or_else(|e| panic!("{algo} {env}: {e}"))
}

/// Every entry of the five feed-forward files and of `ppo_lstm.yml`.
#[test]
fn effective_configs_equal_the_papers_yml_entries() {
    let mut checked = 0;
    for algo in ["soap", "ppoem", "ppoc", "dac", "ppo", "ppo-lstm"] {
        let lstm = algo == "ppo-lstm";
        let mut cases: Vec<(String, u64, Vec<String>)> = Vec::new();
        for (l, steps) in [(3, 8_000), (10, 40_000), (20, 100_000)] {
            let mut layers = vec![CORRIDOR.to_string()];
            if lstm {
                layers.push(LSTM_KWARGS.into());
            }
            cases.push((format!("corridor-l{l}"), steps, layers));
        }
        let mut cartpole = vec![CARTPOLE.to_string()];
        if lstm {
            cartpole.extend([LSTM_KWARGS.to_string(), "[ppo]\nnormalize = true".into()]);
        }
        cases.push(("CartPole-v1".into(), 100_000, cartpole));
        let lunar = match lstm {
            false => "[ppo]\nn_envs = 16\nn_steps = 1024\nbatch_size = 64\ngae_lambda = 0.98\ngamma = 0.999\n\
                      n_epochs = 4\nent_coef = 0.01"
                .to_string(),
            true => format!(
                "{LSTM_KWARGS}\n[ppo]\nnormalize = true\nn_envs = 32\nn_steps = 512\nbatch_size = 128\n\
                 gae_lambda = 0.98\ngamma = 0.999\nn_epochs = 4\nent_coef = 0.01"
            ),
        };
        cases.push(("gym:LunarLander-v3".into(), 1_000_000, vec![lunar]));
        for (env, ppo) in MUJOCO {
            let mut layers = vec![format!("[ppo]\nnormalize = true\n{ppo}")];
            if matches!(env, "HalfCheetah-v5" | "Hopper-v5" | "Humanoid-v5") {
                layers.push(MUJOCO_KWARGS.into());
            }
            // Humanoid: the entry's 1e7 steps; the paper reports 1M, the default here.
            cases.push((env.to_string(), 1_000_000, layers));
        }
        let mut atari = vec![CNN_POLICY.to_string(), ATARI.to_string()];
        if lstm {
            atari.push(ATARI_LSTM.into());
        }
        cases.push(("gym:BreakoutNoFrameskip-v4".into(), 10_000_000, atari));

        for (env, steps, layers) in cases {
            let layers: Vec<&str> = layers.iter().map(String::as_str).collect();
            let want = expected(algo, &env, steps, &layers);
            assert_eq!(effective(algo, &env), want, "{algo} on {env}");
            checked += 1;
        }
    }
    assert_eq!(checked, 6 * 13);
    // RecurrentPPO's class defaults, not PPO's, where the entry is silent.
    let ant = effective("ppo-lstm", "Ant-v5");
    assert_eq!((ant.ppo.n_steps, ant.ppo.batch_size), (128, 128));
    assert_eq!(
        (
            effective("ppo", "Ant-v5").ppo.n_steps,
            effective("ppo", "Ant-v5").ppo.batch_size
        ),
        (2048, 64)
    );
    // An id without an entry: the class defaults.
    let other = effective("ppo-lstm", "gym:Acrobot-v1");
    assert_eq!((other.ppo.n_steps, other.ppo.batch_size), (128, 128));
    // The Atari wrapper flag goes with the preprocessing: off with it.
    let raw = ConfigLayers::new()
        .flag("env", "gym:BreakoutNoFrameskip-v4")
        .flag("algo", "ppo-lstm")
        .set("gym.atari=false")
        .unwrap()
        .build()
        .unwrap();
    assert_eq!(raw.gym.terminal_on_life_loss, None);
}
