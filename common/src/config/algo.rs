//! The algorithms this crate trains.
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which objective the learner optimises. All three share the PPO machinery; they differ in the
/// advantage they feed it (ARCHITECTURE.md, "The PPOEM posterior", "Losses").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// Sequential Option Advantage Propagation: GOA advantages, causal option weights ζ/α.
    Soap,
    /// PPO via Expectation Maximisation: forward-backward posterior J, PPOEM GAE Q.
    Ppoem,
    /// Plain PPO without options (n = 1, no transition model).
    Ppo,
    /// PPO option-critic (the paper's PPOC baseline): a sampled option, a termination β(s) and
    /// an option policy π_Ω(z|s) (docs/comparison-algorithms.md, "PPOC and DAC").
    Ppoc,
    /// Double Actor-Critic (Zhang & Whiteson 2019): the high MDP over options and the low MDP
    /// over actions, each trained with PPO on the same samples (docs/comparison-algorithms.md, "PPOC and DAC").
    Dac,
    /// PPO with an LSTM after the features for the actor and another for the critic, trained on
    /// whole sequences with BPTT (sb3-contrib's RecurrentPPO; docs/comparison-algorithms.md, "PPO-LSTM").
    #[serde(rename = "ppo-lstm")]
    PpoLstm,
}

impl Algo {
    /// Every algorithm id, for error messages and `--help`.
    pub const ALL: [Algo; 6] = [Algo::Soap, Algo::Ppoem, Algo::Ppo, Algo::Ppoc, Algo::Dac, Algo::PpoLstm];

    /// The id as written on the command line and in config files.
    pub fn as_str(self) -> &'static str {
        match self {
            Algo::Soap => "soap",
            Algo::Ppoem => "ppoem",
            Algo::Ppo => "ppo",
            Algo::Ppoc => "ppoc",
            Algo::Dac => "dac",
            Algo::PpoLstm => "ppo-lstm",
        }
    }

    /// Whether this algorithm uses options (a transition model and n > 1 heads).
    pub fn uses_options(self) -> bool {
        !matches!(self, Algo::Ppo | Algo::PpoLstm)
    }

    /// Whether this algorithm carries a recurrent state between steps (the LSTM's h and c),
    /// which chunks ship as `state0` and the learner trains through by BPTT.
    pub fn is_recurrent(self) -> bool {
        matches!(self, Algo::PpoLstm)
    }

    /// Whether the actor samples and commits to one option (PPOC, DAC: ζ is then the one-hot
    /// of that option) instead of tracking a belief ζ through a transition model π_ψ.
    pub fn samples_options(self) -> bool {
        matches!(self, Algo::Ppoc | Algo::Dac)
    }

    /// Whether the model has SOAP's transition model π_ψ(z'|s,a,z) (SOAP and PPOEM).
    pub fn uses_transition(self) -> bool {
        matches!(self, Algo::Soap | Algo::Ppoem)
    }
}

impl fmt::Display for Algo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An algorithm id that is not one of [`Algo::ALL`].
#[derive(Debug, thiserror::Error)]
#[error("unknown algo '{0}' (known: soap, ppoem, ppo, ppoc, dac, ppo-lstm)")]
pub struct UnknownAlgo(pub String);

impl FromStr for Algo {
    type Err = UnknownAlgo;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Algo::ALL
            .into_iter()
            .find(|a| a.as_str().eq_ignore_ascii_case(s))
            .ok_or_else(|| UnknownAlgo(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_known_and_rejects_unknown() {
        assert_eq!("SOAP".parse::<Algo>().unwrap(), Algo::Soap);
        assert_eq!("ppoem".parse::<Algo>().unwrap(), Algo::Ppoem);
        assert_eq!("PPOC".parse::<Algo>().unwrap(), Algo::Ppoc);
        assert_eq!("dac".parse::<Algo>().unwrap(), Algo::Dac);
        assert_eq!("ppo-lstm".parse::<Algo>().unwrap(), Algo::PpoLstm);
        assert_eq!(serde_json::to_string(&Algo::PpoLstm).unwrap(), "\"ppo-lstm\"");
        let err = "ppo2".parse::<Algo>().unwrap_err().to_string();
        for a in Algo::ALL {
            assert!(err.contains(a.as_str()), "{err} names {a}");
        }
        assert!(err.contains("ppo2") && err.contains("soap"), "{err}");
    }
}
