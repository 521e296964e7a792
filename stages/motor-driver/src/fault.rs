//! Faults injected on purpose, for the tests that prove the safe stop runs on every exit
//! path of the real process (`--inject-fault panic@N` and friends): the same binary, the
//! same loop, only the failure is forced.

use std::str::FromStr;

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// The loop panics.
    Panic,
    /// The loop returns an error (as any `?` on a failed call would).
    Error,
    /// The backend stops delivering readings: every receive fails from then on (sending
    /// still works, as when a bus's receive path breaks).
    Backend,
}

/// `KIND@STEP`: the fault at the driver's step number `STEP` (1 = first control step).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fault {
    pub kind: FaultKind,
    pub at_step: u64,
}

impl FromStr for Fault {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (kind, step) = s
            .split_once('@')
            .ok_or_else(|| format!("{s:?}: expected KIND@STEP, e.g. panic@500"))?;
        let kind = match kind {
            "panic" => FaultKind::Panic,
            "error" => FaultKind::Error,
            "backend" => FaultKind::Backend,
            k => return Err(format!("{k:?}: the fault is one of panic, error, backend")),
        };
        let at_step = step
            .parse()
            .map_err(|e| format!("{step:?}: the step is a number ({e})"))?;
        Ok(Fault { kind, at_step })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_kind_and_step_and_names_what_is_wrong() {
        assert_eq!(
            "backend@42".parse(),
            Ok(Fault {
                kind: FaultKind::Backend,
                at_step: 42
            })
        );
        assert!("panic".parse::<Fault>().unwrap_err().contains("KIND@STEP"));
        assert!(
            "boom@1"
                .parse::<Fault>()
                .unwrap_err()
                .contains("panic, error, backend")
        );
        assert!("error@x".parse::<Fault>().unwrap_err().contains("number"));
    }
}
