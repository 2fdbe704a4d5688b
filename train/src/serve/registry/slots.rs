//! Env slot assignment: which range of the run's envs a newcomer gets (sync: free slots or
//! slots another actor only adopted; async: the lowest env indices free between the connected
//! actors), and handing adopted slices back to a newcomer.
use super::RegisterError;
use super::Registry;
use soap_proto::EnvSlice;

/// Taken-back slices remembered per actor, to tell its late chunks from bad ones.
const KEEP_RELEASED: usize = 8;

/// A contiguous range of the run's envs, `first..first + n`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Slice {
    /// Global index of its first env.
    pub first: usize,
    /// Envs in it.
    pub n: usize,
}

impl Slice {
    pub(super) fn end(self) -> usize {
        self.first + self.n
    }
}

impl From<Slice> for EnvSlice {
    fn from(s: Slice) -> Self {
        EnvSlice {
            first_env: s.first as u32,
            n_envs: s.n as u32,
        }
    }
}

impl Registry {
    /// Sync: a slot is available when nobody steps it or its stepper only adopted it.
    fn available(&self, i: usize) -> bool {
        match self.slots[i] {
            None => true,
            Some(holder) => self
                .actors
                .get(&holder)
                .is_none_or(|a| !(a.first_env..a.first_env + a.n_envs).contains(&i)),
        }
    }

    /// Sync: the first available range of `n` slots (0: the whole first maximal range).
    pub(super) fn free_sync_range(&self, n: usize) -> Result<Slice, RegisterError> {
        let total = self.slots.len();
        let free = (0..total).filter(|&i| self.available(i)).count();
        let no_slots = RegisterError::NoSlots {
            wanted: n.max(1),
            total,
            free,
        };
        if n == 0 {
            let first = (0..total).find(|&i| self.available(i)).ok_or(no_slots)?;
            let len = (first..total).take_while(|&i| self.available(i)).count();
            return Ok(Slice { first, n: len });
        }
        (0..=total - n)
            .find(|&s| (s..s + n).all(|i| self.available(i)))
            .map(|first| Slice { first, n })
            .ok_or(no_slots)
    }

    /// Sync: removes `range` from the adopted slices of whoever steps it now.
    pub(super) fn take_back(&mut self, range: Slice) {
        for a in self.actors.values_mut() {
            let mut kept = Vec::new();
            for s in std::mem::take(&mut a.adopted) {
                if s.end() <= range.first || range.end() <= s.first {
                    kept.push(s);
                    continue;
                }
                if a.released.len() >= KEEP_RELEASED {
                    a.released.remove(0);
                }
                a.released.push(s);
                if s.first < range.first {
                    kept.push(Slice {
                        first: s.first,
                        n: range.first - s.first,
                    });
                }
                if range.end() < s.end() {
                    kept.push(Slice {
                        first: range.end(),
                        n: s.end() - range.end(),
                    });
                }
            }
            a.adopted = kept;
        }
    }

    /// Async: the lowest index where `n` envs fit between the connected actors' ranges.
    pub(super) fn free_async_start(&self, n: usize) -> usize {
        let mut taken: Vec<(usize, usize)> = self
            .actors
            .values()
            .filter(|a| a.connected)
            .map(|a| (a.first_env, a.first_env + a.n_envs))
            .collect();
        taken.sort_unstable();
        let mut start = 0;
        for (first, end) in taken {
            if first >= start + n {
                break;
            }
            start = start.max(end);
        }
        start
    }
}
