//! Vectorised stepping with SB3 `DummyVecEnv` + `Monitor` semantics. For env i at step t:
//!
//! ```text
//! (o', r, term, trunc) = env_i.step(a_i)
//! final_obs_i = o'                                   (the observation that ended the step)
//! obs_i       = env_i.reset(None) if term ∨ trunc else o'
//! ret_i += r, len_i += 1; on term ∨ trunc report (i, ret_i, len_i) and zero them
//! ```
//! For an env that reports the game beneath its training episodes ([`StepOutcome::game`]:
//! Atari, where a lost life ends the training episode), `r` and `term ∨ trunc` in the episode
//! accounting are the raw game score and the game's end instead, as SB3's Monitor (placed
//! below its Atari wrappers) reports them: the episodes reported are whole games with their
//! raw scores, while `reward`/`terminated` stay the training signal (clipped, per life).
//! So the observation returned for a done env is the first observation of its next episode
//! and the learner bootstraps a truncated step from `V(final_obs_i)` (ARCHITECTURE.md, "What a step records",
//! "Conventions"). The first
//! reset seeds env i with `seed + i` (SB3's `VecEnv.seed`); every later reset continues that
//! env's own RNG, so a run is a pure function of `(id, num_envs, seed, actions)`.
use serde::{Deserialize, Serialize};

use super::environment::{Action, Environment, StepOutcome};
use super::error::EnvError;
use super::exact_float;
use super::registry::{make_member, EnvKind};
use super::render::Frame;
use super::space::{discrete_index, Space};

/// One finished episode, as SB3's `Monitor` reports it in `info["episode"]`.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct EpisodeInfo {
    /// Which env of the vector finished.
    pub env_index: usize,
    /// Undiscounted episodic return Σ r_t (CleanRL's `charts/episodic_return`); for an env
    /// that reports games, the game's raw score.
    pub ret: f64,
    /// Episode length in agent steps (`charts/episodic_length`); for an env that reports
    /// games, the agent steps of the whole game (SB3's Monitor counts the game's emulator
    /// frames instead, about 4 per agent step).
    pub len: u64,
}

/// The result of one vectorised step; reused across steps so stepping does not allocate.
#[derive(Clone, Debug, Default)]
pub struct VecStep {
    /// r_t per env.
    pub reward: Vec<f32>,
    /// Whether env i reached a terminal state (bootstrap 0).
    pub terminated: Vec<bool>,
    /// Whether env i hit its time limit (bootstrap from `final_obs`).
    pub truncated: Vec<bool>,
    /// E × raw_dim: the observation each step produced before any auto-reset. Meaningful only
    /// where done (it equals the current observation elsewhere).
    pub final_obs: Vec<f32>,
    /// Episodes finished in this step, in env order.
    pub episodes: Vec<EpisodeInfo>,
    /// The game score each env's step earned: what episode returns are summed from. An Atari
    /// env trains on clipped rewards while its score stays raw (SB3's `Monitor` sits below
    /// `AtariWrapper`); for every other env it is the reward.
    pub score: Vec<f32>,
    /// Whether env i's game ended with this step: a `done` that is also the end of a game. An
    /// Atari env's `done` marks a lost life; for every other env it is `terminated ∨ truncated`.
    pub game_over: Vec<bool>,
}

/// E environments of one id stepped in lockstep; serialises whole (env states, RNGs,
/// current observations, episode accumulators) so a checkpoint restores bit-for-bit.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VecEnv {
    id: String,
    envs: Vec<EnvKind>,
    /// Current observations, E × raw_dim.
    #[serde(with = "exact_float::f32_vec")]
    obs: Vec<f32>,
    /// Running episodic return per env.
    #[serde(with = "exact_float::f64_vec")]
    episode_return: Vec<f64>,
    /// Running episode length per env.
    episode_len: Vec<u64>,
    /// When this is a part split off a larger vector env ([`VecEnv::split_off`]): the index of
    /// its first member there and that env's size, so a member rebuilt here is the member of
    /// the whole it is (an env host process is chosen by it). None: the whole.
    #[serde(skip)]
    part: Option<(usize, usize)>,
}

/// The first member of part `p` when `n` members are split into `parts` contiguous parts,
/// `p·n/parts`: the split of acting lanes and of env host processes.
pub fn part_start(p: usize, n: usize, parts: usize) -> usize {
    p * n / parts
}

/// The part of that split (`parts` ≥ 1) that holds member `i`.
pub fn part_of(i: usize, n: usize, parts: usize) -> usize {
    (0..parts).rev().find(|&p| part_start(p, n, parts) <= i).unwrap_or(0)
}

impl VecEnv {
    /// `seed`: env i is reset with seed + i on the first reset (SB3 convention), later resets
    /// continue each env's RNG. Errors on an unknown id or `num_envs == 0`.
    pub fn new(id: &str, num_envs: usize, seed: u64) -> Result<Self, EnvError> {
        if num_envs == 0 {
            return Err(EnvError::InvalidParameter {
                reason: "a vector env needs at least one env".to_owned(),
            });
        }
        // Each member is built on its own: a bridged env's clone would share its Python object.
        let mut envs = (0..num_envs)
            .map(|i| make_member(id, i, num_envs))
            .collect::<Result<Vec<_>, _>>()?;
        let raw_dim = envs[0].observation_space().raw_dim();
        let mut obs = vec![0.0; num_envs * raw_dim];
        for (i, (env, row)) in envs.iter_mut().zip(obs.chunks_exact_mut(raw_dim)).enumerate() {
            env.reset(Some(seed.wrapping_add(i as u64)), row);
            if let Some(e) = env.take_error() {
                return Err(e.at_env(i));
            }
            check_output(id, i, 0, row, 0.0)?;
        }
        Ok(Self {
            id: id.to_owned(),
            envs,
            obs,
            episode_return: vec![0.0; num_envs],
            episode_len: vec![0; num_envs],
            part: None,
        })
    }

    /// Member `i` as (its index, the size) of the whole vector env this is part of.
    fn member(&self, i: usize) -> (usize, usize) {
        self.part.map_or((i, self.envs.len()), |(first, of)| (first + i, of))
    }

    /// The env id every member was built from.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// E, the number of envs.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// The observation space shared by every member.
    pub fn observation_space(&self) -> Space {
        self.envs[0].observation_space()
    }

    /// The action space shared by every member.
    pub fn action_space(&self) -> Space {
        self.envs[0].action_space()
    }

    /// Current observations, E × raw_dim, row-major.
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }

    /// A picture of env `i`'s current state (its observation's), or None when it has none.
    pub fn render(&mut self, i: usize) -> Result<Option<Frame>, EnvError> {
        self.envs[i].render()
    }

    /// The members, for inspection (e.g. a corridor's target in evaluation reports).
    pub fn envs(&self) -> &[EnvKind] {
        &self.envs
    }

    /// Whether the reported episodes are games beneath the training episodes (an Atari env):
    /// `score`/`game_over` then differ from `reward`/`terminated ∨ truncated`. From the first
    /// member, which every member shares with its id and settings.
    pub fn reports_games(&self) -> bool {
        self.envs[0].reports_games()
    }

    /// `[C, H, W]` of one observation when it is a channel-first image stack (Atari's
    /// `[4, 84, 84]` of raw 0..255 values); None for flat vectors.
    pub fn image_shape(&self) -> Option<[usize; 3]> {
        self.envs[0].image_shape()
    }

    /// Frames per observation (oldest first); 1 when observations are not stacked.
    pub fn frame_stack(&self) -> usize {
        self.envs[0].frame_stack()
    }

    /// Resets the members a checkpoint restored without their state (bridged envs, whose
    /// Python state cannot be saved) with their restart seeds, and returns their indices: their
    /// interrupted episodes are dropped and new ones start (ARCHITECTURE.md, "The gymnasium bridge", "Checkpoints").
    pub fn restart_restored(&mut self) -> Result<Vec<usize>, EnvError> {
        let obs_dim = self.observation_space().raw_dim();
        let mut restarted = Vec::new();
        for i in 0..self.envs.len() {
            let member = self.member(i);
            let env = &mut self.envs[i];
            if let Some(seed) = env.take_restart_seed(member) {
                env.reset(Some(seed), &mut self.obs[i * obs_dim..(i + 1) * obs_dim]);
                if let Some(e) = env.take_error() {
                    return Err(e.at_env(i));
                }
                self.episode_return[i] = 0.0;
                self.episode_len[i] = 0;
                restarted.push(i);
            }
        }
        Ok(restarted)
    }

    /// Moves members `at..` into a vector env of their own (with their observations and
    /// episode accumulators), to be stepped apart and taken back by [`VecEnv::append`].
    ///
    /// # Panics
    /// When `at` is 0 or not below the number of envs: neither part may be empty.
    pub fn split_off(&mut self, at: usize) -> VecEnv {
        assert!(
            0 < at && at < self.envs.len(),
            "split at {at} of {} envs",
            self.envs.len()
        );
        let obs_dim = self.obs.len() / self.envs.len();
        let (first, of) = self.member(0);
        self.part = Some((first, of));
        VecEnv {
            id: self.id.clone(),
            envs: self.envs.split_off(at),
            obs: self.obs.split_off(at * obs_dim),
            episode_return: self.episode_return.split_off(at),
            episode_len: self.episode_len.split_off(at),
            part: Some((first + at, of)),
        }
    }

    /// Puts the members of `tail` (split off this vector env's end) back after its own.
    pub fn append(&mut self, mut tail: VecEnv) {
        self.envs.append(&mut tail.envs);
        self.obs.append(&mut tail.obs);
        self.episode_return.append(&mut tail.episode_return);
        self.episode_len.append(&mut tail.episode_len);
    }

    /// Step every env with actions (E × action raw_dim f32, discrete as index-as-f32). Fills
    /// `out`. All actions are validated before any env moves, so an invalid action leaves the
    /// vector env exactly as it was; an env that raises (a bridged env's Python exception,
    /// reported with its index) stops the step after the envs before it moved.
    pub fn step(&mut self, actions: &[f32], out: &mut VecStep) -> Result<(), EnvError> {
        let num_envs = self.envs.len();
        let action_space = self.action_space();
        let act_dim = action_space.raw_dim();
        let obs_dim = self.observation_space().raw_dim();
        if actions.len() != num_envs * act_dim {
            return Err(EnvError::BufferLength {
                what: "actions",
                expected: num_envs * act_dim,
                got: actions.len(),
            });
        }
        for row in actions.chunks_exact(act_dim.max(1)) {
            validate(&action_space, row)?;
        }

        out.reward.resize(num_envs, 0.0);
        out.terminated.resize(num_envs, false);
        out.truncated.resize(num_envs, false);
        out.score.resize(num_envs, 0.0);
        out.game_over.resize(num_envs, false);
        out.final_obs.resize(num_envs * obs_dim, 0.0);
        out.episodes.clear();

        for i in 0..num_envs {
            let row = &actions[i * act_dim..(i + 1) * act_dim];
            let action = match action_space {
                // Validated above: an exact index in range.
                Space::Discrete(n) => Action::Discrete(discrete_index(row[0], n).unwrap_or(0)),
                Space::Box { .. } => Action::Continuous(row),
            };
            let final_row = &mut out.final_obs[i * obs_dim..(i + 1) * obs_dim];
            let outcome = self.envs[i].step(action, final_row).map_err(|e| e.at_env(i))?;
            let step = self.episode_len[i] + 1;
            check_output(&self.id, i, step, final_row, outcome.reward)?;
            let obs_row = &mut self.obs[i * obs_dim..(i + 1) * obs_dim];
            out.reward[i] = outcome.reward as f32;
            out.terminated[i] = outcome.terminated;
            out.truncated[i] = outcome.truncated;
            // Monitor's episodes are games: scores summed up to the game's end (SB3 puts
            // `Monitor` below `AtariWrapper`), so in-process returns are the game scores too.
            let (score, game_over) = game_of(&outcome);
            out.score[i] = score as f32;
            out.game_over[i] = game_over;
            self.episode_return[i] += score;
            self.episode_len[i] += 1;
            if game_over {
                out.episodes.push(EpisodeInfo {
                    env_index: i,
                    ret: self.episode_return[i],
                    len: self.episode_len[i],
                });
                self.episode_return[i] = 0.0;
                self.episode_len[i] = 0;
            }
            if outcome.done() {
                self.envs[i].reset(None, obs_row);
                if let Some(e) = self.envs[i].take_error() {
                    return Err(e.at_env(i));
                }
                check_output(&self.id, i, 0, obs_row, 0.0)?;
            } else {
                obs_row.copy_from_slice(final_row);
            }
        }
        Ok(())
    }
}

/// Largest |observation| or |reward| an env may output (the learner's chunk bounds too).
pub const MAX_ABS_ENV_OUTPUT: f32 = 1e6;

/// An env's output at `step` of its episode (0: the reset) must be finite and within
/// ±[`MAX_ABS_ENV_OUTPUT`]: a NaN or a huge value would otherwise be trained on until the loss
/// diverges (in-process) or make the learner refuse every chunk (distributed), without naming
/// the env. The error names the env, its index, the step and the first bad value.
fn check_output(id: &str, env_index: usize, step: u64, obs: &[f32], reward: f64) -> Result<(), EnvError> {
    let bad = |v: f64| !(v.is_finite() && v.abs() <= f64::from(MAX_ABS_ENV_OUTPUT));
    let what = match obs.iter().position(|&v| bad(f64::from(v))) {
        Some(k) => format!("observation[{k}] = {}", obs[k]),
        None if bad(reward) => format!("reward = {reward}"),
        None => return Ok(()),
    };
    let at = if step == 0 {
        "its reset".to_string()
    } else {
        format!("step {step} of its episode")
    };
    Err(EnvError::EnvFailed {
        id: id.to_string(),
        env_index,
        during: if step == 0 { "reset" } else { "step" },
        message: format!("{what} at {at}: env outputs must be finite and within ±{MAX_ABS_ENV_OUTPUT:e}"),
    })
}

/// The step's contribution to the reported episode: the raw game score and the game's end
/// for an env that reports games, else the reward and the episode's end.
fn game_of(outcome: &StepOutcome) -> (f64, bool) {
    match outcome.game {
        Some(game) => (game.score, game.over),
        None => (outcome.reward, outcome.done()),
    }
}

/// Checks one env's action row against the action space (the row already has raw_dim f32s).
fn validate(space: &Space, row: &[f32]) -> Result<(), EnvError> {
    let ok = match space {
        Space::Discrete(n) => discrete_index(row[0], *n).is_some(),
        Space::Box { .. } => row.iter().all(|v| v.is_finite()),
    };
    if ok {
        Ok(())
    } else {
        Err(EnvError::InvalidAction {
            action: format!("{row:?}"),
            space: space.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::make_env;
    use crate::Corridor;

    #[test]
    fn first_reset_seeds_env_i_with_seed_plus_i() {
        let venv = VecEnv::new("CartPole-v1", 3, 40).unwrap();
        for i in 0..3 {
            let mut env = make_env("CartPole-v1").unwrap();
            let mut obs = [0.0f32; 4];
            env.reset(Some(40 + i as u64), &mut obs);
            assert_eq!(&venv.obs()[i * 4..i * 4 + 4], &obs);
        }
        assert_ne!(&venv.obs()[0..4], &venv.obs()[4..8]);
    }

    #[test]
    fn auto_reset_keeps_final_obs_and_reports_episodes() {
        // corridor-l2: every episode is 3 steps; the terminal observation is yellow or grey
        // and the next observation is blue or red.
        let mut venv = VecEnv::new("corridor-l2", 2, 7).unwrap();
        let mut out = VecStep::default();
        let mut finished = Vec::new();
        for t in 0..9 {
            venv.step(&[0.0, 1.0], &mut out).unwrap();
            let done = (t + 1) % 3 == 0;
            assert_eq!(out.terminated, vec![done; 2]);
            assert_eq!(out.truncated, vec![false; 2]);
            // No game beneath the episode: the reported one is the training one.
            assert!(!venv.reports_games() && venv.image_shape().is_none() && venv.frame_stack() == 1);
            assert_eq!((&out.score, &out.game_over), (&out.reward, &out.terminated));
            if done {
                for i in 0..2 {
                    let end = out.final_obs[i] as usize;
                    assert!(end == Corridor::YELLOW || end == Corridor::GREY);
                    assert!(out.reward[i] == 1.0 || out.reward[i] == -1.0);
                    // Yellow means the final step was taken on the target: +1.
                    assert_eq!(out.reward[i] == 1.0, end == Corridor::YELLOW);
                    let start = venv.obs()[i] as usize;
                    assert!(start == Corridor::BLUE || start == Corridor::RED);
                }
                finished.extend(out.episodes.iter().copied());
            } else {
                assert!(out.episodes.is_empty());
                assert_eq!(out.final_obs, venv.obs());
            }
        }
        assert_eq!(finished.len(), 6);
        assert!(finished.iter().all(|e| e.len == 3 && e.ret.abs() == 1.0));
        assert_eq!(
            finished.iter().map(|e| e.env_index).collect::<Vec<_>>(),
            [0, 1, 0, 1, 0, 1]
        );
    }

    #[test]
    fn cartpole_episode_stats_match_step_counts() {
        let mut venv = VecEnv::new("CartPole-v1", 4, 0).unwrap();
        let mut out = VecStep::default();
        let mut lens = [0u64; 4];
        let mut seen = 0;
        for t in 0..400 {
            let actions: Vec<f32> = (0..4).map(|i| ((t * 31 + i * 17) % 3 % 2) as f32).collect();
            venv.step(&actions, &mut out).unwrap();
            for (i, len) in lens.iter_mut().enumerate() {
                *len += 1;
                assert_eq!(out.reward[i], 1.0);
                if out.terminated[i] || out.truncated[i] {
                    let e = out.episodes.iter().find(|e| e.env_index == i).unwrap();
                    assert_eq!((e.len, e.ret), (*len, *len as f64));
                    *len = 0;
                    seen += 1;
                }
            }
        }
        assert!(seen > 4, "bang-bang actions end episodes quickly");
    }

    #[test]
    fn bad_actions_are_rejected_before_any_env_moves() {
        let mut venv = VecEnv::new("corridor-l3", 3, 1).unwrap();
        let before = serde_json::to_string(&venv).unwrap();
        let mut out = VecStep::default();
        for bad in [
            vec![0.0, 1.0],
            vec![0.0, 1.0, 2.0],
            vec![0.0, 0.5, 1.0],
            vec![0.0, f32::NAN, 0.0],
        ] {
            assert!(venv.step(&bad, &mut out).is_err(), "{bad:?}");
            assert_eq!(serde_json::to_string(&venv).unwrap(), before);
        }
        assert!(VecEnv::new("corridor-l3", 0, 1).is_err());
        assert!(matches!(VecEnv::new("nope", 2, 1), Err(EnvError::UnknownId { .. })));
    }

    #[test]
    fn checkpoint_round_trip_continues_bit_for_bit() {
        let mut a = VecEnv::new("CartPole-v1", 3, 5).unwrap();
        let mut out_a = VecStep::default();
        let mut out_b = VecStep::default();
        let policy = |t: usize| -> Vec<f32> { (0..3).map(|i| ((t + i) % 2) as f32).collect() };
        for t in 0..37 {
            a.step(&policy(t), &mut out_a).unwrap();
        }
        let mut b: VecEnv = serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
        assert_eq!(b.id(), "CartPole-v1");
        for t in 37..300 {
            a.step(&policy(t), &mut out_a).unwrap();
            b.step(&policy(t), &mut out_b).unwrap();
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(a.obs()), bits(b.obs()), "t={t}");
            assert_eq!(bits(&out_a.final_obs), bits(&out_b.final_obs));
            assert_eq!(out_a.episodes, out_b.episodes);
        }
    }
}
