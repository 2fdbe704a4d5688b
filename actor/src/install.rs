//! Installing a weights version from the learner into the acting loop: the async chunk
//! budget, the run's normalisation statistics in every slice, and the decoded network.
use crate::acting::Acting;
use crate::failure::{fatal, Failure};
use crate::run_setup::RunSetup;
use crate::slice_envs::SliceEnvs;
use anyhow::anyhow;
use soap_common::model::InferenceNet;
use soap_proto::Weights;

impl Acting {
    /// Installs `w`: the async budget, the run's normalisation statistics, the network.
    pub(crate) fn install(&mut self, w: &Weights, run: &RunSetup, envs: &mut [SliceEnvs]) -> Result<(), Failure> {
        if w.chunk_budget > 0 {
            self.per_version = w.chunk_budget as usize;
        }
        if let (Some(msg), true) = (&w.normalizer, run.config.ppo.normalize) {
            let global = soap_proto::norm::from_wire(msg.clone())
                .map_err(|e| fatal(anyhow!("normaliser from the learner: {e}")))?;
            for s in envs.iter_mut() {
                s.install_normalizer(&global);
            }
        }
        if self.policy.as_ref().is_none_or(|(v, _)| *v != w.version) {
            let tensors = soap_proto::weights::decode(&w.safetensors).map_err(fatal)?;
            let net = InferenceNet::from_tensors(&run.spec, &tensors)
                .map_err(|e| fatal(anyhow!("weights do not fit the network: {e}")))?;
            self.policy = Some((w.version, net));
        }
        Ok(())
    }
}
