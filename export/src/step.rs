//! The acting step as one graph: what the deterministic evaluation and the actors compute
//! for one observation per env, with the sampling noise as inputs so that zero noise is the
//! deterministic policy and drawn noise samples the policy (the Gumbel-max trick for
//! categorical draws, `μ + σ·ε` for Gaussians).
//!
//! Inputs (B is the batch, one row per env):
//! - `obs`: float32 B × obs_dim (a discrete observation as its index), or B × C × H × W frames
//!   with values 0..255; raw: the run's observation normaliser is part of the graph.
//! - `state`: float32 B × S, the carried memory: ζ for SOAP, PPOEM and PPO (S = n options),
//!   the one-hot of the committed option for PPOC and DAC (S = n), the LSTM states
//!   `[h_pi, c_pi, h_vf, c_vf]` for PPO-LSTM.
//! - `episode_start`: bool B, true where `obs` is an episode's first: the state is reset
//!   first (ζ = 1/n, LSTM states 0).
//! - `action_noise`: float32 B × A of Gumbel noise (discrete actions) or B × dim of standard
//!   normal noise (continuous actions); zeros give the mode.
//! - `option_noise`: float32 B × 2 × n of Gumbel noise for the option draws (the option to act
//!   with, then the soap-rl PPOC variant's next option); zeros give the modes.
//!
//! Outputs:
//! - `action`: int64 B, or float32 B × dim (unclipped; clip to the action space's bounds).
//! - `state_out`: float32 B × S, the state to pass with the next observation.
//! - `values`: float32 B × n, V(s, z) per option (B × 1 for PPO and PPO-LSTM).
//! - discrete actions: `log_probs` B × n × A, log π(a|s, z) per option, and `action_probs`
//!   B × A, the mixture Σ_z ζ(z)·π(a|s, z) the action is drawn from;
//! - continuous actions: `mean` B × n × dim and `log_std` n × dim per option;
//! - every algorithm but PPO-LSTM: `zeta` B × n, the option distribution acted with.
use soap_common::acting::HALF_LN_2PI;
use soap_common::model::layout::{NetLayout, LOG_STD};
use soap_common::model::named_tensor::read;
use soap_common::model::{ActionKind, Features, PolicySpec};
use soap_envs::Space;

use crate::graph::{Attr, Dim, Elem, Graph};
use crate::layers::{features, linear, normalize, one_hot, trunk, Params};
use crate::transition::{eye, psi, zeta_next};
use crate::{is_recurrent, lstm, obs_shape, option_critic, state_width, ExportError, ObsStats};

/// The graph's inputs, by value name.
struct Inputs {
    obs: String,
    state: String,
    start: String,
    action_noise: String,
    option_noise: String,
}

/// Declares the inputs of `spec`'s step.
fn inputs(g: &mut Graph, spec: &PolicySpec) -> Inputs {
    let batch_of = |dims: &[usize]| {
        std::iter::once(Dim::Batch)
            .chain(dims.iter().map(|&d| Dim::Fixed(d)))
            .collect::<Vec<_>>()
    };
    let n = spec.n_options;
    Inputs {
        obs: g.input("obs", Elem::F32, &batch_of(&obs_shape(spec)), "raw observations"),
        state: g.input("state", Elem::F32, &batch_of(&[state_width(spec)]), "carried memory"),
        start: g.input(
            "episode_start",
            Elem::Bool,
            &[Dim::Batch],
            "true at an episode's first observation",
        ),
        action_noise: g.input(
            "action_noise",
            Elem::F32,
            &batch_of(&[spec.action_params()]),
            "Gumbel (discrete) or standard normal (continuous) noise; zeros for the mode",
        ),
        option_noise: g.input(
            "option_noise",
            Elem::F32,
            &batch_of(&[2, n]),
            "Gumbel noise of the option draws; zeros for the modes",
        ),
    }
}

/// Builds the acting step of `spec` with the checkpoint's tensors `p` into `g`.
pub fn build(g: &mut Graph, p: Params, spec: &PolicySpec, norm: Option<&ObsStats>) -> Result<(), ExportError> {
    let n = spec.n_options;
    let recurrent = is_recurrent(spec);
    let input = inputs(g, spec);
    let obs = match norm {
        Some(stats) if matches!((spec.features, &spec.obs_space), (Features::Flatten, Space::Box { .. })) => {
            normalize(g, &input.obs, &stats.mean, &stats.var)
        }
        Some(_) => {
            return Err(ExportError::Unsupported(
                "observation normalisation of image or discrete observations".into(),
            ))
        }
        None => input.obs.clone(),
    };
    let feat = features(g, p, &obs, spec)?;
    let start = g.unsqueeze(&input.start, &[1]);
    let layout = NetLayout::of(spec);
    let width = state_width(spec);
    let reset_to = g.f32s(&[1, width], vec![if recurrent { 0.0 } else { 1.0 / n as f32 }; width]);
    let state = g.op("Where", &[&start, &reset_to, &input.state], vec![]);
    let noise = |g: &mut Graph, k: usize| {
        let row = g.slice(&input.option_noise, 1, k, k + 1);
        g.reshape(&row, &[-1, n as i64])
    };
    let noise = [noise(g, 0), noise(g, 1)];

    // The policy and value inputs, and the option distribution to act with.
    let (pi_in, vf_in, acting, lstm_state) = if recurrent {
        let step = lstm::step(g, p, &feat, &state, spec)?;
        let ones = g.f32s(&[1, 1], vec![1.0]);
        (step.actor, step.critic, ones, Some(step.state))
    } else {
        (feat.clone(), feat.clone(), state.clone(), None)
    };
    let committed = match (spec.option_critic, &layout.option_critic) {
        (Some(kind), Some(oc)) => Some(option_critic::commit(
            g,
            p,
            &feat,
            &state,
            [&noise[0], &noise[1]],
            kind,
            oc,
        )?),
        _ => None,
    };
    let acting = committed.as_ref().map_or(acting, |c| c.acting.clone());

    let h = trunk(g, p, &pi_in, &layout.policy)?;
    let head = linear(g, p, &h, &layout.action_head)?;
    let v = trunk(g, p, &vf_in, &layout.value)?;
    let values = linear(g, p, &v, &layout.value_head)?;
    let taken = match spec.action_kind() {
        ActionKind::Discrete(a_len) => discrete_action(g, &head, &acting, &input.action_noise, n, a_len),
        ActionKind::Continuous(dim) => {
            let log_std = read(p, LOG_STD, &[n, dim])?;
            gaussian_action(g, &head, log_std, &acting, [&noise[0], &input.action_noise], (n, dim))
        }
    };
    let n_dims = Dim::Fixed(n);
    g.output(
        &values,
        "values",
        Elem::F32,
        &[Dim::Batch, n_dims],
        "V(s, z) per option",
    );

    let state_out = match (lstm_state, committed) {
        (Some(s), _) => s,
        (None, Some(c)) => c.next,
        (None, None) => {
            let psi = match &layout.transition {
                Some(t) => psi(g, p, &feat, &taken.embed, spec, t)?,
                None => eye(g, n),
            };
            zeta_next(g, &acting, &taken.pi_a, &psi, n)
        }
    };
    if !recurrent {
        let dims = [Dim::Batch, n_dims];
        g.output(&acting, "zeta", Elem::F32, &dims, "the option distribution acted with");
    }
    let dims = [Dim::Batch, Dim::Fixed(width)];
    g.output(&state_out, "state_out", Elem::F32, &dims, "the state for the next step");
    Ok(())
}

/// The action a step took, as the belief update reads it.
struct Taken {
    /// π(a|s, z) of the action for every option (B × n).
    pi_a: String,
    /// The action as π_ψ embeds it: one-hot (B × A) or raw (B × dim).
    embed: String,
}

/// A discrete action: the argmax of log(Σ_z ζ(z)·π(·|s, z)) + Gumbel noise, with the outputs
/// `log_probs`, `action_probs` and `action`.
fn discrete_action(g: &mut Graph, head: &str, acting: &str, noise: &str, n: usize, a_len: usize) -> Taken {
    let logits = g.reshape(head, &[-1, n as i64, a_len as i64]);
    let log_probs = g.op("LogSoftmax", &[&logits], vec![("axis", Attr::Int(2))]);
    let probs = g.op("Exp", &[&log_probs], vec![]);
    let w = g.unsqueeze(acting, &[2]);
    let weighted = g.bin("Mul", &w, &probs);
    let mix = g.sum(&weighted, &[1], false);
    let log_mix = g.op("Log", &[&mix], vec![]);
    let score = g.bin("Add", &log_mix, noise);
    let action = g.argmax(&score, 1);
    let hot = one_hot(g, &action, a_len);
    let hot3 = g.unsqueeze(&hot, &[1]);
    let taken = g.bin("Mul", &probs, &hot3);
    let pi_a = g.sum(&taken, &[2], false);
    let dims = [Dim::Batch, Dim::Fixed(n), Dim::Fixed(a_len)];
    g.output(&log_probs, "log_probs", Elem::F32, &dims, "log π(a|s, z) per option");
    let dims = [Dim::Batch, Dim::Fixed(a_len)];
    g.output(&mix, "action_probs", Elem::F32, &dims, "Σ_z ζ(z)·π(a|s, z)");
    g.output(&action, "action", Elem::I64, &[Dim::Batch], "the action");
    Taken { pi_a, embed: hot }
}

/// A continuous action: the option z = argmax(log ζ + Gumbel noise), then μ_z + σ_z·ε
/// (`noise` = [option noise, ε]) and the checkpoint's `log_std` (n × dim), with the outputs `mean`, `log_std` and `action`; π(a|s, z) is
/// the Gaussian density in the acting loop's order of operations.
fn gaussian_action(
    g: &mut Graph,
    head: &str,
    log_std: Vec<f32>,
    acting: &str,
    noise: [&str; 2],
    (n, dim): (usize, usize),
) -> Taken {
    let mean = g.reshape(head, &[-1, n as i64, dim as i64]);
    let log_std = &g.f32s(&[n, dim], log_std);
    let log_zeta = g.op("Log", &[acting], vec![]);
    let score = g.bin("Add", &log_zeta, noise[0]);
    let z = g.argmax(&score, 1);
    let hot = one_hot(g, &z, n);
    let hot3 = g.unsqueeze(&hot, &[2]);
    let picked = g.bin("Mul", &mean, &hot3);
    let mean_z = g.sum(&picked, &[1], false);
    let ls_z = g.op("MatMul", &[&hot, log_std], vec![]);
    let std_z = g.op("Exp", &[&ls_z], vec![]);
    let step = g.bin("Mul", &std_z, noise[1]);
    let action = g.bin("Add", &mean_z, &step);
    let a3 = g.unsqueeze(&action, &[1]);
    let diff = g.bin("Sub", &a3, &mean);
    let neg_ls = g.op("Neg", &[log_std], vec![]);
    let inv_std = g.op("Exp", &[&neg_ls], vec![]);
    let x = g.bin("Mul", &diff, &inv_std);
    let half = g.scalar(-0.5);
    let hx = g.bin("Mul", &half, &x);
    let sq = g.bin("Mul", &hx, &x);
    let t = g.bin("Sub", &sq, log_std);
    let c = g.scalar(HALF_LN_2PI);
    let t = g.bin("Sub", &t, &c);
    let lp = g.sum(&t, &[2], false);
    let pi_a = g.op("Exp", &[&lp], vec![]);
    let (n, dim) = (Dim::Fixed(n), Dim::Fixed(dim));
    g.output(
        &mean,
        "mean",
        Elem::F32,
        &[Dim::Batch, n, dim],
        "Gaussian means per option",
    );
    g.output(log_std, "log_std", Elem::F32, &[n, dim], "log σ per option");
    g.output(
        &action,
        "action",
        Elem::F32,
        &[Dim::Batch, dim],
        "the action, unclipped",
    );
    Taken { pi_a, embed: action }
}
