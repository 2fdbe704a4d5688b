//! Gathers one minibatch of samples out of a rollout and its targets into candle tensors.
use soap_common::candle_core::{Device, Result, Tensor};
use soap_common::config::Algo;
use soap_common::env::Space;
use soap_common::loss::Minibatch;
use soap_common::option_math::Targets;
use soap_common::trajectory::Rollout;

/// Reused gather buffers (one per field) so building a minibatch allocates only the tensors.
#[derive(Default)]
pub struct MinibatchBuilder {
    buf: Vec<f32>,
}

impl MinibatchBuilder {
    /// The samples `idx` of `rollout`/`targets` as a [`Minibatch`] for `algo`.
    pub fn build(
        &mut self,
        algo: Algo,
        action_space: &Space,
        rollout: &Rollout,
        targets: &Targets<f32>,
        idx: &[usize],
    ) -> Result<Minibatch> {
        let s = rollout.shape;
        let (b, n) = (idx.len(), s.n_options);
        let dev = Device::Cpu;
        let mut take = |src: &[f32], width: usize, shape: &[usize]| -> Result<Tensor> {
            self.buf.clear();
            for &i in idx {
                self.buf.extend_from_slice(&src[i * width..(i + 1) * width]);
            }
            Tensor::from_slice(&self.buf, shape, &dev)
        };
        let obs = take(&rollout.obs, s.obs_dim, &[b, s.obs_dim])?;
        let actions = match action_space {
            Space::Discrete(_) => {
                let a: Vec<u32> = idx.iter().map(|&i| rollout.actions[i] as u32).collect();
                Tensor::from_vec(a, b, &dev)?
            }
            Space::Box { .. } => take(&rollout.actions, s.act_dim, &[b, s.act_dim])?,
        };
        let zeta = take(&rollout.zeta, n, &[b, n])?;
        let alpha = take(&targets.alpha, 1, &[b])?;
        let log_pi_old = take(&rollout.log_pi, n, &[b, n])?;
        let psi_old = take(&rollout.psi, n * n, &[b, n, n])?;
        let returns = take(&targets.returns, n, &[b, n])?;
        let values_old = take(&rollout.value, n, &[b, n])?;
        let adv = match algo {
            Algo::Soap => take(targets.adv(), n, &[b, n])?,
            Algo::Ppo => take(targets.adv(), 1, &[b, 1])?,
            Algo::Ppoem => take(targets.adv(), n * n, &[b, n, n])?,
        };
        let joint = match algo {
            Algo::Ppoem => Some(take(&targets.joint, n * n, &[b, n, n])?),
            _ => None,
        };
        Ok(Minibatch {
            obs,
            actions,
            zeta,
            alpha,
            log_pi_old,
            psi_old,
            returns,
            values_old,
            adv,
            joint,
        })
    }
}
