//! Run configuration: what the user typed (validated) becomes a [`TrainConfig`].
//!
//! Precedence, lowest first: SB3 defaults → the paper's per-environment settings ([`env_defaults`])
//! → a TOML/YAML file → `--set key=value` overrides → explicit CLI flags.
mod algo;
mod env_defaults;
mod layered;
mod lstm_defaults;
mod model;
mod params;

pub use algo::Algo;
pub use env_defaults::{env_defaults, is_atari_id, EnvDefaults};
pub use layered::{ConfigError, ConfigLayers};
pub use lstm_defaults::ppo_lstm_env_defaults;
pub use model::{ModelParams, NetArch};
pub use params::{OptionParams, PpoParams, TrainConfig, LEGACY_NET_ARCH};
