//! [`Kept`]: the envs an actor keeps across reconnections to the same run, so their episodes
//! (and ζ) go on when the learner comes back.
use crate::run_setup::RunSetup;
use crate::slice_envs::SliceEnvs;
use anyhow::Result;

/// Environments an actor keeps across reconnections to the same run, by slice.
#[derive(Default)]
pub(crate) struct Kept {
    run_id: String,
    slices: Vec<SliceEnvs>,
}

impl Kept {
    /// Forgets envs of another run.
    pub(crate) fn join(&mut self, run_id: &str) {
        if self.run_id != run_id {
            self.run_id = run_id.to_string();
            self.slices.clear();
        }
    }

    /// The envs for exactly `wanted` (first_env, n_envs) slices: kept ones where they match,
    /// fresh ones otherwise; `current` (the slices held so far) goes back to the pool.
    pub(crate) fn reconcile_from(
        &mut self,
        current: Vec<SliceEnvs>,
        wanted: &[(usize, usize)],
        run: &RunSetup,
    ) -> Result<Vec<SliceEnvs>> {
        self.slices.extend(current);
        let mut out = Vec::with_capacity(wanted.len());
        for &(first, n) in wanted {
            match self.slices.iter().position(|s| s.first_env == first && s.n_envs == n) {
                Some(i) => out.push(self.slices.swap_remove(i)),
                None => out.push(SliceEnvs::new(first, n, run)?),
            }
        }
        // Envs of slices handed back are not stepped any more: a later adoption starts afresh.
        self.slices.clear();
        Ok(out)
    }

    /// [`reconcile_from`](Self::reconcile_from) with nothing held yet.
    pub(crate) fn reconcile(&mut self, wanted: &[(usize, usize)], run: &RunSetup) -> Result<Vec<SliceEnvs>> {
        self.reconcile_from(Vec::new(), wanted, run)
    }

    /// Keeps a finished session's envs for the next one. What they sent is forgotten: the
    /// next session may be with a learner restarted from an older checkpoint (in a container
    /// its run id can repeat), whose versions start below the last one sent, and waiting for
    /// it to pass that version would stall both.
    pub(crate) fn park(&mut self, mut envs: Vec<SliceEnvs>) {
        for s in &mut envs {
            s.forget_sent();
        }
        self.slices = envs;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A learner restarted from its checkpoint publishes versions below the last chunk sent:
    /// envs kept for the next session send on them, sync and async, instead of waiting.
    #[test]
    fn parked_envs_forget_what_they_sent() {
        let run = RunSetup::for_test("corridor-l3", 16);
        let mut slice = SliceEnvs::new(0, 1, &run).unwrap();
        slice.sent(40);
        slice.sent(40);
        assert!(
            !slice.ready(30, true, 2) && !slice.ready(30, false, 2),
            "within a session"
        );
        let mut kept = Kept::default();
        kept.park(vec![slice]);
        let back = kept.reconcile(&[(0, 1)], &run).unwrap();
        assert!(back[0].ready(30, true, 2) && back[0].ready(30, false, 2));
    }
}
