//! A deadline on every call into a gym env (`gym.step_timeout`): a Python `reset` or `step`
//! that hangs cannot be interrupted from Rust, so a watchdog thread notices it instead and
//! calls the process's hang hook with a line naming the env and the call. The default hook
//! logs that line and exits with [`HUNG_EXIT`]; the actor installs one that first tells the
//! learner why it leaves. Every call has a deadline of its own: acting lanes call from several
//! threads (the bridge lets one in at a time, but nothing here relies on that).
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// Exit code of a process whose env hung (the learner's and the actor's alike).
pub const HUNG_EXIT: i32 = 3;

/// How often the watchdog looks.
const TICK: Duration = Duration::from_millis(200);

/// What is called with the reason when a call overruns its deadline (it should not return).
pub type HangHook = Box<dyn Fn(&str) + Send + Sync>;

/// The calls in flight: (guard id, what, deadline), oldest first.
static CURRENT: Mutex<Vec<(u64, String, Instant)>> = Mutex::new(Vec::new());
/// The id of the next guard.
static NEXT_ID: AtomicU64 = AtomicU64::new(0);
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
        return Guard { id: None };
    };
    THREAD.get_or_init(|| {
        std::thread::Builder::new()
            .name("gym-watchdog".into())
            .spawn(watch)
            .expect("cannot start the gym watchdog thread");
    });
    let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
    let call = (id, what(), Instant::now() + timeout);
    calls().push(call);
    Guard { id: Some(id) }
}

/// The calls in flight.
fn calls() -> std::sync::MutexGuard<'static, Vec<(u64, String, Instant)>> {
    CURRENT.lock().unwrap_or_else(|e| e.into_inner())
}

/// The oldest watched call in flight, if any (what it is).
pub fn in_flight() -> Option<String> {
    calls().first().map(|(_, what, _)| what.clone())
}

/// Ends the watched call when dropped.
pub struct Guard {
    /// The call's id; None when it is not watched.
    id: Option<u64>,
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(id) = self.id {
            calls().retain(|(call, _, _)| *call != id);
        }
    }
}

fn watch() {
    loop {
        std::thread::sleep(TICK);
        let now = Instant::now();
        let overdue = (calls().iter())
            .find(|(_, _, deadline)| now > *deadline)
            .map(|(id, what, _)| (*id, what.clone()));
        if let Some((id, what)) = overdue {
            let reason = format!("{what} did not return within gym.step_timeout: the env hangs");
            match HOOK.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
                Some(hook) => hook(&reason),
                None => exit_hung(&reason),
            }
            // A hook that returned: this call is not reported again.
            calls().retain(|(call, _, _)| *call != id);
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
        // Another thread's call that returns leaves this one watched.
        std::thread::spawn(|| drop(guard_with(|| "step of env 4".into(), Some(Duration::from_secs(60)))))
            .join()
            .unwrap();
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
