//! A deadline on every call into a gym env (`gym.step_timeout`): a Python `reset` or `step`
//! that hangs cannot be interrupted from Rust, so a watchdog thread notices it instead and
//! calls the process's hang hook with a line naming the env and the call. The default hook
//! logs that line and exits with [`HUNG_EXIT`]; the actor installs one that first tells the
//! learner why it leaves. One call runs at a time (the interpreter's lock), so one slot suffices.
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Exit code of a process whose env hung (the learner's and the actor's alike).
pub const HUNG_EXIT: i32 = 3;

/// How often the watchdog looks.
const TICK: Duration = Duration::from_millis(200);

/// What is called with the reason when a call overruns its deadline (it should not return).
pub type HangHook = Box<dyn Fn(&str) + Send + Sync>;

/// The call in flight: (what, deadline).
static CURRENT: Mutex<Option<(String, Instant)>> = Mutex::new(None);
/// The deadline of every call of this process (`gym.step_timeout`, set by
/// [`super::configure`]; None: no deadline).
static TIMEOUT: Mutex<Option<Duration>> = Mutex::new(None);
static HOOK: Mutex<Option<HangHook>> = Mutex::new(None);
static THREAD: OnceLock<()> = OnceLock::new();

/// The default end of a process whose env hangs: the reason logged, exit [`HUNG_EXIT`].
pub fn exit_hung(reason: &str) -> ! {
    tracing::error!("{reason}");
    std::process::exit(HUNG_EXIT)
}

/// Replaces the hang hook (see the module docs).
pub fn set_hang_hook(hook: HangHook) {
    *HOOK.lock().unwrap_or_else(|e| e.into_inner()) = Some(hook);
}

/// Sets the deadline of every call (None: none).
pub fn set_timeout(timeout: Option<Duration>) {
    *TIMEOUT.lock().unwrap_or_else(|e| e.into_inner()) = timeout;
}

/// The call `what` is in flight until the guard drops, with the process's deadline.
pub fn guard(what: impl FnOnce() -> String) -> Guard {
    guard_with(what, *TIMEOUT.lock().unwrap_or_else(|e| e.into_inner()))
}

/// As [`guard`] with an explicit deadline; with `timeout` None nothing is watched.
pub fn guard_with(what: impl FnOnce() -> String, timeout: Option<Duration>) -> Guard {
    let Some(timeout) = timeout else {
        return Guard { armed: false };
    };
    THREAD.get_or_init(|| {
        std::thread::Builder::new()
            .name("gym-watchdog".into())
            .spawn(watch)
            .expect("cannot start the gym watchdog thread");
    });
    *CURRENT.lock().unwrap_or_else(|e| e.into_inner()) = Some((what(), Instant::now() + timeout));
    Guard { armed: true }
}

/// The watched call in flight, if any (what it is).
pub fn in_flight() -> Option<String> {
    CURRENT
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .as_ref()
        .map(|(what, _)| what.clone())
}

/// Ends the watched call when dropped.
pub struct Guard {
    armed: bool,
}

impl Drop for Guard {
    fn drop(&mut self) {
        if self.armed {
            *CURRENT.lock().unwrap_or_else(|e| e.into_inner()) = None;
        }
    }
}

fn watch() {
    loop {
        std::thread::sleep(TICK);
        let overdue = CURRENT
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
            .filter(|(_, deadline)| Instant::now() > *deadline)
            .map(|(what, _)| what.clone());
        if let Some(what) = overdue {
            let reason = format!("{what} did not return within gym.step_timeout: the env hangs");
            match HOOK.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
                Some(hook) => hook(&reason),
                None => exit_hung(&reason),
            }
            // A hook that returned: watch the next call.
            *CURRENT.lock().unwrap_or_else(|e| e.into_inner()) = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;

    #[test]
    fn an_overdue_call_reaches_the_hook_and_a_finished_one_does_not() {
        let seen = Arc::new(AtomicUsize::new(0));
        let last = Arc::new(Mutex::new(String::new()));
        let (s, l) = (seen.clone(), last.clone());
        set_hang_hook(Box::new(move |reason| {
            s.fetch_add(1, Ordering::SeqCst);
            *l.lock().unwrap() = reason.to_string();
        }));
        {
            let _quick = guard_with(|| "step of env 0".into(), Some(Duration::from_millis(300)));
        }
        std::thread::sleep(Duration::from_millis(600));
        assert_eq!(seen.load(Ordering::SeqCst), 0, "a call that returned in time");
        let slow = guard_with(
            || "step of env 3 (gym:Hang-v0)".into(),
            Some(Duration::from_millis(100)),
        );
        assert_eq!(in_flight().as_deref(), Some("step of env 3 (gym:Hang-v0)"));
        std::thread::sleep(Duration::from_millis(700));
        drop(slow);
        assert_eq!(in_flight(), None);
        assert_eq!(seen.load(Ordering::SeqCst), 1);
        let reason = last.lock().unwrap().clone();
        assert!(
            reason.contains("env 3 (gym:Hang-v0)") && reason.contains("gym.step_timeout"),
            "{reason}"
        );
        let _unwatched = guard_with(|| unreachable!("no timeout: nothing is recorded"), None);
    }
}
