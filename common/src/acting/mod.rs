//! Acting: the loop every actor (and the in-process learner) runs to collect rollouts.
mod collector;
mod episode_stats;
mod evaluate;
mod sampled_option;
mod sampling;

pub use collector::{ActingError, Collector};
pub use episode_stats::{EpisodeStats, WINDOW};
pub use evaluate::evaluate;

pub use sampling::{gaussian_log_prob, mixture, sample_index, sample_option_gaussian};
