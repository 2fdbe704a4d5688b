//! Validation of every inbound trajectory chunk against the run's spec (DESIGN §9): shapes,
//! finite numbers, probabilities, ζ sums, versions. A chunk that fails is refused whole with a
//! message that names the first problem; nothing of it reaches the update.
use soap_proto::TrajectoryChunk;

/// What a chunk of this run must look like.
#[derive(Clone, Debug)]
pub struct ChunkSpec {
    /// Options n.
    pub n_options: usize,
    /// f32s per observation.
    pub obs_dim: usize,
    /// f32s per action.
    pub act_dim: usize,
    /// Discrete actions, or `None` for a Box action space.
    pub n_actions: Option<usize>,
    /// Steps per env per chunk.
    pub chunk_steps: usize,
}

/// Tolerance on a probability vector's sum (f32 arithmetic over a few terms, then smoothing).
const SUM_TOL: f32 = 1e-3;

/// Checks `chunk` from an actor holding envs `first_env..first_env + n_envs`, with the
/// learner at weights version `current`.
pub fn validate(
    chunk: &TrajectoryChunk,
    spec: &ChunkSpec,
    first_env: usize,
    n_envs: usize,
    current: u64,
) -> Result<(), String> {
    if chunk.version > current {
        return Err(format!(
            "version {} is from the future (the learner is at {current})",
            chunk.version
        ));
    }
    if chunk.first_env as usize != first_env || chunk.n_envs as usize != n_envs {
        return Err(format!(
            "envs {}..{} do not match the registered {first_env}..{}",
            chunk.first_env,
            chunk.first_env as u64 + chunk.n_envs as u64,
            first_env + n_envs
        ));
    }
    if chunk.n_steps as usize != spec.chunk_steps {
        return Err(format!(
            "n_steps {} (the run's chunks have {})",
            chunk.n_steps, spec.chunk_steps
        ));
    }
    let steps = n_envs * spec.chunk_steps;
    let n = spec.n_options;
    let fields: [(&str, usize, usize); 10] = [
        ("obs", chunk.obs.len(), steps * spec.obs_dim),
        ("actions", chunk.actions.len(), steps * spec.act_dim),
        ("reward", chunk.reward.len(), steps),
        ("terminated", chunk.terminated.len(), steps),
        ("truncated", chunk.truncated.len(), steps),
        ("zeta", chunk.zeta.len(), steps * n),
        ("log_pi", chunk.log_pi.len(), steps * n),
        ("psi", chunk.psi.len(), steps * n * n),
        ("value", chunk.value.len(), steps * n),
        ("value_next", chunk.value_next.len(), steps * n),
    ];
    for (name, got, want) in fields {
        if got != want {
            return Err(format!(
                "{name} has {got} values, expected {want} ({n_envs} envs × {} steps)",
                spec.chunk_steps
            ));
        }
    }
    for (name, values) in [
        ("obs", &chunk.obs),
        ("actions", &chunk.actions),
        ("reward", &chunk.reward),
        ("log_pi", &chunk.log_pi),
        ("value", &chunk.value),
        ("value_next", &chunk.value_next),
    ] {
        if let Some(i) = values.iter().position(|x| !x.is_finite()) {
            return Err(format!("{name}[{i}] is not finite ({})", values[i]));
        }
    }
    for (name, flags) in [("terminated", &chunk.terminated), ("truncated", &chunk.truncated)] {
        if let Some(i) = flags.iter().position(|&b| b > 1) {
            return Err(format!("{name}[{i}] is {} (flags are 0 or 1)", flags[i]));
        }
    }
    if let Some(a_len) = spec.n_actions {
        if let Some(i) = chunk
            .actions
            .iter()
            .position(|&a| a < 0.0 || a.fract() != 0.0 || a as usize >= a_len)
        {
            return Err(format!(
                "actions[{i}] = {} is not a discrete action below {a_len}",
                chunk.actions[i]
            ));
        }
        if let Some(i) = chunk.log_pi.iter().position(|&l| l > 1e-4) {
            return Err(format!(
                "log_pi[{i}] = {} is the log of a probability above 1",
                chunk.log_pi[i]
            ));
        }
    }
    probabilities("zeta", &chunk.zeta, n)?;
    probabilities("psi", &chunk.psi, n)?;
    Ok(())
}

/// Each consecutive `width` values are a distribution: within [0, 1] and summing to 1.
fn probabilities(name: &str, values: &[f32], width: usize) -> Result<(), String> {
    for (row, p) in values.chunks_exact(width).enumerate() {
        if let Some(k) = p.iter().position(|x| !(0.0..=1.0).contains(x)) {
            return Err(format!("{name}[{}] = {} is not a probability", row * width + k, p[k]));
        }
        let sum: f32 = p.iter().sum();
        if (sum - 1.0).abs() > SUM_TOL {
            return Err(format!("{name} row {row} sums to {sum}, not 1"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> ChunkSpec {
        ChunkSpec {
            n_options: 2,
            obs_dim: 3,
            act_dim: 1,
            n_actions: Some(2),
            chunk_steps: 4,
        }
    }

    fn good() -> TrajectoryChunk {
        let steps = 2 * 4;
        TrajectoryChunk {
            actor_id: 1,
            seq: 0,
            version: 3,
            first_env: 2,
            n_envs: 2,
            n_steps: 4,
            obs: vec![0.5; steps * 3],
            actions: vec![1.0; steps],
            reward: vec![0.0; steps],
            terminated: vec![0; steps].into(),
            truncated: vec![0; steps].into(),
            zeta: vec![0.5; steps * 2],
            log_pi: vec![-0.7; steps * 2],
            psi: vec![0.5; steps * 4],
            value: vec![0.1; steps * 2],
            value_next: vec![0.1; steps * 2],
            episodes: vec![],
            normalizer_report: Default::default(),
            secret: Default::default(),
        }
    }

    #[test]
    fn accepts_a_well_formed_chunk() {
        validate(&good(), &spec(), 2, 2, 3).unwrap();
    }

    #[test]
    fn names_each_problem() {
        type Corrupt = Box<dyn Fn(&mut TrajectoryChunk)>;
        let cases: Vec<(&str, Corrupt)> = vec![
            ("future", Box::new(|c| c.version = 4)),
            ("do not match", Box::new(|c| c.first_env = 0)),
            ("n_steps", Box::new(|c| c.n_steps = 5)),
            ("obs has", Box::new(|c| c.obs.pop().map(drop).unwrap_or(()))),
            ("reward[3] is not finite", Box::new(|c| c.reward[3] = f32::NAN)),
            ("zeta row 1 sums", Box::new(|c| c.zeta[2] = 0.2)),
            ("psi[5]", Box::new(|c| c.psi[5] = 1.5)),
            ("actions[0]", Box::new(|c| c.actions[0] = 2.0)),
            (
                "terminated[1]",
                Box::new(|c| {
                    let mut t = c.terminated.to_vec();
                    t[1] = 7;
                    c.terminated = t.into();
                }),
            ),
            ("log_pi[0]", Box::new(|c| c.log_pi[0] = 0.5)),
        ];
        for (want, corrupt) in cases {
            let mut c = good();
            corrupt(&mut c);
            let err = validate(&c, &spec(), 2, 2, 3).unwrap_err();
            assert!(err.contains(want), "{want}: got {err}");
        }
    }
}
