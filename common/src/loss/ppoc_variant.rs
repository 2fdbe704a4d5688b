//! Which PPOC loss `--algo ppoc` trains: [`PpocVariant`] (`options.ppoc_variant`) and, for
//! this project's variant, [`PpocBaseline`] (`options.ppoc_baseline`). Config values the loss
//! coefficients carry, kept apart from the losses that read them.
use serde::{Deserialize, Serialize};

/// Which PPOC `--algo ppoc` trains (`options.ppoc_variant`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PpocVariant {
    /// The authors' final code: β(s, z) per option, z_t drawn at s_t before acting, GAE along
    /// the sampled options, the `ppoc` module's loss. The paper's PPOC rows come from it.
    #[default]
    Authors,
    /// This project's variant: one β(s), z_{t+1} drawn after acting, per-option GAE, the
    /// option-critic baseline for π_Ω (`algo::ppoc::shared_beta`).
    SoapRl,
}

impl PpocVariant {
    /// The name as written in config files.
    pub fn as_str(self) -> &'static str {
        match self {
            PpocVariant::Authors => "authors",
            PpocVariant::SoapRl => "soap-rl",
        }
    }
}

/// The baseline of the soap-rl PPOC variant's option-policy term (`options.ppoc_baseline`; see
/// `algo::ppoc::shared_beta`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PpocBaseline {
    /// `A_Ω = Q_t[z_t] − Σ_z π_Ω(z|s_t)·V_old(s_t, z)`: the option-critic's advantage of z_t.
    #[default]
    State,
    /// `Â = Q_t[z_t] − V_old(s_t, z_t)`, the option's own advantage.
    Option,
}
