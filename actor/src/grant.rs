//! Bounds on what a learner grants this actor: the sizes it sends (env slices, chunk steps)
//! are what the actor allocates its envs and rollout buffers from, so a learner that answers
//! at the actor's URL cannot make it allocate without bound. The learner itself grants at most
//! [`MAX_ENVS`] envs to an actor; the rest leave room far beyond any real run.

/// Most envs an actor steps over all its slices (the learner's own per-actor limit).
pub const MAX_ENVS: usize = 4096;
/// Longest chunk, in steps per env (SB3 runs use up to a few thousand).
pub const MAX_CHUNK_STEPS: usize = 1 << 16;
/// Most observation values one chunk's buffers may hold (2^28 f32s: 1 GiB).
pub const MAX_CHUNK_VALUES: usize = 1 << 28;

/// Checks the `(first_env, n_envs)` slices and the chunk length a learner granted, for
/// observations of `obs_dim` values.
pub fn check(slices: &[(usize, usize)], chunk_steps: usize, obs_dim: usize) -> Result<(), String> {
    if chunk_steps == 0 || chunk_steps > MAX_CHUNK_STEPS {
        return Err(format!(
            "the learner asks for chunks of {chunk_steps} steps (1..={MAX_CHUNK_STEPS} allowed)"
        ));
    }
    let mut total = 0usize;
    for &(first, n) in slices {
        if n == 0 || first.checked_add(n).is_none() {
            return Err(format!("the learner granted an invalid env slice {first}+{n}"));
        }
        total = total.saturating_add(n);
    }
    if total > MAX_ENVS {
        return Err(format!("the learner granted {total} envs (at most {MAX_ENVS} allowed)"));
    }
    let values = total.saturating_mul(chunk_steps).saturating_mul(obs_dim.max(1));
    if values > MAX_CHUNK_VALUES {
        return Err(format!(
            "the learner's grant ({total} envs x {chunk_steps} steps x {obs_dim} observation values) exceeds \
             {MAX_CHUNK_VALUES} values per chunk"
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grants_beyond_the_bounds_are_refused() {
        assert!(check(&[(0, 8)], 64, 5).is_ok());
        assert!(check(&[(0, 2), (6, 2)], 2048, 376).is_ok());
        for (slices, steps, dim) in [
            (vec![(0, 8)], 0, 5),
            (vec![(0, 8)], MAX_CHUNK_STEPS + 1, 5),
            (vec![(0, MAX_ENVS + 1)], 64, 5),
            (vec![(0, MAX_ENVS), (MAX_ENVS, 1)], 64, 5),
            (vec![(usize::MAX, 2)], 64, 5),
            (vec![(0, 0)], 64, 5),
            (vec![(0, 4096)], 65536, 84 * 84 * 4),
        ] {
            let err = check(&slices, steps, dim).unwrap_err();
            assert!(err.contains("learner"), "{err}");
        }
    }
}
