//! Acting: the loop every actor (and the in-process learner) runs to collect rollouts.
mod belief;
mod collector;
mod episode_stats;
mod evaluate;
mod lanes;
mod memory;
mod option_table;
mod recurrent;
mod sampled_option;
mod sampling;

pub use collector::{ActingError, Collector};
pub use episode_stats::{EpisodeStats, WINDOW};
pub use evaluate::{evaluate, play, EvalSummary, Played, Until};
pub use lanes::Lanes;
pub use option_table::{option_table, ObservationRow, OptionTable, ZetaGroup, MAX_OBSERVATIONS};

pub use sampling::{gaussian_log_prob, mixture, sample_index, sample_option_gaussian, HALF_LN_2PI};
