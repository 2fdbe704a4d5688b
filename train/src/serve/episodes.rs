//! Finished episodes, computed by the learner from the rewards and done flags it received, so
//! an actor cannot report a made-up score: returns are sums of bounded, validated rewards.
//! When the env reports games (Atari: `done` marks a lost life, rewards are clipped), an
//! episode is a whole game: it ends at the chunk's `game_over` flags and sums the raw game
//! scores, as SB3's `Monitor` below `AtariWrapper` reports it.
//!
//! One accumulator (running return and length) per global env. An episode counts only if the
//! learner saw every one of its steps: an env whose stream the learner joins mid-episode (after
//! a restart, when its slot changes hands, or after a gap in the sender's `seq`, i.e. a chunk
//! that was refused or lost) is skipped up to its next episode end.
use soap_envs::EpisodeInfo;
use soap_proto::chunk::DecodedChunk;
use std::collections::HashMap;
use std::ops::Range;

/// Where one env's current episode stands.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Episode {
    /// Every step since the episode began was seen: its return and length so far.
    Seen { ret: f64, len: u64 },
    /// Its start was not seen; counting begins after its end.
    Joined,
}

/// One env's accumulator, the actor whose chunks fed it and the `seq` that continues it.
#[derive(Clone, Copy, Debug)]
struct EnvEpisode {
    episode: Episode,
    owner: u64,
    next_seq: u64,
}

/// Per-env running returns and lengths of the episodes in progress.
#[derive(Clone, Debug)]
pub struct EpisodeTracker {
    envs: HashMap<usize, EnvEpisode>,
    /// What an env seen for the first time is: at its first reset (a fresh run, whose envs
    /// start with the actors that take them) or mid-episode (a resumed run).
    first: Episode,
}

impl EpisodeTracker {
    /// A fresh run: every env's first chunk starts at its first reset.
    pub fn new() -> Self {
        Self {
            envs: HashMap::new(),
            first: Episode::Seen { ret: 0.0, len: 0 },
        }
    }

    /// A resumed run: every env is mid-episode until its next episode end.
    pub fn resumed() -> Self {
        Self {
            envs: HashMap::new(),
            first: Episode::Joined,
        }
    }

    /// Forgets the episodes in progress of `envs` (their slots changed hands): their next
    /// steps continue an episode whose start this learner did not see.
    pub fn reset(&mut self, envs: Range<usize>) {
        for e in envs {
            if let Some(env) = self.envs.get_mut(&e) {
                env.episode = Episode::Joined;
            }
        }
    }

    /// Feeds one validated chunk; the episodes that finished in it, in step order (as a
    /// collector of the same envs reports them). A chunk that does not continue the env's
    /// last one (another actor, or not the next `seq`) resets the env first.
    pub fn observe(&mut self, chunk: &DecodedChunk) -> Vec<EpisodeInfo> {
        let r = &chunk.rollout;
        let (n_envs, n_steps) = (r.shape.n_envs, r.shape.n_steps);
        let reward = chunk.raw_reward();
        let ends = chunk.episode_ends();
        let (owner, seq, first_env) = (chunk.header.actor_id, chunk.header.seq, chunk.header.first_env);
        let mut streams: Vec<EnvEpisode> = (0..n_envs)
            .map(|e| {
                let episode = match self.envs.get(&(first_env + e)) {
                    Some(env) if env.owner == owner && env.next_seq == seq => env.episode,
                    Some(_) => Episode::Joined,
                    None => self.first,
                };
                EnvEpisode {
                    episode,
                    owner,
                    next_seq: seq + 1,
                }
            })
            .collect();
        let mut finished = Vec::new();
        for t in 0..n_steps {
            for (e, env) in streams.iter_mut().enumerate() {
                let i = r.index(e, t);
                if let Episode::Seen { ret, len } = &mut env.episode {
                    *ret += reward[i] as f64;
                    *len += 1;
                }
                if ends[i] {
                    if let Episode::Seen { ret, len } = env.episode {
                        finished.push(EpisodeInfo {
                            env_index: first_env + e,
                            ret,
                            len,
                        });
                    }
                    env.episode = Episode::Seen { ret: 0.0, len: 0 };
                }
            }
        }
        for (e, env) in streams.into_iter().enumerate() {
            self.envs.insert(first_env + e, env);
        }
        finished
    }
}

impl Default for EpisodeTracker {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;
    use soap_common::acting::Collector;
    use soap_common::candle_nn::VarMap;
    use soap_common::model::{InferenceNet, OptionPolicy, PolicySpec};
    use soap_common::trajectory::Rollout;
    use soap_envs::{make_env, Environment};
    use soap_proto::chunk::{self, ChunkSpec, Expect, Header};

    const N: usize = 2;

    fn policy(env_id: &str) -> (InferenceNet, ChunkSpec) {
        let env = make_env(env_id).unwrap();
        let spec = PolicySpec::new(N, env.observation_space(), env.action_space());
        let varmap = VarMap::new();
        OptionPolicy::new(&spec, &varmap, 5).unwrap();
        let chunk_spec = ChunkSpec {
            n_options: N,
            obs_dim: env.observation_space().raw_dim(),
            act_dim: env.action_space().raw_dim(),
            n_actions: Some(2),
            chunk_steps: 16,
            normalize: false,
            state_dim: 0,
            state_one_hot: false,
            frame_stack: 0,
            games: false,
        };
        (InferenceNet::from_varmap(&spec, &varmap).unwrap(), chunk_spec)
    }

    /// Chunks of envs 3..6 of a CartPole run, through the wire and back, with what the
    /// collector itself reported for the same steps.
    fn chunks(normalize: bool, rounds: usize) -> (Vec<DecodedChunk>, Vec<EpisodeInfo>) {
        let (net, mut spec) = policy("CartPole-v1");
        spec.normalize = normalize;
        let mut collector = Collector::slice("CartPole-v1", 3, 3, N, 9).unwrap();
        if normalize {
            collector = collector.normalized(0.99);
        }
        let mut rollout = Rollout::new(collector.shape(spec.chunk_steps));
        let mut before = collector.normalizer().map(soap_common::normalize::NormStats::of);
        let (mut decoded, mut reported) = (Vec::new(), Vec::new());
        for seq in 0..rounds {
            collector.collect(&net, &mut rollout).unwrap();
            reported.extend_from_slice(collector.last_episodes());
            let now = collector.normalizer().map(soap_common::normalize::NormStats::of);
            let report = match (&now, &before) {
                (Some(n), Some(b)) => n.since(b),
                _ => None,
            };
            before = now;
            let header = Header {
                actor_id: 7,
                seq: seq as u64,
                first_env: 3,
            };
            let wire = chunk::encode(
                &rollout,
                header,
                Default::default(),
                collector.last_raw_reward(),
                collector.last_game_over(),
                report.as_ref(),
            );
            let expect = Expect { envs: 3..6, version: 0 };
            decoded.push(chunk::decode(wire, &spec, &expect).unwrap());
        }
        (decoded, reported)
    }

    #[test]
    fn episodes_across_chunk_boundaries_are_the_collectors() {
        for normalize in [false, true] {
            let (decoded, reported) = chunks(normalize, 12);
            assert!(reported.len() >= 6, "enough episodes to test: {}", reported.len());
            assert!(reported.iter().any(|e| e.len > 16), "some episode spans chunks");
            let mut tracker = EpisodeTracker::new();
            let seen: Vec<EpisodeInfo> = decoded.iter().flat_map(|c| tracker.observe(c)).collect();
            assert_eq!(seen, reported, "normalize {normalize}");
        }
    }

    #[test]
    fn joined_episodes_are_not_counted() {
        let (decoded, reported) = chunks(false, 12);
        // A resumed learner that sees the stream from chunk 4 on counts only episodes that
        // start after it joined.
        let mut tracker = EpisodeTracker::resumed();
        let seen: Vec<EpisodeInfo> = decoded[4..].iter().flat_map(|c| tracker.observe(c)).collect();
        // The collector reports in step order: an env's episodes follow each other.
        let mut env_steps: HashMap<usize, u64> = HashMap::new();
        let complete: Vec<EpisodeInfo> = reported
            .iter()
            .filter(|e| {
                let start = env_steps.entry(e.env_index).or_default();
                let begun_after_join = *start >= 4 * 16;
                *start += e.len;
                begun_after_join
            })
            .copied()
            .collect();
        assert!(!complete.is_empty() && complete.len() < reported.len());
        assert_eq!(seen, complete);

        // A new owner of the same envs: the episodes in progress are skipped.
        let mut tracker = EpisodeTracker::new();
        let first: Vec<EpisodeInfo> = decoded[..4].iter().flat_map(|c| tracker.observe(c)).collect();
        let mut rest = decoded[4..].to_vec();
        rest.iter_mut().for_each(|c| c.header.actor_id = 8);
        let later: Vec<EpisodeInfo> = rest.iter().flat_map(|c| tracker.observe(c)).collect();
        assert_eq!(later, complete);
        assert_eq!(first.len() + later.len() + 3, reported.len(), "one cut episode per env");

        // A gap in the sender's seq (a refused or lost chunk) does the same.
        let mut tracker = EpisodeTracker::new();
        decoded[..3].iter().for_each(|c| drop(tracker.observe(c)));
        let later: Vec<EpisodeInfo> = decoded[4..].iter().flat_map(|c| tracker.observe(c)).collect();
        assert_eq!(later, complete, "chunk 3 never arrived");

        // reset() does the same for the same owner.
        let mut tracker = EpisodeTracker::new();
        decoded[..4].iter().for_each(|c| drop(tracker.observe(c)));
        tracker.reset(0..100);
        let later: Vec<EpisodeInfo> = decoded[4..].iter().flat_map(|c| tracker.observe(c)).collect();
        assert_eq!(later, complete);
    }

    /// Chunks of 4 steps of 2 envs of a game env (Atari-like): training rewards are the
    /// clipped scores and `done` marks every lost life; `game_over` the lives that end a game.
    /// Env 0 loses lives at steps 1 and 4, the second ending its first game (a chunk's first
    /// step), and ends its second game at step 9; env 1 loses lives at 2 and 6 and ends its
    /// game at 11, the last step.
    fn game_chunks(games: bool) -> (Vec<DecodedChunk>, [Vec<f32>; 2]) {
        const T: usize = 4;
        let lives: [&[usize]; 2] = [&[1, 4, 9], &[2, 6, 11]];
        let game_ends: [&[usize]; 2] = [&[4, 9], &[11]];
        let scores: [Vec<f32>; 2] = [0, 1].map(|e| (0..3 * T).map(|t| ((t * 7 + e * 3) % 5) as f32 * 10.0).collect());
        let spec = ChunkSpec {
            n_options: N,
            obs_dim: 1,
            act_dim: 1,
            n_actions: Some(2),
            chunk_steps: T,
            normalize: false,
            state_dim: 0,
            state_one_hot: false,
            frame_stack: 0,
            games,
        };
        let decoded = (0..3)
            .map(|c| {
                let mut r = Rollout::new(spec.shape(2));
                r.zeta.fill(0.5);
                r.psi.fill(0.5);
                r.log_pi.fill(-0.7);
                let (mut score, mut game_over) = (vec![0.0; 2 * T], vec![false; 2 * T]);
                for e in 0..2 {
                    for t in 0..T {
                        let (i, s) = (r.index(e, t), c * T + t);
                        score[i] = scores[e][s];
                        r.reward[i] = score[i].signum();
                        r.terminated[i] = lives[e].contains(&s);
                        r.done[i] = r.terminated[i];
                        game_over[i] = game_ends[e].contains(&s);
                    }
                }
                let header = Header {
                    actor_id: 7,
                    seq: c as u64,
                    first_env: 0,
                };
                let (score, game_over) = match games {
                    true => (Some(&score[..]), Some(&game_over[..])),
                    false => (None, None),
                };
                let wire = chunk::encode(&r, header, Default::default(), score, game_over, None);
                chunk::decode(wire, &spec, &Expect { envs: 0..2, version: 0 }).unwrap()
            })
            .collect();
        (decoded, scores)
    }

    #[test]
    fn games_end_at_game_over_with_their_summed_scores() {
        let (decoded, scores) = game_chunks(true);
        let mut tracker = EpisodeTracker::new();
        let seen: Vec<EpisodeInfo> = decoded.iter().flat_map(|c| tracker.observe(c)).collect();
        let game = |env_index: usize, steps: std::ops::Range<usize>| EpisodeInfo {
            env_index,
            ret: scores[env_index][steps.clone()].iter().map(|&x| x as f64).sum(),
            len: steps.len() as u64,
        };
        // In step order: env 0's first game at step 4, its second at 9, env 1's at 11.
        assert_eq!(seen, vec![game(0, 0..5), game(0, 5..10), game(1, 0..12)]);
        assert!(
            seen.iter().all(|e| e.ret > e.len as f64),
            "raw scores, not clipped rewards"
        );

        // Without games every lost life is an episode of clipped rewards.
        let (decoded, _) = game_chunks(false);
        let mut tracker = EpisodeTracker::new();
        let lives: Vec<EpisodeInfo> = decoded.iter().flat_map(|c| tracker.observe(c)).collect();
        assert_eq!(lives.len(), 6);
        assert!(lives.iter().all(|e| e.ret <= e.len as f64));

        // A learner that joins at chunk 1 skips env 0's game in progress up to its game over
        // (step 4), not its next lost life, and env 1's up to step 11.
        let (decoded, _) = game_chunks(true);
        let mut tracker = EpisodeTracker::resumed();
        let seen: Vec<EpisodeInfo> = decoded[1..].iter().flat_map(|c| tracker.observe(c)).collect();
        assert_eq!(seen, vec![game(0, 5..10)]);
    }

    #[test]
    fn a_made_up_return_cannot_be_injected() {
        let (decoded, reported) = chunks(false, 4);
        assert!(!reported.is_empty());
        let (_, spec) = policy("CartPole-v1");
        let mut tracker = EpisodeTracker::new();
        let mut seen = Vec::new();
        for d in &decoded {
            let mut wire = chunk::encode(&d.rollout, d.header, Default::default(), None, None, None).encode_to_vec();
            // What an old actor sent as field 17 (Episode { env_index: 3, ret: 1e9, len: 1 }):
            // now a reserved field, which the learner never reads.
            let episode: Vec<u8> = [0x08, 3, 0x11]
                .into_iter()
                .chain(1e9f64.to_le_bytes())
                .chain([0x18, 1])
                .collect();
            wire.extend([0x8a, 0x01, episode.len() as u8]);
            wire.extend(episode);
            let parsed = soap_proto::TrajectoryChunk::decode(&wire[..]).unwrap();
            let d = chunk::decode(parsed, &spec, &Expect { envs: 3..6, version: 0 }).unwrap();
            seen.extend(tracker.observe(&d));
        }
        assert_eq!(seen, reported, "only the returns the rewards add up to");
    }
}
