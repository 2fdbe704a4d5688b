//! The acting loop (ARCHITECTURE.md, "Acting"): step K environments with batched inference,
//! carry each environment's acting memory (the causal option distribution ζ, a sampled option,
//! or an LSTM state: [`super::memory`]), and record one [`Rollout`].
//!
//! Per step and env: the memory's forward pass, sample a_t, record log π_θ(a_t|s_t,z) and Ψ_t,
//! then the memory moves on (for ζ: ζ_{t+1}(z') = Σ_z ζ_t(z) π_θ(a_t|s_t,z) Ψ_t[z,z'] / α_t);
//! it starts afresh after a done step. Vnext is filled as the next values arrive: 0 when terminated, V(final_obs) when truncated,
//! V(s_{t+1}) otherwise and the bootstrap V(s_T) after the last step.
use super::memory::{memory_of, Acted, ActingMemory};
use super::sampling::{gaussian_log_prob, mixture, sample_index, sample_option_gaussian};
use super::EpisodeStats;
use crate::model::{ActOut, InferenceNet, ModelError};
use crate::normalize::VecNormalize;
use crate::timing::{lap, PhaseTimes};
use crate::trajectory::{Rollout, RolloutShape};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use soap_envs::{EnvError, EpisodeInfo, Space, VecEnv, VecStep};
use std::time::Instant;

/// Environments, their ζ, the sampling RNGs and episode statistics: everything acting carries
/// from one rollout to the next (and into a checkpoint).
///
/// A collector may hold a slice `first_env..first_env + n_envs` of a run's environments. Each
/// env has its own seed and sampling RNG keyed by its global index, so K actors holding slices
/// of E envs act exactly as one collector of all E (docs/testing.md; ARCHITECTURE.md, "Sync and async modes").
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Collector {
    envs: VecEnv,
    n_options: usize,
    /// ζ per env, E×n.
    zeta: Vec<f32>,
    /// One sampling RNG per env (stream `ENV_RNG_STREAM + global index`).
    rngs: Vec<ChaCha8Rng>,
    stats: EpisodeStats,
    env_steps: u64,
    /// Global index of this collector's first env (0 unless it holds a slice).
    #[serde(default)]
    first_env: usize,
    /// Episodes that finished during the last [`Collector::collect`], with global env indices:
    /// what an actor reports with its chunk.
    #[serde(skip)]
    last_episodes: Vec<EpisodeInfo>,
    /// What episode returns are summed from, for the last [`Collector::collect`] (E×T,
    /// env-major), when the rollout's rewards are not it: the raw rewards when normalising,
    /// the game scores when the envs report games (whose training rewards may be clipped).
    /// What an actor sends so the learner can sum returns.
    #[serde(skip)]
    last_raw_reward: Vec<f32>,
    /// Game ends of the last [`Collector::collect`] (E×T) when the envs report games: where
    /// the learner ends an episode instead of at every (lost-life) done.
    #[serde(skip)]
    last_game_over: Vec<bool>,
    /// SB3 `VecNormalize` statistics when the run normalises (rl-zoo `normalize: true`): the
    /// policy and the rollout then see normalised observations and rewards, while the envs
    /// and the episode statistics keep raw ones.
    #[serde(default)]
    normalizer: Option<VecNormalize>,
    #[serde(skip)]
    scratch: Scratch,
    /// Seconds spent stepping envs and acting since the last [`Collector::take_times`], when
    /// someone reads them ([`Collector::measure_phases`]); an actor's collector reads no clock.
    #[serde(skip)]
    times: Option<PhaseTimes>,
    /// `ppo-lstm`: each env's LSTM state `[h_pi, c_pi, h_vf, c_vf]` (E × state_dim), the state
    /// the next step feeds in (zeroed after a done step; docs/comparison-algorithms.md, "Recurrent acting and
    /// state0"). Empty for
    /// feed-forward policies.
    #[serde(default)]
    lstm_state: Vec<f32>,
}

/// Per-step buffers, reused so a step allocates nothing after warm-up.
#[derive(Clone, Debug, Default)]
struct Scratch {
    act: ActOut,
    actions: Vec<f32>,
    env_actions: Vec<f32>,
    mix: Vec<f32>,
    final_obs: Vec<f32>,
    step: VecStep,
    /// Normalised observations handed to the policy and the rollout, and the done flags the
    /// normaliser reads.
    norm_obs: Vec<f32>,
    norm_final_obs: Vec<f32>,
    norm_done: Vec<bool>,
}

impl Collector {
    /// `n_envs` copies of `env_id`, env i first reset with seed + i; each env's sampling RNG is
    /// seeded from `seed` on its own stream, separate from the envs' and the learner's.
    pub fn new(env_id: &str, n_envs: usize, n_options: usize, seed: u64) -> Result<Self, EnvError> {
        Self::slice(env_id, 0, n_envs, n_options, seed)
    }

    /// Envs `first_env..first_env + n_envs` of a run seeded with `seed`: the same envs and
    /// sampling streams those indices have in [`Collector::new`] over the whole run.
    pub fn slice(env_id: &str, first_env: usize, n_envs: usize, n_options: usize, seed: u64) -> Result<Self, EnvError> {
        let envs = VecEnv::new(env_id, n_envs, seed.wrapping_add(first_env as u64)).map_err(|e| e.at_env(first_env))?;
        let rngs = (0..n_envs)
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(ENV_RNG_STREAM + (first_env + i) as u64);
                rng
            })
            .collect();
        let zeta = vec![1.0 / n_options as f32; n_envs * n_options];
        Ok(Self::of_parts(envs, first_env, n_options, zeta, rngs, Vec::new()))
    }

    /// A collector of envs `first_env..` in the given state, with nothing collected yet: no
    /// statistics, no normaliser, no phase times.
    fn of_parts(
        envs: VecEnv,
        first_env: usize,
        n_options: usize,
        zeta: Vec<f32>,
        rngs: Vec<ChaCha8Rng>,
        lstm_state: Vec<f32>,
    ) -> Self {
        Self {
            envs,
            n_options,
            zeta,
            rngs,
            stats: EpisodeStats::default(),
            env_steps: 0,
            first_env,
            last_episodes: Vec::new(),
            last_raw_reward: Vec::new(),
            last_game_over: Vec::new(),
            normalizer: None,
            scratch: Scratch::default(),
            times: None,
            lstm_state,
        }
    }

    /// Switches on SB3 `VecNormalize` with discount `gamma` (fresh statistics, updated with
    /// the current observations as SB3's reset does).
    pub fn normalized(mut self, gamma: f64) -> Self {
        let obs_dim = self.envs.observation_space().raw_dim();
        let mut norm = VecNormalize::new(obs_dim, self.envs.num_envs(), gamma);
        norm.observe_reset(self.envs.obs());
        self.normalizer = Some(norm);
        self
    }

    /// The normalisation state, when on (for checkpoints, reports and broadcasts).
    pub fn normalizer(&self) -> Option<&VecNormalize> {
        self.normalizer.as_ref()
    }

    /// Mutable normalisation state (to install statistics the learner broadcast).
    pub fn normalizer_mut(&mut self) -> Option<&mut VecNormalize> {
        self.normalizer.as_mut()
    }

    /// The rollout shape this collector fills with `n_steps` per env.
    pub fn shape(&self, n_steps: usize) -> RolloutShape {
        RolloutShape {
            n_envs: self.envs.num_envs(),
            n_steps,
            n_options: self.n_options,
            obs_dim: self.envs.observation_space().raw_dim(),
            act_dim: self.envs.action_space().raw_dim(),
            // The LSTM states' width once a recurrent policy acted; `collect` sets the width of
            // the policy's algorithm (DAC: n).
            state_dim: self.lstm_state.len() / self.envs.num_envs().max(1),
            frame_stack: self.envs.frame_stack(),
        }
    }

    /// Episode statistics so far.
    pub fn stats(&self) -> &EpisodeStats {
        &self.stats
    }

    /// Episodes finished during the last rollout, env indices global.
    pub fn last_episodes(&self) -> &[EpisodeInfo] {
        &self.last_episodes
    }

    /// What the last rollout's episode returns are summed from (env-major, as
    /// [`Rollout::reward`]): the game scores when the envs report games, else the raw rewards
    /// when normalising; `None` when the rollout's rewards are that already.
    pub fn last_raw_reward(&self) -> Option<&[f32]> {
        (self.normalizer.is_some() || self.envs.reports_games()).then_some(&self.last_raw_reward[..])
    }

    /// Where the last rollout's games ended (env-major, as [`Rollout::done`]) when the envs
    /// report games; `None` when every done ends an episode.
    pub fn last_game_over(&self) -> Option<&[bool]> {
        self.envs.reports_games().then_some(&self.last_game_over[..])
    }

    /// Environment steps taken so far (all envs).
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    /// The LSTM state each env will feed into its next step (E × state_dim; empty before a
    /// recurrent policy first acted).
    pub fn lstm_state(&self) -> &[f32] {
        &self.lstm_state
    }

    /// Envs this collector steps.
    pub fn num_envs(&self) -> usize {
        self.envs.num_envs()
    }

    /// Moves envs `at..` (local indices) into a collector of their own: the collector
    /// [`Collector::slice`] would have made of them, as it stands now (their envs, ζ, LSTM
    /// states and sampling RNGs), with no statistics of its own. What [`super::Lanes`] steps on
    /// another thread; [`Collector::rejoin`] takes it back.
    ///
    /// # Panics
    /// When normalising (every step updates the one normaliser with every env) or when a part
    /// would be empty.
    pub(super) fn split_off(&mut self, at: usize) -> Collector {
        assert!(
            self.normalizer.is_none(),
            "a normalising collector steps its envs together"
        );
        let n = self.n_options;
        let state_dim = self.lstm_state.len() / self.envs.num_envs();
        let mut tail = Self::of_parts(
            self.envs.split_off(at),
            self.first_env + at,
            n,
            self.zeta.split_off(at * n),
            self.rngs.split_off(at),
            self.lstm_state.split_off(at * state_dim),
        );
        tail.times = self.times.as_ref().map(|_| PhaseTimes::default());
        tail
    }

    /// Takes back `tails`, split off this collector's end in order, after this collector and
    /// each tail collected the same number of steps, joined in `rollout`: the collector is then
    /// the one that would have collected `rollout` alone. The finished episodes are put in the
    /// order one collector records them (by step, then env), and `stats` (the statistics from
    /// before the rollout) gets them in that order.
    pub(super) fn rejoin(&mut self, tails: Vec<Collector>, rollout: &Rollout, stats: EpisodeStats) {
        let mut episodes = std::mem::take(&mut self.last_episodes);
        for mut tail in tails {
            self.envs.append(tail.envs);
            self.zeta.append(&mut tail.zeta);
            self.rngs.append(&mut tail.rngs);
            self.lstm_state.append(&mut tail.lstm_state);
            self.env_steps += tail.env_steps;
            self.last_raw_reward.append(&mut tail.last_raw_reward);
            self.last_game_over.append(&mut tail.last_game_over);
            episodes.append(&mut tail.last_episodes);
            if let (Some(times), Some(part)) = (&mut self.times, &tail.times) {
                times.add(part);
            }
        }
        // Per env, its episodes in the order they ended; each ended at a step whose game ended.
        let first_env = self.first_env;
        let mut by_env = vec![std::collections::VecDeque::new(); self.envs.num_envs()];
        for ep in episodes {
            by_env[ep.env_index - first_env].push_back(ep);
        }
        let game_over = if self.envs.reports_games() {
            &self.last_game_over
        } else {
            &rollout.done
        };
        let shape = rollout.shape;
        for t in 0..shape.n_steps {
            for (e, queue) in by_env.iter_mut().enumerate() {
                if game_over[rollout.index(e, t)] {
                    self.last_episodes.extend(queue.pop_front());
                }
            }
        }
        // None are left unless a lane stopped early with an error; they are kept all the same.
        self.last_episodes.extend(by_env.into_iter().flatten());
        self.stats = stats;
        let local: Vec<EpisodeInfo> = (self.last_episodes.iter())
            .map(|ep| EpisodeInfo {
                env_index: ep.env_index - first_env,
                ..*ep
            })
            .collect();
        self.stats.extend(&local);
    }

    /// Fills `rollout` (whose shape must come from [`Collector::shape`]) with one rollout.
    ///
    /// A recurrent policy ([`InferenceNet::is_recurrent`]) carries each env's LSTM state
    /// across steps and rollouts; the rollout then records the state its streams start from
    /// (`state0`, setting `shape.state_dim`), so the learner can replay the sequences.
    pub fn collect(&mut self, policy: &InferenceNet, rollout: &mut Rollout) -> Result<(), ActingError> {
        let (zeta, lstm) = (std::mem::take(&mut self.zeta), std::mem::take(&mut self.lstm_state));
        let mut memory = memory_of(policy, self.n_options, zeta, lstm);
        let collected = self.collect_with(&mut *memory, policy, rollout);
        (self.zeta, self.lstm_state) = memory.into_state();
        collected
    }

    /// [`Collector::collect`] with the algorithm's acting memory.
    fn collect_with(
        &mut self,
        memory: &mut dyn ActingMemory,
        policy: &InferenceNet,
        rollout: &mut Rollout,
    ) -> Result<(), ActingError> {
        let mut clock = Instant::now();
        self.begin_rollout(memory, policy, rollout)?;
        let action_space = self.envs.action_space();
        for t in 0..rollout.shape.n_steps {
            self.act(memory, &action_space, rollout, t)?;
            let (act, actions) = (&self.scratch.act, &self.scratch.actions);
            let rngs = &mut self.rngs;
            memory.advance(Acted { act, actions, rngs }, rollout, t)?;
            add_lap(&mut self.times, &mut clock, |t| &mut t.policy_s);
            self.step_envs(&action_space, rollout, t)?;
            add_lap(&mut self.times, &mut clock, |t| &mut t.env_s);
            self.record_outcomes(memory, rollout, t)?;
        }
        let done = self.bootstrap_last(memory, rollout);
        add_lap(&mut self.times, &mut clock, |t| &mut t.policy_s);
        done
    }

    /// From now on, time env stepping and acting for [`Collector::take_times`].
    pub fn measure_phases(&mut self) {
        self.times.get_or_insert_with(PhaseTimes::default);
    }

    /// The seconds spent stepping envs and acting since the last call (`env_s`, `policy_s`;
    /// zero unless [`Collector::measure_phases`] was called).
    pub fn take_times(&mut self) -> PhaseTimes {
        self.times.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// Before the first step: scratch sizes, fresh memory for bridged envs restored from a
    /// checkpoint, and the state each stream starts from.
    fn begin_rollout(
        &mut self,
        memory: &mut dyn ActingMemory,
        policy: &InferenceNet,
        rollout: &mut Rollout,
    ) -> Result<(), ActingError> {
        let shape = rollout.shape;
        let (e_len, act_dim) = (shape.n_envs, shape.act_dim);
        self.scratch.actions.resize(e_len * act_dim, 0.0);
        self.last_episodes.clear();
        self.last_raw_reward.clear();
        self.last_game_over.clear();
        // Bridged envs restored from a checkpoint start new episodes.
        let first_env = self.first_env;
        for e in self.envs.restart_restored().map_err(|err| err.at_env(first_env))? {
            memory.reset(e);
        }
        let games = self.envs.reports_games();
        if self.normalizer.is_some() || games {
            self.last_raw_reward.resize(shape.len(), 0.0);
        }
        if games {
            self.last_game_over.resize(shape.len(), false);
        }
        rollout.shape.state_dim = policy.spec().chunk_state_dim();
        rollout.state0.clear();
        memory.record_start(&mut rollout.state0);
        Ok(())
    }

    /// Step `t`'s forward pass, what each env acts with, and action sampling, recorded with the
    /// observation, ζ and values into `rollout`.
    fn act(
        &mut self,
        memory: &mut dyn ActingMemory,
        action_space: &Space,
        rollout: &mut Rollout,
        t: usize,
    ) -> Result<(), ActingError> {
        let shape = rollout.shape;
        let (n, e_len) = (self.n_options, shape.n_envs);
        let (obs_dim, act_dim) = (shape.obs_dim, shape.act_dim);
        let s = &mut self.scratch;
        let obs = policy_obs(self.normalizer.as_ref(), self.envs.obs(), &mut s.norm_obs);
        memory.act(obs, &mut s.act, &mut self.rngs)?;
        for e in 0..e_len {
            let i = rollout.index(e, t);
            rollout.obs[i * obs_dim..(i + 1) * obs_dim].copy_from_slice(&obs[e * obs_dim..(e + 1) * obs_dim]);
            rollout.zeta[i * n..(i + 1) * n].copy_from_slice(memory.zeta(e));
            rollout.value[i * n..(i + 1) * n].copy_from_slice(&s.act.values[e * n..(e + 1) * n]);
            if t > 0 && !rollout.done[i - 1] {
                // Env e goes on from its previous step.
                let dst = &mut rollout.value_next[(i - 1) * n..i * n];
                memory.arrival(e, &s.act.values[e * n..(e + 1) * n], dst);
            }
            let action = &mut s.actions[e * act_dim..(e + 1) * act_dim];
            let log_pi = &mut rollout.log_pi[i * n..(i + 1) * n];
            let out = Sample {
                action,
                log_pi,
                mix: &mut s.mix,
            };
            sample_action(action_space, e, &s.act, memory.zeta(e), &mut self.rngs[e], out);
            rollout.actions[i * act_dim..(i + 1) * act_dim].copy_from_slice(action);
        }

        Ok(())
    }

    /// Steps every env with step `t`'s actions: statistics, raw rewards and game ends, the
    /// normaliser.
    fn step_envs(&mut self, action_space: &Space, rollout: &mut Rollout, t: usize) -> Result<(), ActingError> {
        let e_len = rollout.shape.n_envs;
        let first_env = self.first_env;
        let s = &mut self.scratch;
        clip_actions(action_space, &s.actions, &mut s.env_actions);
        self.envs
            .step(&s.env_actions, &mut s.step)
            .map_err(|err| err.at_env(first_env))?;
        self.env_steps += e_len as u64;
        self.stats.extend(&s.step.episodes);
        let first_env = self.first_env;
        self.last_episodes.extend(s.step.episodes.iter().map(|ep| EpisodeInfo {
            env_index: ep.env_index + first_env,
            ..*ep
        }));
        // The step's score is the raw reward for an env without games, so one copy serves
        // both the normalised runs and the game-reporting envs.
        if !self.last_raw_reward.is_empty() {
            for e in 0..e_len {
                self.last_raw_reward[rollout.index(e, t)] = s.step.score[e];
            }
        }
        // Sized at the rollout's start exactly when the envs report games.
        if !self.last_game_over.is_empty() {
            for e in 0..e_len {
                self.last_game_over[rollout.index(e, t)] = s.step.game_over[e];
            }
        }
        if let Some(norm) = &mut self.normalizer {
            // The rollout gets normalised rewards; the episode statistics above are raw.
            s.norm_done.clear();
            s.norm_done
                .extend((0..e_len).map(|e| s.step.terminated[e] || s.step.truncated[e]));
            norm.observe_step(self.envs.obs(), &mut s.step.reward, &s.norm_done);
        }

        Ok(())
    }

    /// Step `t`'s rewards and flags, the bootstrap of truncated episodes, and a fresh memory
    /// where an episode ended.
    fn record_outcomes(
        &mut self,
        memory: &mut dyn ActingMemory,
        rollout: &mut Rollout,
        t: usize,
    ) -> Result<(), ActingError> {
        let (n, e_len) = (self.n_options, rollout.shape.n_envs);
        let s = &mut self.scratch;
        record_outcome(rollout, t, &s.step, &mut s.final_obs);
        if !s.final_obs.is_empty() {
            // Truncated, not terminated: the episode would have gone on, so bootstrap from
            // the value of its last observation (SB3 does the same through the reward).
            let final_obs = policy_obs(self.normalizer.as_ref(), &s.final_obs, &mut s.norm_final_obs);
            memory.values(final_obs, Some(&s.step.truncated), &mut s.act)?;
            let mut j = 0;
            for e in 0..e_len {
                if s.step.truncated[e] {
                    let i = rollout.index(e, t);
                    memory.bootstrap(&s.act, j, true, &mut rollout.value_next[i * n..(i + 1) * n]);
                    j += 1;
                }
            }
        }
        for e in (0..e_len).filter(|&e| rollout.done[rollout.index(e, t)]) {
            memory.reset(e);
        }
        Ok(())
    }

    /// V(s_T) for streams whose last step did not end an episode.
    fn bootstrap_last(&mut self, memory: &mut dyn ActingMemory, rollout: &mut Rollout) -> Result<(), ActingError> {
        let shape = rollout.shape;
        let (n, e_len, t_len) = (self.n_options, shape.n_envs, shape.n_steps);
        let s = &mut self.scratch;
        let obs = policy_obs(self.normalizer.as_ref(), self.envs.obs(), &mut s.norm_obs);
        memory.values(obs, None, &mut s.act)?;
        for e in 0..e_len {
            let i = rollout.index(e, t_len - 1);
            if !rollout.done[i] {
                memory.bootstrap(&s.act, e, false, &mut rollout.value_next[i * n..(i + 1) * n]);
            }
        }
        Ok(())
    }
}

/// Samples env `e`'s action (ARCHITECTURE.md, "Sampling": the mixture Σ_z ζ(z) π_θ(·|s,z) for
/// discrete actions; z ~ ζ then that option's Gaussian for Box actions) into `out.action`, and
/// records log π_θ(a|s,z) for every option into `out.log_pi`.
fn sample_action(space: &Space, e: usize, act: &ActOut, zeta: &[f32], rng: &mut ChaCha8Rng, out: Sample<'_>) {
    let Sample { action, log_pi, mix } = out;
    let n = zeta.len();
    match space {
        Space::Discrete(a_len) => {
            let dist = &act.dist[e * n * a_len..(e + 1) * n * a_len];
            mix.resize(*a_len, 0.0);
            mixture(zeta, dist, mix);
            let a = sample_index(mix, rng.random::<f64>());
            action[0] = a as f32;
            for (z, lp) in log_pi.iter_mut().enumerate() {
                *lp = dist[z * a_len + a];
            }
        }
        Space::Box { .. } => {
            let act_dim = action.len();
            let means = &act.dist[e * n * act_dim..(e + 1) * n * act_dim];
            sample_option_gaussian(zeta, means, &act.log_std, rng, action);
            for (z, lp) in log_pi.iter_mut().enumerate() {
                let r = z * act_dim..(z + 1) * act_dim;
                *lp = gaussian_log_prob(action, &means[r.clone()], &act.log_std[r]);
            }
        }
    }
}

/// Where [`sample_action`] writes.
struct Sample<'a> {
    /// The action (act_dim).
    action: &'a mut [f32],
    /// log π_θ(a|s,z) for every option (n).
    log_pi: &'a mut [f32],
    /// Scratch for a discrete mixture.
    mix: &'a mut Vec<f32>,
}

/// Writes step `t`'s rewards and flags into `rollout`; an ended episode gets Vnext = 0
/// (terminated; a truncated one is overwritten with V(final_obs) by the caller, whose final
/// observations are gathered into `final_obs`).
fn record_outcome(rollout: &mut Rollout, t: usize, step: &VecStep, final_obs: &mut Vec<f32>) {
    let (n, obs_dim) = (rollout.shape.n_options, rollout.shape.obs_dim);
    final_obs.clear();
    for e in 0..rollout.shape.n_envs {
        let i = rollout.index(e, t);
        let (term, trunc) = (step.terminated[e], step.truncated[e]);
        rollout.reward[i] = step.reward[e];
        rollout.terminated[i] = term;
        rollout.truncated[i] = trunc;
        rollout.done[i] = term || trunc;
        if term || trunc {
            rollout.value_next[i * n..(i + 1) * n].fill(0.0);
        }
        if trunc {
            final_obs.extend_from_slice(&step.final_obs[e * obs_dim..(e + 1) * obs_dim]);
        }
    }
}

/// What the policy sees of raw observations: normalised into `buf` when normalising, else
/// the raw ones.
pub(super) fn policy_obs<'a>(normalizer: Option<&VecNormalize>, raw: &'a [f32], buf: &'a mut Vec<f32>) -> &'a [f32] {
    match normalizer {
        Some(norm) => {
            norm.normalize_obs(raw, buf);
            buf
        }
        None => raw,
    }
}

/// First ChaCha stream of the per-env sampling RNGs: far above the learner's streams (0–2).
const ENV_RNG_STREAM: u64 = 1 << 32;

/// Why a rollout could not be collected.
#[derive(Debug, thiserror::Error)]
pub enum ActingError {
    /// An environment rejected a step.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The policy's forward pass rejected its input (a spec/env mismatch).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The policy is not of a kind the caller can play (say, an option table of an LSTM).
    #[error("{0}")]
    Unsupported(String),
}

/// Clips continuous actions to the space bounds for the env (the policy's log-prob uses the
/// unclipped action, as SB3 does); discrete actions pass through.
pub(crate) fn clip_actions(space: &Space, actions: &[f32], out: &mut Vec<f32>) {
    out.clear();
    out.extend_from_slice(actions);
    if let Space::Box { low, high } = space {
        let d = low.len();
        for (k, a) in out.iter_mut().enumerate() {
            *a = a.clamp(low[k % d], high[k % d]);
        }
    }
}

/// Adds the time since `clock` to the phase `part` picks, when phases are measured (the clock is
/// read only then).
fn add_lap(times: &mut Option<PhaseTimes>, clock: &mut Instant, part: fn(&mut PhaseTimes) -> &mut f64) {
    if let Some(times) = times {
        *part(times) += lap(clock);
    }
}
#[cfg(test)]
mod tests {
    use super::super::sampled_option::committed;
    use super::*;
    use crate::candle_nn::VarMap;
    use crate::model::{OptionPolicy, PolicySpec};
    use soap_envs::{make_env, Environment};

    fn policy(env_id: &str, n: usize) -> InferenceNet {
        let env = make_env(env_id).unwrap();
        let spec = PolicySpec::new(n, env.observation_space(), env.action_space());
        let varmap = VarMap::new();
        OptionPolicy::new(&spec, &varmap, 7).unwrap();
        InferenceNet::from_varmap(&spec, &varmap).unwrap()
    }

    /// Slices of a run's envs, collected separately, give exactly the whole collector's rollout:
    /// what lets K actors reproduce single-process training.
    #[test]
    fn slices_act_like_the_whole() {
        for env_id in ["corridor-l4", "CartPole-v1"] {
            let net = policy(env_id, 3);
            let mut whole = Collector::new(env_id, 5, 3, 11).unwrap();
            let mut parts = [
                Collector::slice(env_id, 0, 2, 3, 11).unwrap(),
                Collector::slice(env_id, 2, 3, 3, 11).unwrap(),
            ];
            let t_len = 40;
            let mut all = Rollout::new(whole.shape(t_len));
            let mut pieces: Vec<Rollout> = parts.iter().map(|c| Rollout::new(c.shape(t_len))).collect();
            for _ in 0..3 {
                whole.collect(&net, &mut all).unwrap();
                for (c, r) in parts.iter_mut().zip(&mut pieces) {
                    c.collect(&net, r).unwrap();
                }
                // Env-major layout: the whole rollout is the pieces' fields concatenated.
                let cat = |f: fn(&Rollout) -> &Vec<f32>| pieces.iter().flat_map(|r| f(r).clone()).collect::<Vec<f32>>();
                assert_eq!(all.actions, cat(|r| &r.actions), "{env_id}");
                assert_eq!(all.obs, cat(|r| &r.obs), "{env_id}");
                assert_eq!(all.zeta, cat(|r| &r.zeta), "{env_id}");
                assert_eq!(all.value_next, cat(|r| &r.value_next), "{env_id}");
                let done: Vec<bool> = pieces.iter().flat_map(|r| r.done.clone()).collect();
                assert_eq!(all.done, done, "{env_id}");
            }
        }
    }

    /// PPOC (both forms) and DAC (docs/comparison-algorithms.md, "Acting with a sampled option"): the sampled options
    /// follow the per-env
    /// RNGs, so slices act as the whole too, ζ is always a one-hot of the acted option, and the
    /// state0 of those that draw before acting (the option before each rollout, zeros at an
    /// episode start) is the whole's split by env.
    #[test]
    fn sampled_options_act_like_the_whole() {
        use crate::model::OptionCritic;
        for kind in [OptionCritic::PpocSharedBeta, OptionCritic::Ppoc, OptionCritic::Dac] {
            let env = make_env("corridor-l4").unwrap();
            let mut spec = PolicySpec::new(3, env.observation_space(), env.action_space());
            spec.with_transition = false;
            spec.option_critic = Some(kind);
            let varmap = VarMap::new();
            OptionPolicy::new(&spec, &varmap, 7).unwrap();
            let net = InferenceNet::from_varmap(&spec, &varmap).unwrap();
            let mut whole = Collector::new("corridor-l4", 5, 3, 11).unwrap();
            let mut parts = [
                Collector::slice("corridor-l4", 0, 2, 3, 11).unwrap(),
                Collector::slice("corridor-l4", 2, 3, 3, 11).unwrap(),
            ];
            let mut all = Rollout::new(whole.shape(7));
            let mut pieces: Vec<Rollout> = parts.iter().map(|c| Rollout::new(c.shape(7))).collect();
            for _ in 0..4 {
                whole.collect(&net, &mut all).unwrap();
                for (c, r) in parts.iter_mut().zip(&mut pieces) {
                    c.collect(&net, r).unwrap();
                }
                assert_eq!(all, Rollout::concat(&pieces), "{kind:?}");
                assert!(
                    all.zeta.chunks(3).all(|z| committed(z).is_some()),
                    "{kind:?}: one-hot ζ"
                );
                let before = kind.draws_before_acting();
                assert_eq!(all.shape.state_dim, if before { 3 } else { 0 });
                assert_eq!(all.state0.len(), all.shape.n_envs * all.shape.state_dim);
            }
            if kind.draws_before_acting() {
                // Episodes of 5 steps in chunks of 7: some chunk starts mid-episode.
                assert!(all.state0.contains(&1.0));
            }
        }
    }

    /// A recurrent (ppo-lstm) policy: slices act like the whole, `state0` included, and
    /// replaying each stream from its `state0` (zeroing the state after each done, as the
    /// learner does) reproduces the recorded log-probabilities and values bit for bit, so
    /// `state0` is all the learner needs of the actor's LSTM states.
    #[test]
    fn recurrent_state0_reproduces_the_acting_states() {
        let env_id = "corridor-l4";
        let env = make_env(env_id).unwrap();
        let mut spec = PolicySpec::new(1, env.observation_space(), env.action_space());
        spec.with_transition = false;
        spec.lstm_hidden_size = 8;
        let varmap = VarMap::new();
        OptionPolicy::new(&spec, &varmap, 7).unwrap();
        let net = InferenceNet::from_varmap(&spec, &varmap).unwrap();
        let mut whole = Collector::new(env_id, 3, 1, 11).unwrap();
        let mut parts = [
            Collector::slice(env_id, 0, 1, 1, 11).unwrap(),
            Collector::slice(env_id, 1, 2, 1, 11).unwrap(),
        ];
        let t_len = 7; // not a multiple of the episode length: episodes cross chunk ends
        let mut all = Rollout::new(whole.shape(t_len));
        let mut pieces: Vec<Rollout> = parts.iter().map(|c| Rollout::new(c.shape(t_len))).collect();
        let d = spec.state_dim();
        for round in 0..3 {
            let carried = whole.lstm_state().to_vec();
            whole.collect(&net, &mut all).unwrap();
            assert_eq!(all.shape.state_dim, d);
            if round > 0 {
                assert_eq!(all.state0, carried, "state0 is the state carried from the last chunk");
                assert!(all.state0.iter().any(|&x| x != 0.0), "mid-episode states are carried");
            }
            for (c, r) in parts.iter_mut().zip(&mut pieces) {
                c.collect(&net, r).unwrap();
            }
            assert_eq!(Rollout::concat(&pieces), all);
            let mut out = ActOut::default();
            for e in 0..3 {
                let mut state = all.state0[e * d..(e + 1) * d].to_vec();
                for t in 0..t_len {
                    let i = all.index(e, t);
                    if t > 0 && all.done[i - 1] {
                        state.fill(0.0);
                    }
                    net.act_recurrent(&all.obs[i..i + 1], &mut state, &mut out).unwrap();
                    assert_eq!(out.values[0], all.value[i], "env {e} step {t}");
                    assert_eq!(out.dist[all.actions[i] as usize], all.log_pi[i], "env {e} step {t}");
                }
            }
        }
    }

    /// With normalisation on, the rollout holds SB3-normalised observations and rewards, the
    /// episode statistics raw returns, and the statistics survive a checkpoint round trip.
    #[test]
    fn normalised_rollouts_hold_normalised_values() {
        let net = policy("CartPole-v1", 2);
        let mut c = Collector::new("CartPole-v1", 4, 2, 5).unwrap().normalized(0.99);
        let mut r = Rollout::new(c.shape(256));
        c.collect(&net, &mut r).unwrap();
        assert!(r.obs.iter().all(|o| o.abs() <= 10.0));
        let dim = 4;
        for j in 0..dim {
            let col: Vec<f64> = r.obs.iter().skip(j).step_by(dim).map(|&o| o as f64).collect();
            let mean = col.iter().sum::<f64>() / col.len() as f64;
            let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / col.len() as f64;
            assert!(
                mean.abs() < 0.5 && (0.3..2.0).contains(&var),
                "component {j}: {mean} {var}"
            );
        }
        // CartPole pays 1 per step; normalised it is 1/σ_R, below 1 once returns spread.
        assert!(r.reward.iter().all(|&x| x > 0.0) && r.reward[r.reward.len() - 1] < 1.0);
        // A CartPole episode lasts at least 8 steps, so its raw return is at least 8.
        assert!(c.stats().total() > 0 && c.stats().mean_return() >= 8.0, "raw returns");
        let mut back: Collector = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
        assert_eq!(back.normalizer(), c.normalizer());
        let mut r2 = Rollout::new(back.shape(32));
        let mut r1 = Rollout::new(c.shape(32));
        c.collect(&net, &mut r1).unwrap();
        back.collect(&net, &mut r2).unwrap();
        assert_eq!(r1.obs, r2.obs);
        assert_eq!(r1.reward, r2.reward);
    }

    /// Continuous actions: the rollout keeps the unclipped Gaussian sample and its per-option
    /// log-densities (the env gets the clipped action).
    #[cfg(feature = "mujoco")]
    #[test]
    fn continuous_actions_are_recorded_unclipped_with_their_log_probs() {
        let net = policy("HalfCheetah-v5", 2);
        let mut c = Collector::new("HalfCheetah-v5", 2, 2, 3).unwrap();
        let mut r = Rollout::new(c.shape(50));
        c.collect(&net, &mut r).unwrap();
        let dim = 6;
        assert!(r.actions.iter().any(|a| a.abs() > 1.0), "σ = 1 samples leave [−1, 1]");
        let mut out = ActOut::default();
        for i in 0..r.shape.len() {
            net.act_step(&r.obs[i * 17..(i + 1) * 17], &mut out).unwrap();
            let a = &r.actions[i * dim..(i + 1) * dim];
            for z in 0..2 {
                let want = gaussian_log_prob(
                    a,
                    &out.dist[z * dim..(z + 1) * dim],
                    &out.log_std[z * dim..(z + 1) * dim],
                );
                assert!((r.log_pi[i * 2 + z] - want).abs() < 1e-4, "step {i} option {z}");
            }
        }
        let mut clipped = Vec::new();
        clip_actions(&c.envs.action_space(), &r.actions, &mut clipped);
        assert!(clipped.iter().all(|a| a.abs() <= 1.0));
    }
}
