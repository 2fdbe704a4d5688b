//! Deterministic evaluation (ARCHITECTURE.md, "Deterministic evaluation"): discrete actions take the argmax of the
//! mixture
//! Σ_z ζ(z) π(·|s, z); continuous actions take the mean action of the option argmax ζ. ζ is
//! still tracked with the taken action, so the agent keeps its memory across the episode.
//! PPOC/DAC carry a committed option instead, chosen and switched by the mode of its
//! distribution (the argmax of π_Ω at a start, of the option-transition row otherwise).
//!
//! A recurrent (`ppo-lstm`) policy carries its LSTM state through the episode and starts the
//! next one from zero (docs/comparison-algorithms.md, "Recurrent acting and state0"); with one option its "mixture" is
//! its policy.
//!
//! Observations are normalised with the run's statistics when it has them, which stay frozen
//! (SB3's `VecNormalize.training = False`).
use super::collector::{clip_actions, policy_obs};
use super::sampled_option::{advance_option, choose_option};
use super::sampling::{argmax, gaussian_log_prob, mixture};
use super::ActingError;
use crate::model::{ActOut, InferenceNet};
use crate::normalize::VecNormalize;
use crate::option_math::zeta_step;
use soap_envs::{EpisodeInfo, Frame, Space, VecEnv, VecStep};
use std::ops::ControlFlow;

/// What an evaluation's episodes come to: SB3's `evaluate_policy` figures (the population
/// std, as numpy's default), computed in one place so `learner eval` and the evaluations during
/// training report the same numbers for the same episodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalSummary {
    /// Mean undiscounted return.
    pub mean_return: f64,
    /// Standard deviation of the returns (divided by the count).
    pub std_return: f64,
    /// Mean episode length in agent steps.
    pub mean_len: f64,
}

impl EvalSummary {
    /// The figures of `episodes` (zeros for none).
    pub fn of(episodes: &[EpisodeInfo]) -> Self {
        let n = episodes.len().max(1) as f64;
        let mean = episodes.iter().map(|e| e.ret).sum::<f64>() / n;
        let std = (episodes.iter().map(|e| (e.ret - mean).powi(2)).sum::<f64>() / n).sqrt();
        let mean_len = episodes.iter().map(|e| e.len as f64).sum::<f64>() / n;
        Self {
            mean_return: mean,
            std_return: std,
            mean_len,
        }
    }
}

/// Plays `episodes` episodes of `env_id` (first reset with `seed`) with the deterministic
/// policy and returns them.
pub fn evaluate(
    env_id: &str,
    policy: &InferenceNet,
    normalizer: Option<&VecNormalize>,
    episodes: usize,
    seed: u64,
) -> Result<Vec<EpisodeInfo>, ActingError> {
    play(
        env_id,
        policy,
        normalizer,
        Until::Episodes(episodes),
        seed,
        false,
        &mut |_| ControlFlow::Continue(()),
    )
}

/// When [`play`] stops.
#[derive(Clone, Copy, Debug)]
pub enum Until {
    /// After this many finished episodes.
    Episodes(usize),
    /// After this many steps.
    Steps(usize),
}

/// One step of [`play`], as an observer sees it.
pub struct Played<'a> {
    /// The env's raw observation (before the normaliser).
    pub obs: &'a [f32],
    /// Whether `obs` is an episode's first (the state was reset).
    pub episode_start: bool,
    /// Whether `obs` starts a reported episode: the same as `episode_start`, except on envs
    /// that report games beneath the training episodes (Atari: a lost life starts a training
    /// episode, a game over a reported one).
    pub reported_start: bool,
    /// The carried state the step started from: ζ (or the committed option's one-hot, or the
    /// uniform 1/n at a start), or the LSTM states of a recurrent policy.
    pub state: &'a [f32],
    /// The policy's outputs at `obs`.
    pub out: &'a ActOut,
    /// The option distribution acted with (after PPOC/DAC chose their option).
    pub zeta: &'a [f32],
    /// The action taken (an index as a float for discrete actions), unclipped.
    pub action: &'a [f32],
    /// The state after the step, before any reset at an episode end.
    pub state_out: &'a [f32],
    /// The env's picture of `obs` when [`play`] renders and the env has pictures.
    pub frame: Option<&'a Frame>,
}

/// Plays the deterministic policy on one env of `env_id` (first reset with `seed`) until
/// `until`, showing every step to `observer` (with the env's picture of it when `render`),
/// which can end the play early (`ControlFlow::Break`); returns the finished episodes (at
/// most the number asked for).
pub fn play(
    env_id: &str,
    policy: &InferenceNet,
    normalizer: Option<&VecNormalize>,
    until: Until,
    seed: u64,
    render: bool,
    observer: &mut dyn FnMut(&Played) -> ControlFlow<()>,
) -> Result<Vec<EpisodeInfo>, ActingError> {
    let mut env = VecEnv::new(env_id, 1, seed)?;
    let n = policy.spec().n_options;
    let space = env.action_space();
    let act_dim = space.raw_dim();
    let mut zeta = vec![1.0 / n as f32; n];
    let (mut out, mut step, mut obs_buf) = (ActOut::default(), VecStep::default(), Vec::new());
    let (mut action, mut env_action, mut psi) = (vec![0.0f32; act_dim], Vec::new(), vec![0.0f32; n * n]);
    let (mut pi_a, mut zeta_next, mut mix) = (vec![0.0f32; n], vec![0.0f32; n], Vec::new());
    let mut finished = Vec::new();
    let mut lstm_state = vec![0.0f32; policy.spec().state_dim()];
    let (mut state_in, mut zeta_acted) = (Vec::new(), Vec::new());
    let (mut steps, mut episode_start, mut reported_start) = (0usize, true, true);
    let done = |finished: &Vec<EpisodeInfo>, steps: usize| match until {
        Until::Episodes(k) => finished.len() >= k,
        Until::Steps(k) => steps >= k,
    };
    while !done(&finished, steps) {
        let frame = if render { env.render(0)? } else { None };
        let obs = policy_obs(normalizer, env.obs(), &mut obs_buf);
        state_in.clear();
        if policy.is_recurrent() {
            state_in.extend_from_slice(&lstm_state);
            policy.act_recurrent(obs, &mut lstm_state, &mut out)?;
        } else {
            state_in.extend_from_slice(&zeta);
            policy.act_step(obs, &mut out)?;
        }
        // PPOC/DAC (docs/comparison-algorithms.md, "Acting with a sampled option"): the carried option, chosen and
        // switched by the mode.
        let sampled = policy.spec().option_critic;
        if let Some(kind) = sampled {
            choose_option(kind, &out, 0, &mut zeta, &mut |w| argmax(w), &mut psi);
        }
        zeta_acted.clone_from(&zeta);
        match &space {
            Space::Discrete(a_len) => {
                mix.resize(*a_len, 0.0);
                mixture(&zeta, &out.dist[..n * a_len], &mut mix);
                let a = argmax(&mix);
                action[0] = a as f32;
                for (z, p) in pi_a.iter_mut().enumerate() {
                    *p = out.dist[z * a_len + a].exp();
                }
            }
            Space::Box { .. } => {
                let z = argmax(&zeta);
                action.copy_from_slice(&out.dist[z * act_dim..(z + 1) * act_dim]);
                for (zz, p) in pi_a.iter_mut().enumerate() {
                    let r = zz * act_dim..(zz + 1) * act_dim;
                    *p = gaussian_log_prob(&action, &out.dist[r.clone()], &out.log_std[r]).exp();
                }
            }
        }
        if let Some(kind) = sampled {
            advance_option(kind, &mut zeta, &psi, &mut |w| argmax(w));
        } else {
            policy.transition_after_act(&out, &action, &mut psi)?;
            zeta_step(&zeta, &pi_a, &psi, &mut zeta_next);
            zeta.copy_from_slice(&zeta_next);
        }
        let seen = observer(&Played {
            obs: env.obs(),
            episode_start,
            reported_start,
            state: &state_in,
            out: &out,
            zeta: &zeta_acted,
            action: &action,
            state_out: if policy.is_recurrent() { &lstm_state } else { &zeta },
            frame: frame.as_ref(),
        });
        if seen.is_break() {
            break;
        }
        clip_actions(&space, &action, &mut env_action);
        env.step(&env_action, &mut step)?;
        steps += 1;
        episode_start = step.terminated[0] || step.truncated[0];
        reported_start = !step.episodes.is_empty();
        if episode_start {
            zeta.fill(1.0 / n as f32);
            lstm_state.fill(0.0);
        }
        finished.extend_from_slice(&step.episodes);
    }
    if let Until::Episodes(k) = until {
        finished.truncate(k);
    }
    Ok(finished)
}
