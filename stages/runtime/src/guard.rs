//! A stage's last words on every way out of its loop.
//!
//! The motor driver must command the offset tensions whether its loop ended because it was
//! told to stop, because a call failed (an error returned with `?`), or because something
//! panicked: a driver that just vanishes leaves the boards at the last target tension until
//! their own watchdog relaxes the motors. [`run_guarded`] runs the loop and then the stage's
//! shutdown, in every one of those cases, before the error is returned or the panic goes on.
//! (SIGKILL and power loss remain for the boards' watchdog: no process can act on those.)

use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};

/// How a stage's loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitCause {
    /// The loop returned: its work is done, or SIGINT/SIGTERM ended `Stage::wait`.
    Finished,
    /// The loop returned an error.
    Error,
    /// The loop panicked.
    Panic,
}

impl ExitCause {
    /// Lower-case name for summaries and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            ExitCause::Finished => "finished",
            ExitCause::Error => "error",
            ExitCause::Panic => "panic",
        }
    }
}

/// Runs `body` on `state`, then `shutdown` on the same state with the way `body` ended:
/// after a return, an error or a panic alike. The error is returned and the panic resumed
/// after `shutdown` (whose own panic, if any, is caught and reported, so that it cannot hide
/// the first one). The panic hook has already printed the panic's message and location.
pub fn run_guarded<S, T, E>(
    state: &mut S,
    body: impl FnOnce(&mut S) -> Result<T, E>,
    shutdown: impl FnOnce(&mut S, ExitCause),
) -> Result<T, E> {
    let outcome = catch_unwind(AssertUnwindSafe(|| body(state)));
    let cause = match &outcome {
        Ok(Ok(_)) => ExitCause::Finished,
        Ok(Err(_)) => ExitCause::Error,
        Err(_) => ExitCause::Panic,
    };
    if catch_unwind(AssertUnwindSafe(|| shutdown(state, cause))).is_err() {
        eprintln!("the stage's shutdown panicked too (after its loop ended by {cause:?})");
    }
    match outcome {
        Ok(result) => result,
        Err(payload) => resume_unwind(payload),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ran(
        body: impl FnOnce(&mut Vec<&'static str>) -> Result<(), String>,
    ) -> (Vec<&'static str>, Option<ExitCause>, bool) {
        let mut log = Vec::new();
        let mut cause = None;
        let panicked = catch_unwind(AssertUnwindSafe(|| {
            let _ = run_guarded(&mut log, body, |l, c| {
                l.push("shutdown");
                cause = Some(c);
            });
        }))
        .is_err();
        (log, cause, panicked)
    }

    #[test]
    fn the_shutdown_runs_after_a_return_an_error_and_a_panic() {
        assert_eq!(
            ran(|l| {
                l.push("loop");
                Ok(())
            }),
            (vec!["loop", "shutdown"], Some(ExitCause::Finished), false)
        );
        assert_eq!(
            ran(|l| {
                l.push("loop");
                Err("bus gone".into())
            }),
            (vec!["loop", "shutdown"], Some(ExitCause::Error), false)
        );
        let (log, cause, panicked) = ran(|l| {
            l.push("loop");
            panic!("injected");
        });
        assert_eq!(
            (log, cause, panicked),
            (vec!["loop", "shutdown"], Some(ExitCause::Panic), true)
        );
    }

    #[test]
    fn the_error_comes_back_to_the_caller() {
        let mut n = 0;
        let r: Result<(), &str> = run_guarded(&mut n, |_| Err("timeout"), |n, _| *n += 1);
        assert_eq!((r, n), (Err("timeout"), 1));
    }
}
