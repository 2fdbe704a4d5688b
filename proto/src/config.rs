//! [`soap_common::config::TrainConfig`] ↔ the `TrainConfig` message the learner sends every
//! actor at registration, so both build the same network and envs. The conversion is lossless
//! (integers are u64 on the wire, floats f64) and the way back refuses what the learner would
//! refuse: an unknown algorithm, a missing part, a size that does not fit, or a config that
//! fails [`TrainConfig::validate`].
use crate::{
    schedule, Activation as WireActivation, Algo as WireAlgo, GymParams as WireGym, ModelParams as WireModel,
    NetArch as WireNetArch, OptionParams as WireOptions, PpoParams as WirePpo, PpocBaseline as WireBaseline,
    PpocVariant as WireVariant, Schedule as WireSchedule, TrainConfig as WireConfig,
};
use soap_common::config::{Algo, ModelParams, NetArch, OptionParams, PpoParams, TrainConfig};
use soap_common::loss::{PpocBaseline, PpocVariant};
use soap_common::model::activation::Activation;
use soap_common::optim::Schedule;
use soap_envs::gym::GymParams;

/// Why a `TrainConfig` message is not a usable config.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigWireError {
    /// A required sub-message is absent.
    #[error("config: {0} is missing")]
    Missing(&'static str),
    /// The algorithm is unspecified or not one this build knows.
    #[error("config: unknown algo {0} (known: soap, ppoem, ppo, ppoc, dac, ppo-lstm)")]
    UnknownAlgo(i32),
    /// The activation is unspecified or not one this build knows.
    #[error("config: unknown model.activation {0} (known: tanh, relu)")]
    UnknownActivation(i32),
    /// PPOC's option-policy baseline is not one this build knows.
    #[error("config: unknown options.ppoc_baseline {0} (known: state, option)")]
    UnknownPpocBaseline(i32),
    /// PPOC's variant is not one this build knows.
    #[error("config: unknown options.ppoc_variant {0} (known: authors, soap-rl)")]
    UnknownPpocVariant(i32),
    /// A size does not fit this machine's `usize`.
    #[error("config: {field} = {value} is too large")]
    TooLarge {
        /// The field.
        field: &'static str,
        /// The value sent.
        value: u64,
    },
    /// A schedule value is negative, infinite or NaN.
    #[error("config: {field} = {value} must be finite and non-negative")]
    Schedule {
        /// The field.
        field: &'static str,
        /// The value sent.
        value: f64,
    },
    /// The values fail the config's own checks.
    #[error("config: {0}")]
    Invalid(String),
}

/// Each algorithm id and its wire enum value, the one place the two are paired (a test checks
/// that every [`Algo`] has its row and every wire value but `Unspecified` is used).
const WIRE_ALGOS: [(Algo, WireAlgo); Algo::ALL.len()] = [
    (Algo::Soap, WireAlgo::Soap),
    (Algo::Ppoem, WireAlgo::Ppoem),
    (Algo::Ppo, WireAlgo::Ppo),
    (Algo::Ppoc, WireAlgo::Ppoc),
    (Algo::Dac, WireAlgo::Dac),
    (Algo::PpoLstm, WireAlgo::PpoLstm),
];

fn algo_to_wire(a: Algo) -> WireAlgo {
    WIRE_ALGOS
        .iter()
        .find(|(algo, _)| *algo == a)
        .map_or(WireAlgo::Unspecified, |&(_, wire)| wire)
}

fn algo_from_wire(value: i32) -> Result<Algo, ConfigWireError> {
    WIRE_ALGOS
        .iter()
        .find(|(_, wire)| *wire as i32 == value && *wire != WireAlgo::Unspecified)
        .map(|&(algo, _)| algo)
        .ok_or(ConfigWireError::UnknownAlgo(value))
}

fn widths_to_wire(widths: &[usize]) -> Vec<u64> {
    widths.iter().map(|&w| w as u64).collect()
}

fn widths_from_wire(field: &'static str, widths: Vec<u64>) -> Result<Vec<usize>, ConfigWireError> {
    widths.into_iter().map(|w| size(field, w)).collect()
}

fn model_to_wire(m: &ModelParams) -> WireModel {
    WireModel {
        net_arch: Some(WireNetArch {
            pi: widths_to_wire(&m.net_arch.pi),
            vf: widths_to_wire(&m.net_arch.vf),
            transition: widths_to_wire(&m.net_arch.transition),
        }),
        activation: match m.activation {
            Activation::Tanh => WireActivation::Tanh,
            Activation::Relu => WireActivation::Relu,
        } as i32,
        ortho_init: m.ortho_init,
        lstm_hidden_size: m.lstm_hidden_size as u64,
        action_head_gain: Some(m.action_head_gain),
        enable_critic_lstm: Some(m.enable_critic_lstm),
    }
}

fn model_from_wire(m: WireModel) -> Result<ModelParams, ConfigWireError> {
    let arch = m.net_arch.ok_or(ConfigWireError::Missing("model.net_arch"))?;
    let activation = match WireActivation::try_from(m.activation) {
        Ok(WireActivation::Tanh) => Activation::Tanh,
        Ok(WireActivation::Relu) => Activation::Relu,
        Ok(WireActivation::Unspecified) | Err(_) => return Err(ConfigWireError::UnknownActivation(m.activation)),
    };
    Ok(ModelParams {
        net_arch: NetArch {
            pi: widths_from_wire("model.net_arch.pi", arch.pi)?,
            vf: widths_from_wire("model.net_arch.vf", arch.vf)?,
            transition: widths_from_wire("model.net_arch.transition", arch.transition)?,
        },
        activation,
        ortho_init: m.ortho_init,
        action_head_gain: m.action_head_gain.unwrap_or(ModelParams::default().action_head_gain),
        lstm_hidden_size: size("model.lstm_hidden_size", m.lstm_hidden_size)?,
        enable_critic_lstm: m.enable_critic_lstm.unwrap_or(true),
    })
}

fn schedule_to_wire(s: &Schedule) -> WireSchedule {
    WireSchedule {
        kind: Some(match *s {
            Schedule::Constant(v) => schedule::Kind::Constant(v),
            Schedule::Linear(v) => schedule::Kind::Linear(v),
        }),
    }
}

impl From<&TrainConfig> for WireConfig {
    fn from(c: &TrainConfig) -> Self {
        let p = &c.ppo;
        WireConfig {
            env: c.env.clone(),
            algo: algo_to_wire(c.algo) as i32,
            total_steps: c.total_steps,
            seed: c.seed,
            ppo: Some(WirePpo {
                learning_rate: Some(schedule_to_wire(&p.learning_rate)),
                n_envs: p.n_envs as u64,
                n_steps: p.n_steps as u64,
                batch_size: p.batch_size as u64,
                n_epochs: p.n_epochs as u64,
                gamma: p.gamma,
                gae_lambda: p.gae_lambda,
                clip_range: Some(schedule_to_wire(&p.clip_range)),
                norm_adv: p.norm_adv,
                ent_coef: p.ent_coef,
                vf_coef: p.vf_coef,
                max_grad_norm: p.max_grad_norm,
                target_kl: p.target_kl,
                adam_eps: p.adam_eps,
                normalize: p.normalize,
                log_std_init: p.log_std_init,
            }),
            options: Some(WireOptions {
                n_options: c.options.n_options as u64,
                transition_width: c.options.transition_width as u64,
                transition_depth: c.options.transition_depth as u64,
                switch_bias: Some(c.options.switch_bias),
                transition_lr_scale: Some(c.options.transition_lr_scale),
                ppoc_baseline: match c.options.ppoc_baseline {
                    PpocBaseline::State => WireBaseline::State,
                    PpocBaseline::Option => WireBaseline::Option,
                } as i32,
                ppoc_variant: match c.options.ppoc_variant {
                    PpocVariant::Authors => WireVariant::Authors,
                    PpocVariant::SoapRl => WireVariant::SoapRl,
                } as i32,
            }),
            model: Some(model_to_wire(&c.model)),
            gym: (!c.gym.is_empty()).then(|| WireGym {
                imports: c.gym.imports.clone(),
                kwargs_json: c.gym.kwargs_json(),
                wrappers: c.gym.wrappers.clone(),
                atari: c.gym.atari,
                terminal_on_life_loss: c.gym.terminal_on_life_loss,
                step_timeout: c.gym.step_timeout,
                frame_stack: c.gym.frame_stack.map(|k| k as u64),
            }),
        }
    }
}

fn size(field: &'static str, value: u64) -> Result<usize, ConfigWireError> {
    usize::try_from(value).map_err(|_| ConfigWireError::TooLarge { field, value })
}

fn schedule_from_wire(field: &'static str, s: Option<WireSchedule>) -> Result<Schedule, ConfigWireError> {
    let kind = s.and_then(|s| s.kind).ok_or(ConfigWireError::Missing(field))?;
    let (value, schedule) = match kind {
        schedule::Kind::Constant(v) => (v, Schedule::Constant(v)),
        schedule::Kind::Linear(v) => (v, Schedule::Linear(v)),
    };
    if !(value.is_finite() && value >= 0.0) {
        return Err(ConfigWireError::Schedule { field, value });
    }
    Ok(schedule)
}

impl TryFrom<WireConfig> for TrainConfig {
    type Error = ConfigWireError;

    fn try_from(c: WireConfig) -> Result<Self, Self::Error> {
        let algo = algo_from_wire(c.algo)?;
        let p = c.ppo.ok_or(ConfigWireError::Missing("ppo"))?;
        let o = c.options.ok_or(ConfigWireError::Missing("options"))?;
        let model = model_from_wire(c.model.ok_or(ConfigWireError::Missing("model"))?)?;
        let config = TrainConfig {
            env: c.env,
            algo,
            total_steps: c.total_steps,
            seed: c.seed,
            ppo: PpoParams {
                learning_rate: schedule_from_wire("ppo.learning_rate", p.learning_rate)?,
                n_envs: size("ppo.n_envs", p.n_envs)?,
                n_steps: size("ppo.n_steps", p.n_steps)?,
                batch_size: size("ppo.batch_size", p.batch_size)?,
                n_epochs: size("ppo.n_epochs", p.n_epochs)?,
                gamma: p.gamma,
                gae_lambda: p.gae_lambda,
                clip_range: schedule_from_wire("ppo.clip_range", p.clip_range)?,
                norm_adv: p.norm_adv,
                ent_coef: p.ent_coef,
                vf_coef: p.vf_coef,
                max_grad_norm: p.max_grad_norm,
                target_kl: p.target_kl,
                adam_eps: p.adam_eps,
                normalize: p.normalize,
                log_std_init: p.log_std_init,
            },
            options: OptionParams {
                n_options: size("options.n_options", o.n_options)?,
                transition_width: size("options.transition_width", o.transition_width)?,
                transition_depth: size("options.transition_depth", o.transition_depth)?,
                switch_bias: o.switch_bias.unwrap_or(OptionParams::default().switch_bias),
                transition_lr_scale: o
                    .transition_lr_scale
                    .unwrap_or(OptionParams::default().transition_lr_scale),
                ppoc_baseline: match WireBaseline::try_from(o.ppoc_baseline) {
                    Ok(WireBaseline::Option) => PpocBaseline::Option,
                    Ok(WireBaseline::State | WireBaseline::Unspecified) => PpocBaseline::State,
                    Err(_) => return Err(ConfigWireError::UnknownPpocBaseline(o.ppoc_baseline)),
                },
                ppoc_variant: match WireVariant::try_from(o.ppoc_variant) {
                    Ok(WireVariant::SoapRl) => PpocVariant::SoapRl,
                    Ok(WireVariant::Authors | WireVariant::Unspecified) => PpocVariant::Authors,
                    Err(_) => return Err(ConfigWireError::UnknownPpocVariant(o.ppoc_variant)),
                },
            },
            model,
            gym: match c.gym {
                Some(g) => GymParams {
                    atari: g.atari,
                    terminal_on_life_loss: g.terminal_on_life_loss,
                    step_timeout: g.step_timeout,
                    frame_stack: g.frame_stack.map(|k| size("gym.frame_stack", k)).transpose()?,
                    ..GymParams::from_json(g.imports, &g.kwargs_json, g.wrappers).map_err(ConfigWireError::Invalid)?
                },
                None => GymParams::default(),
            },
        };
        config.validate().map_err(ConfigWireError::Invalid)?;
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use soap_common::config::ConfigLayers;
    use soap_envs::Environment;

    #[test]
    fn every_algorithm_has_one_wire_value_and_back() {
        let mut wires: Vec<i32> = Algo::ALL.iter().map(|&a| algo_to_wire(a) as i32).collect();
        for (&a, &w) in Algo::ALL.iter().zip(&wires) {
            assert_ne!(w, WireAlgo::Unspecified as i32, "{a} has no wire value");
            assert_eq!(algo_from_wire(w).unwrap(), a);
        }
        wires.sort_unstable();
        wires.dedup();
        assert_eq!(wires.len(), Algo::ALL.len(), "two algorithms share a wire value");
        // Every value the wire enum defines, but Unspecified, is some algorithm's.
        for v in -1..64 {
            let defined = WireAlgo::try_from(v).is_ok_and(|w| w != WireAlgo::Unspecified);
            assert_eq!(algo_from_wire(v).is_ok(), defined, "wire value {v}");
        }
    }

    fn defaults(env: &str, algo: &str) -> Option<TrainConfig> {
        ConfigLayers::new().flag("env", env).flag("algo", algo).build().ok()
    }

    /// Every leaf of `value` with its dotted path (arrays as leaves).
    fn leaves(prefix: &str, value: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
        match value {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let path = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    leaves(&path, v, out);
                }
            }
            leaf => out.push((prefix.to_string(), leaf.clone())),
        }
    }

    /// Other values a leaf could take, most likely valid first.
    fn perturbations(v: &toml::Value) -> Vec<toml::Value> {
        use toml::Value as V;
        match v {
            V::Integer(i) => vec![V::Integer(i + 1), V::Integer(i * 2 + 2), V::Integer((i - 1).max(0))],
            V::Float(f) => vec![V::Float(f * 0.5 + 0.125), V::Float(f + 1.0), V::Float(0.25)],
            V::Boolean(b) => vec![V::Boolean(!b)],
            V::String(_) => [
                "relu", "tanh", "lin_0.25", "0.25", "authors", "soap-rl", "option", "state",
            ]
            .into_iter()
            .map(|s| V::String(s.into()))
            .collect(),
            V::Array(a) if a.is_empty() => vec![V::Array(vec![V::Integer(8)])],
            V::Array(a) if a.iter().all(V::is_str) => {
                let mut more = a.clone();
                more.push(V::String("json.decoder".into()));
                vec![V::Array(more)]
            }
            V::Array(a) => vec![V::Array(
                a.iter()
                    .map(|x| match x {
                        V::Integer(i) => V::Integer(i + 3),
                        other => other.clone(),
                    })
                    .collect(),
            )],
            _ => Vec::new(),
        }
    }

    fn set(table: &mut toml::Value, path: &str, value: toml::Value) {
        let mut at = table;
        let mut keys = path.split('.').peekable();
        while let Some(k) = keys.next() {
            let t = at.as_table_mut().expect("a table on the path");
            if keys.peek().is_none() {
                t.insert(k.to_string(), value);
                return;
            }
            at = t.get_mut(k).expect("the path exists");
        }
    }

    /// Each config key crosses the wire: for every leaf of each algorithm's config, a valid
    /// config with only that value changed comes back from the wire form with the change. A
    /// key added to the config but not to `soap.proto` (or its conversion) fails here, even when
    /// its default equals the wire's zero.
    #[test]
    fn every_config_key_crosses_the_wire() {
        let mut checked = std::collections::BTreeSet::new();
        let mut unchanged = std::collections::BTreeSet::new();
        let soap_rl_ppoc = |c: &mut TrainConfig| c.options.ppoc_variant = PpocVariant::SoapRl;
        let as_is = |_: &mut TrainConfig| {};
        let bridged = |c: &mut TrainConfig| {
            c.env = "gym:MiniGrid-MemoryS7-v0".into();
            c.gym = toml::from_str(
                "imports = [\"minigrid\"]\nwrappers = [\"minigrid.wrappers.ImgObsWrapper\"]\natari = false\nframe_stack = 2\nstep_timeout = 7.5\n[kwargs]\nsize = 11\n",
            )
            .unwrap();
        };
        // (env, algo, a change to its defaults)
        type Run<'a> = (&'a str, &'a str, &'a dyn Fn(&mut TrainConfig));
        let runs: [Run; 8] = [
            ("corridor-l10", "soap", &as_is),
            ("CartPole-v1", "ppo", &as_is),
            ("CartPole-v1", "ppo", &bridged),
            ("corridor-l3", "ppo-lstm", &as_is),
            ("corridor-l3", "ppoc", &as_is),
            // options.ppoc_baseline is only accepted for this variant.
            ("corridor-l3", "ppoc", &soap_rl_ppoc),
            ("CartPole-v1", "dac", &as_is),
            ("corridor-l3", "ppoem", &as_is),
        ];
        for (env, algo, tweak) in runs {
            let mut config = defaults(env, algo).expect("the defaults build");
            tweak(&mut config);
            config.ppo.target_kl = Some(0.015);
            let base = toml::Value::try_from(&config).unwrap();
            let mut all = Vec::new();
            leaves("", &base, &mut all);
            for (path, value) in all {
                let changed = perturbations(&value).into_iter().find_map(|v| {
                    let mut edited = base.clone();
                    set(&mut edited, &path, v);
                    let c: TrainConfig = edited.try_into().ok()?;
                    (c != config && c.validate().is_ok()).then_some(c)
                });
                match changed {
                    Some(c) => {
                        let back = TrainConfig::try_from(WireConfig::from(&c)).unwrap();
                        assert_eq!(back, c, "{env}/{algo}: {path} changed does not survive the wire");
                        checked.insert(path);
                    }
                    None => {
                        unchanged.insert(path);
                    }
                }
            }
        }
        // Keys no valid single change exists for in these configs (fixed by the env or algo).
        let expected_fixed: std::collections::BTreeSet<String> =
            ["algo", "env"].iter().map(|s| s.to_string()).collect();
        let untested: Vec<_> = unchanged
            .difference(&checked)
            .filter(|k| !expected_fixed.contains(*k))
            .collect();
        assert!(untested.is_empty(), "keys never changed validly: {untested:?}");
        // The walk itself: every section of the config, the gym bridge's included.
        for section in ["ppo.", "model.", "options.", "gym."] {
            assert!(
                checked.iter().any(|k| k.starts_with(section)),
                "no {section} key checked: {checked:?}"
            );
        }
    }

    #[test]
    fn round_trip_is_lossless_for_the_real_defaults() {
        let mut seen = 0;
        // HalfCheetah-v5 only builds with the mujoco feature; the others always do.
        for (env, algo) in [
            ("corridor-l20", "soap"),
            ("CartPole-v1", "ppoem"),
            ("CartPole-v1", "ppo"),
            ("corridor-l3", "ppo-lstm"),
            ("corridor-l3", "ppoc"),
            ("HalfCheetah-v5", "soap"),
        ] {
            let Some(mut config) = defaults(env, algo) else {
                assert_eq!(env, "HalfCheetah-v5", "{env} must build");
                continue;
            };
            config.seed = u64::MAX - 3;
            config.ppo.target_kl = Some(0.015);
            if env == "CartPole-v1" && algo == "ppo" {
                config.gym = toml::from_str(
                    "imports = [\"minigrid\"]\nwrappers = [\"minigrid.wrappers.ImgObsWrapper\"]\natari = false\nframe_stack = 2\nstep_timeout = 7.5\n[kwargs]\nsize = 11\n",
                )
                .unwrap();
            }
            let wire = WireConfig::from(&config);
            assert_eq!(TrainConfig::try_from(wire).unwrap(), config, "{env}");
            // Unequal trunks and both values of each model switch survive too.
            config.model.net_arch = NetArch {
                pi: vec![256, 128],
                vf: vec![7],
                transition: vec![3, 5, 9],
            };
            config.model.activation = match config.model.activation {
                Activation::Tanh => Activation::Relu,
                Activation::Relu => Activation::Tanh,
            };
            config.model.ortho_init = !config.model.ortho_init;
            config.model.action_head_gain = 0.7;
            config.options.switch_bias = -3.5;
            if config.algo.uses_transition() {
                config.options.transition_lr_scale = 2.5;
            }
            if config.algo == Algo::Ppoc {
                config.options.ppoc_variant = PpocVariant::SoapRl;
                config.options.ppoc_baseline = PpocBaseline::Option;
            }
            config.model.lstm_hidden_size += 5;
            config.model.enable_critic_lstm = !config.model.enable_critic_lstm;
            let wire = WireConfig::from(&config);
            assert_eq!(
                TrainConfig::try_from(wire).unwrap(),
                config,
                "{env} with a changed model"
            );
            seen += 1;
        }
        assert!(seen >= 3);
        if let Some(cheetah) = defaults("HalfCheetah-v5", "soap") {
            let back = TrainConfig::try_from(WireConfig::from(&cheetah)).unwrap();
            assert_eq!(
                back.model.activation,
                Activation::Relu,
                "the per-env network reaches actors"
            );
            assert_eq!(back.model.net_arch, NetArch::shared(vec![256, 256]));
            let (obs, act) = soap_envs::make_env("HalfCheetah-v5")
                .map(|e| (e.observation_space(), e.action_space()))
                .unwrap();
            let actor_spec = back.policy_spec(obs.clone(), act.clone(), None);
            assert_eq!(
                actor_spec,
                cheetah.policy_spec(obs, act, None),
                "the actor builds the learner's net"
            );
            assert_eq!(
                (actor_spec.pi_hidden.as_slice(), actor_spec.ortho_init),
                (&[256, 256][..], false)
            );
        }
        // A config from before the switch bias was on the wire reads the paper's −1.
        let mut old = WireConfig::from(&defaults("corridor-l20", "soap").unwrap());
        old.options.as_mut().unwrap().switch_bias = None;
        assert_eq!(TrainConfig::try_from(old).unwrap().options.switch_bias, -1.0);
        // One from before π_ψ's rate could be scaled reads the paper's single rate.
        let mut old = WireConfig::from(&defaults("corridor-l20", "soap").unwrap());
        old.options.as_mut().unwrap().transition_lr_scale = None;
        assert_eq!(TrainConfig::try_from(old).unwrap().options.transition_lr_scale, 1.0);
        let mut unknown = WireConfig::from(&defaults("corridor-l3", "ppoc").unwrap());
        unknown.options.as_mut().unwrap().ppoc_baseline = 9;
        assert_eq!(
            TrainConfig::try_from(unknown),
            Err(ConfigWireError::UnknownPpocBaseline(9))
        );
        let mut unknown = WireConfig::from(&defaults("corridor-l3", "ppoc").unwrap());
        unknown.options.as_mut().unwrap().ppoc_variant = 7;
        assert_eq!(
            TrainConfig::try_from(unknown),
            Err(ConfigWireError::UnknownPpocVariant(7))
        );
        // A config from before the variant was on the wire trains the authors' PPOC.
        let mut old = WireConfig::from(&defaults("corridor-l3", "ppoc").unwrap());
        old.options.as_mut().unwrap().ppoc_variant = 0;
        assert_eq!(
            TrainConfig::try_from(old).unwrap().options.ppoc_variant,
            PpocVariant::Authors
        );
        let cartpole = defaults("CartPole-v1", "soap").unwrap();
        assert!(
            matches!(cartpole.ppo.learning_rate, Schedule::Linear(_)),
            "a linear schedule was tested"
        );
    }

    #[test]
    fn refuses_invalid_values() {
        let good = WireConfig::from(&defaults("corridor-l20", "soap").unwrap());
        type Case = (WireConfig, fn(&ConfigWireError) -> bool);
        let cases: Vec<Case> = vec![
            (
                WireConfig {
                    algo: 9,
                    ..good.clone()
                },
                |e| matches!(e, ConfigWireError::UnknownAlgo(9)),
            ),
            (
                WireConfig {
                    algo: 0,
                    ..good.clone()
                },
                |e| matches!(e, ConfigWireError::UnknownAlgo(0)),
            ),
            (
                WireConfig {
                    ppo: None,
                    ..good.clone()
                },
                |e| matches!(e, ConfigWireError::Missing("ppo")),
            ),
            (
                {
                    let mut c = good.clone();
                    c.ppo.as_mut().unwrap().learning_rate = None;
                    c
                },
                |e| matches!(e, ConfigWireError::Missing("ppo.learning_rate")),
            ),
            (
                {
                    let mut c = good.clone();
                    c.ppo.as_mut().unwrap().clip_range = Some(WireSchedule {
                        kind: Some(schedule::Kind::Linear(f64::NAN)),
                    });
                    c
                },
                |e| {
                    matches!(
                        e,
                        ConfigWireError::Schedule {
                            field: "ppo.clip_range",
                            ..
                        }
                    )
                },
            ),
            (
                WireConfig {
                    model: None,
                    ..good.clone()
                },
                |e| matches!(e, ConfigWireError::Missing("model")),
            ),
            (
                {
                    let mut c = good.clone();
                    c.model.as_mut().unwrap().activation = 0;
                    c
                },
                |e| matches!(e, ConfigWireError::UnknownActivation(0)),
            ),
            (
                {
                    let mut c = good.clone();
                    // A zero width (an empty list is CnnPolicy's `net_arch = []`, allowed).
                    c.model.as_mut().unwrap().net_arch.as_mut().unwrap().vf = vec![64, 0];
                    c
                },
                |e| matches!(e, ConfigWireError::Invalid(m) if m.contains("model.net_arch.vf")),
            ),
            (
                {
                    let mut c = good.clone();
                    c.ppo.as_mut().unwrap().batch_size = 0;
                    c
                },
                |e| matches!(e, ConfigWireError::Invalid(m) if m.contains("batch_size")),
            ),
            (
                {
                    let mut c = good.clone();
                    c.ppo.as_mut().unwrap().gamma = 1.5;
                    c
                },
                |e| matches!(e, ConfigWireError::Invalid(_)),
            ),
            (
                {
                    let mut c = good.clone();
                    c.options.as_mut().unwrap().transition_lr_scale = Some(f64::NAN);
                    c
                },
                |e| matches!(e, ConfigWireError::Invalid(m) if m.contains("transition_lr_scale")),
            ),
        ];
        for (i, (wire, expected)) in cases.into_iter().enumerate() {
            let err = TrainConfig::try_from(wire).unwrap_err();
            assert!(expected(&err), "case {i}: {err:?}");
        }
    }
}
