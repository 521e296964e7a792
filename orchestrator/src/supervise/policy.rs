//! The supervisor's decisions, without processes or clocks: is a stage hung, and what to do
//! when one ended.

use crate::pipeline::{RestartPolicy, StageSpec};
use std::time::{Duration, Instant};

/// A started stage has this long to send its first heartbeat (it loads its files, opens
/// cameras, builds OpenCV renderers first; debug builds on a loaded machine are slow).
pub const START_GRACE: Duration = Duration::from_secs(15);

/// What happens after a stage's process ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decision {
    /// Start it again as restart number `n`, after `after`.
    Restart { n: u32, after: Duration },
    /// The run fails with this message.
    Fail(String),
}

/// How long a running stage has been silent, if that makes it hung: no heartbeat for more
/// than `timeout` since the last one, or none within [`START_GRACE`] of its start.
pub fn hung(
    now: Instant,
    started: Instant,
    last_heartbeat: Option<Instant>,
    timeout: Duration,
) -> Option<Duration> {
    match last_heartbeat {
        Some(t) => Some(now.saturating_duration_since(t)).filter(|d| *d > timeout),
        None => Some(now.saturating_duration_since(started)).filter(|d| *d > START_GRACE),
    }
}

/// The decision for `spec` (at its `policy`, after `done` restarts) whose process ended;
/// `clean` is an exit with status 0, `how` says how it ended for the message.
pub fn decide(
    spec: &StageSpec,
    policy: RestartPolicy,
    lockstep: bool,
    done: u32,
    clean: bool,
    how: &str,
) -> Decision {
    let name = &spec.name;
    if lockstep {
        return Decision::Fail(format!(
            "stage '{name}' {how} in a lockstep run: a restart cannot be deterministic, \
             so the run fails"
        ));
    }
    if !policy.restarts(clean) {
        let why = match policy {
            RestartPolicy::Never => "its restart policy is \"never\"",
            _ => "restart = \"on-failure\" does not restart a clean exit",
        };
        return Decision::Fail(format!("stage '{name}' {how}; {why}"));
    }
    if done >= spec.max_restarts {
        return Decision::Fail(format!(
            "stage '{name}' {how} and has used up its {} restart(s) (max_restarts)",
            spec.max_restarts
        ));
    }
    let n = done + 1;
    Decision::Restart {
        n,
        after: spec.backoff(n),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(max_restarts: u32) -> StageSpec {
        StageSpec {
            name: "converter".into(),
            binary: "b".into(),
            args: vec![],
            stop_order: 0,
            cpu: None,
            priority: None,
            lock_memory: false,
            restart: RestartPolicy::OnFailure,
            max_restarts,
            backoff_ms: 100,
        }
    }

    #[test]
    fn a_silent_stage_is_hung_only_past_its_timeout() {
        let t0 = Instant::now();
        let at = |ms| t0 + Duration::from_millis(ms);
        let timeout = Duration::from_millis(300);
        assert_eq!(hung(at(1000), t0, Some(at(800)), timeout), None);
        assert_eq!(
            hung(at(1000), t0, Some(at(650)), timeout),
            Some(Duration::from_millis(350))
        );
        // Before its first heartbeat a stage has the start grace.
        assert_eq!(hung(at(5000), t0, None, timeout), None);
        assert!(
            hung(
                t0 + START_GRACE + Duration::from_millis(1),
                t0,
                None,
                timeout
            )
            .is_some()
        );
    }

    #[test]
    fn restarts_follow_policy_count_and_clock() {
        let s = spec(2);
        let on_failure = RestartPolicy::OnFailure;
        assert_eq!(
            decide(&s, on_failure, false, 0, false, "was killed"),
            Decision::Restart {
                n: 1,
                after: Duration::from_millis(100)
            }
        );
        assert_eq!(
            decide(&s, on_failure, false, 1, false, "was killed"),
            Decision::Restart {
                n: 2,
                after: Duration::from_millis(200)
            }
        );
        let Decision::Fail(m) = decide(&s, on_failure, false, 2, false, "was killed") else {
            panic!("a third restart was allowed");
        };
        assert!(
            m.contains("'converter'") && m.contains("max_restarts"),
            "{m}"
        );
        let Decision::Fail(m) = decide(&s, on_failure, false, 0, true, "exited") else {
            panic!("on-failure restarted a clean exit");
        };
        assert!(m.contains("on-failure"), "{m}");
        assert!(matches!(
            decide(&s, RestartPolicy::Always, false, 0, true, "exited"),
            Decision::Restart { n: 1, .. }
        ));
        assert!(matches!(
            decide(&s, RestartPolicy::Never, false, 0, false, "crashed"),
            Decision::Fail(_)
        ));
        let Decision::Fail(m) = decide(&s, RestartPolicy::Always, true, 0, false, "was killed")
        else {
            panic!("lockstep restarted a stage");
        };
        assert!(m.contains("lockstep"), "{m}");
    }
}
