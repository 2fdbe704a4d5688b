//! Episode statistics as SB3 reports them: means over the last 100 finished episodes
//! (`ep_rew_mean`, `ep_len_mean`), the figure the paper's tables quote.
use serde::{Deserialize, Serialize};
use soap_envs::EpisodeInfo;
use std::collections::VecDeque;

/// How many recent episodes the means cover (SB3's `stats_window_size`).
pub const WINDOW: usize = 100;

/// Recent finished episodes and the total count.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    recent: VecDeque<EpisodeInfo>,
    total: u64,
}

impl EpisodeStats {
    /// Records finished episodes, keeping the last [`WINDOW`].
    pub fn extend(&mut self, episodes: &[EpisodeInfo]) {
        for ep in episodes {
            if self.recent.len() == WINDOW {
                self.recent.pop_front();
            }
            self.recent.push_back(*ep);
            self.total += 1;
        }
    }

    /// Episodes finished so far.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// Mean return of the window; NaN before the first episode ends (SB3 logs nothing then).
    pub fn mean_return(&self) -> f64 {
        mean(self.recent.iter().map(|e| e.ret))
    }

    /// Mean length of the window; NaN before the first episode ends.
    pub fn mean_len(&self) -> f64 {
        mean(self.recent.iter().map(|e| e.len as f64))
    }
}

fn mean(values: impl ExactSizeIterator<Item = f64>) -> f64 {
    let n = values.len();
    if n == 0 {
        f64::NAN
    } else {
        values.sum::<f64>() / n as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_last_hundred() {
        let mut s = EpisodeStats::default();
        assert!(s.mean_return().is_nan());
        let eps: Vec<_> = (0..150)
            .map(|i| EpisodeInfo {
                env_index: 0,
                ret: i as f64,
                len: 2,
            })
            .collect();
        s.extend(&eps);
        assert_eq!(s.total(), 150);
        assert_eq!(s.mean_return(), (50..150).sum::<i32>() as f64 / 100.0);
        assert_eq!(s.mean_len(), 2.0);
    }
}
