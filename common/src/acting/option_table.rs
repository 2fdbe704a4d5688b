//! What each option does where: a trained option policy played for some episodes, tabulated per
//! distinct observation (docs/results/soap-seed-search.md, "Why seeds miss", `learner inspect`).
//!
//! For a memory task this is the diagnosis of a run: at each observation it lists every option's
//! action distribution π_θ(·|s,z) and value V(s,z), the belief ζ_t on arrival (eq. 19) overall
//! and split by the episode's first observation (the cue of a memory task), and the option
//! transition Ψ_t[z,z'] = π_ψ(z'|s,z,a) the taken actions produced. On the corridor, options
//! that all give the same answer at the white cell, or a cue that reaches the white cell with the
//! same ζ whichever colour it was, are the two ways a seed misses.
//!
//! Actions are sampled from the mixture Σ_z ζ(z)·π_θ(·|s,z) as in training (ARCHITECTURE.md, "Sampling")
//! or, when asked, its argmax as `learner eval` plays ("Deterministic evaluation"); ζ follows eq. 19 with the taken
//! action either way and restarts at 1/n with each episode.
use std::collections::HashMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::collector::policy_obs;
use super::sampling::{argmax, mixture, sample_index};
use super::ActingError;
use crate::model::{ActOut, InferenceNet};
use crate::normalize::VecNormalize;
use crate::option_math::zeta_step;
use soap_envs::{EpisodeInfo, Space, VecEnv, VecStep};

/// Distinct observations tabulated at most; visits to further ones are only counted, so that an
/// env whose observations never repeat (MuJoCo) costs bounded memory.
pub const MAX_OBSERVATIONS: usize = 4096;

/// One distinct observation and what the policy does there.
#[derive(Clone, Debug, Serialize)]
pub struct ObservationRow {
    /// The raw observation (before any normalisation).
    pub obs: Vec<f32>,
    /// Steps taken from this observation.
    pub visits: u64,
    /// π_θ(a|s,z) as probabilities, n × |A| row-major (a function of s alone: the policy is
    /// not recurrent).
    pub pi: Vec<f32>,
    /// V(s,z), n.
    pub values: Vec<f32>,
    /// Mean ζ_t on arrival, n.
    pub zeta: Vec<f64>,
    /// Mean Ψ_t[z,z'] after the taken actions, n × n row-major (row z sums to 1).
    pub psi: Vec<f64>,
    /// Mean ζ_t on arrival split by the episode's first observation, in order of first visit.
    pub zeta_by_first: Vec<ZetaGroup>,
    #[serde(skip)]
    first_index: HashMap<usize, usize>,
}

/// Mean ζ on arrival at one observation over the episodes that began at one observation.
#[derive(Clone, Debug, Serialize)]
pub struct ZetaGroup {
    /// Row (in [`OptionTable::rows`]) of the episodes' first observation.
    pub first: usize,
    /// Visits in this group.
    pub visits: u64,
    /// Mean ζ_t on arrival, n.
    pub zeta: Vec<f64>,
}

/// The tabulated play of a policy.
#[derive(Clone, Debug, Serialize)]
pub struct OptionTable {
    /// Number of options n.
    pub n_options: usize,
    /// Number of discrete actions |A|.
    pub n_actions: usize,
    /// Whether actions were the mixture's argmax (else sampled).
    pub deterministic: bool,
    /// Distinct observations in order of first visit (at most [`MAX_OBSERVATIONS`]).
    pub rows: Vec<ObservationRow>,
    /// Steps from observations past [`MAX_OBSERVATIONS`], not tabulated.
    pub untabulated_visits: u64,
    /// The episodes played.
    #[serde(skip)]
    pub episodes: Vec<EpisodeInfo>,
}

impl OptionTable {
    /// Row indices by visits, most visited first (ties in order of first visit).
    pub fn by_visits(&self) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.rows.len()).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(self.rows[i].visits));
        order
    }
}

/// Plays `episodes` episodes of `env_id` (first reset with `seed`) with `policy` and tabulates
/// them per observation. The policy must be a SOAP/PPOEM/PPO option policy (no LSTM, no
/// option-critic heads) over discrete actions: those are the ones whose options ζ describes.
pub fn option_table(
    env_id: &str,
    policy: &InferenceNet,
    normalizer: Option<&VecNormalize>,
    episodes: usize,
    seed: u64,
    deterministic: bool,
) -> Result<OptionTable, ActingError> {
    let spec = policy.spec();
    let unsupported = |what: &str| ActingError::Unsupported(what.to_string());
    if policy.is_recurrent() {
        return Err(unsupported("an LSTM policy has no option belief to tabulate"));
    }
    if spec.option_critic.is_some() {
        return Err(unsupported("PPOC/DAC carry a sampled option, not a belief ζ"));
    }
    let Space::Discrete(a_len) = spec.action_space else {
        return Err(unsupported("the option table needs discrete actions"));
    };
    let n = spec.n_options;
    let mut env = VecEnv::new(env_id, 1, seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut table = OptionTable {
        n_options: n,
        n_actions: a_len,
        deterministic,
        rows: Vec::new(),
        untabulated_visits: 0,
        episodes: Vec::with_capacity(episodes),
    };
    let mut index: HashMap<Vec<u32>, usize> = HashMap::new();
    let (mut out, mut step, mut obs_buf) = (ActOut::default(), VecStep::default(), Vec::new());
    let mut key: Vec<u32> = Vec::new(); // the observation's bits, the table's index key
    let (mut zeta, mut zeta_next) = (vec![1.0 / n as f32; n], vec![0.0f32; n]);
    let (mut pi_a, mut psi, mut mix) = (vec![0.0f32; n], vec![0.0f32; n * n], vec![0.0f32; a_len]);
    // The tabulated row of the episode's first observation (None if it was not tabulated).
    let (mut at_start, mut first) = (true, None);
    while table.episodes.len() < episodes {
        let raw = env.obs();
        let obs = policy_obs(normalizer, raw, &mut obs_buf);
        policy.act_step(obs, &mut out)?;
        mixture(&zeta, &out.dist[..n * a_len], &mut mix);
        let a = if deterministic {
            argmax(&mix)
        } else {
            sample_index(&mix, rng.random::<f64>())
        };
        for (z, p) in pi_a.iter_mut().enumerate() {
            *p = out.dist[z * a_len + a].exp();
        }
        let action = [a as f32];
        policy.transition_after_act(&out, &action, &mut psi)?;

        key.clear();
        key.extend(raw.iter().map(|x| x.to_bits()));
        let row = table.row_of(&mut index, &key, raw, &out);
        if at_start {
            (at_start, first) = (false, row);
        }
        match row {
            Some(i) => table.rows[i].record(&zeta, &psi, first),
            None => table.untabulated_visits += 1,
        }

        zeta_step(&zeta, &pi_a, &psi, &mut zeta_next);
        zeta.copy_from_slice(&zeta_next);
        env.step(&action, &mut step)?;
        if step.terminated[0] || step.truncated[0] {
            zeta.fill(1.0 / n as f32);
            at_start = true;
        }
        table.episodes.extend_from_slice(&step.episodes);
    }
    table.episodes.truncate(episodes);
    for row in &mut table.rows {
        row.finish();
    }
    Ok(table)
}

impl OptionTable {
    /// The row of the observation `raw` (its bits `key`), added with the policy's outputs `out`
    /// at its first visit while fewer than [`MAX_OBSERVATIONS`] are tabulated; None beyond.
    fn row_of(
        &mut self,
        index: &mut HashMap<Vec<u32>, usize>,
        key: &[u32],
        raw: &[f32],
        out: &ActOut,
    ) -> Option<usize> {
        let (n, a_len) = (self.n_options, self.n_actions);
        match index.get(key) {
            Some(&i) => Some(i),
            None if self.rows.len() < MAX_OBSERVATIONS => {
                index.insert(key.to_vec(), self.rows.len());
                self.rows.push(ObservationRow {
                    obs: raw.to_vec(),
                    visits: 0,
                    pi: out.dist[..n * a_len].iter().map(|lp| lp.exp()).collect(),
                    values: out.values[..n].to_vec(),
                    zeta: vec![0.0; n],
                    psi: vec![0.0; n * n],
                    zeta_by_first: Vec::new(),
                    first_index: HashMap::new(),
                });
                Some(self.rows.len() - 1)
            }
            None => None,
        }
    }
}

impl ObservationRow {
    /// Adds one visit (sums now, means in [`ObservationRow::finish`]).
    fn record(&mut self, zeta: &[f32], psi: &[f32], first: Option<usize>) {
        self.visits += 1;
        add(&mut self.zeta, zeta);
        add(&mut self.psi, psi);
        let Some(first) = first else {
            return; // the episode began at an untabulated observation
        };
        let g = *self.first_index.entry(first).or_insert_with(|| {
            self.zeta_by_first.push(ZetaGroup {
                first,
                visits: 0,
                zeta: vec![0.0; zeta.len()],
            });
            self.zeta_by_first.len() - 1
        });
        let group = &mut self.zeta_by_first[g];
        group.visits += 1;
        add(&mut group.zeta, zeta);
    }

    /// Turns the sums into means.
    fn finish(&mut self) {
        let v = self.visits.max(1) as f64;
        self.zeta.iter_mut().chain(self.psi.iter_mut()).for_each(|x| *x /= v);
        for g in &mut self.zeta_by_first {
            let gv = g.visits.max(1) as f64;
            g.zeta.iter_mut().for_each(|x| *x /= gv);
        }
    }
}

fn add(sum: &mut [f64], x: &[f32]) {
    sum.iter_mut().zip(x).for_each(|(s, &x)| *s += f64::from(x));
}
