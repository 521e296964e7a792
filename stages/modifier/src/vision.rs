//! The timestamped vision observations of the last few seconds, and what the agonist
//! modifier asks of them: the racket at an instant, the shuttle over a window.

use glam::DVec3;
use myoflow_schema::{Observation, Targets, Trace};

use crate::report::AgonistSkip;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    capture_ns: u64,
    racket: Option<DVec3>,
    shuttle: Option<DVec3>,
    trace: Trace,
}

/// The racket at the hit time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RacketAt {
    pub position_m: DVec3,
    pub bracket_ns: [u64; 2],
    /// Trace of the later observation: the frame that completed the estimate.
    pub trace: Trace,
}

/// A ring of observations, oldest overwritten first; allocated once.
#[derive(Debug, Clone)]
pub(crate) struct VisionLog {
    buf: Vec<Sample>,
    next: usize,
    len: usize,
}

fn position(o: &Observation) -> Option<DVec3> {
    let p = DVec3::from_array(o.position_m);
    (o.valid != 0 && p.is_finite()).then_some(p)
}

impl VisionLog {
    pub fn new(capacity: usize) -> Self {
        Self {
            buf: vec![
                Sample {
                    capture_ns: 0,
                    racket: None,
                    shuttle: None,
                    trace: Trace::ZERO,
                };
                capacity
            ],
            next: 0,
            len: 0,
        }
    }

    /// Keeps `t` if it holds a valid racket or shuttle position; returns whether it did.
    pub fn push(&mut self, t: &Targets) -> bool {
        let s = Sample {
            capture_ns: t.capture_ns,
            racket: position(&t.racket),
            shuttle: position(&t.shuttle),
            trace: t.header.trace,
        };
        if s.racket.is_none() && s.shuttle.is_none() {
            return false;
        }
        self.buf[self.next] = s;
        self.next = (self.next + 1) % self.buf.len();
        self.len = (self.len + 1).min(self.buf.len());
        true
    }

    fn samples(&self) -> &[Sample] {
        &self.buf[..self.len]
    }

    /// The racket position at `hit_ns`, linear in time between the latest valid observation
    /// captured at or before it and the earliest captured at or after it (not the nearest
    /// frame: at swing speed a frame is ~10 cm of racket travel). Arrival order does not
    /// matter, only capture times.
    pub fn racket_at(&self, hit_ns: u64, max_gap_ns: u64) -> Result<RacketAt, AgonistSkip> {
        let mut before: Option<(u64, DVec3, Trace)> = None;
        let mut after: Option<(u64, DVec3, Trace)> = None;
        for s in self.samples() {
            let Some(p) = s.racket else { continue };
            let t = s.capture_ns;
            if t <= hit_ns && before.is_none_or(|b| t > b.0) {
                before = Some((t, p, s.trace));
            }
            if t >= hit_ns && after.is_none_or(|a| t < a.0) {
                after = Some((t, p, s.trace));
            }
        }
        let (t0, p0, _) = before.ok_or(AgonistSkip::NoRacketBefore { hit_ns })?;
        let (t1, p1, trace) = after.ok_or(AgonistSkip::NoRacketAfter { hit_ns })?;
        if t1 - t0 > max_gap_ns {
            return Err(AgonistSkip::BracketTooWide {
                before_ns: t0,
                after_ns: t1,
                max_gap_ns,
            });
        }
        let position_m = if t1 == t0 {
            p0
        } else {
            let f = (hit_ns - t0) as f64 / (t1 - t0) as f64;
            p0 + (p1 - p0) * f
        };
        Ok(RacketAt {
            position_m,
            bracket_ns: [t0, t1],
            trace,
        })
    }

    /// Mean of the valid shuttle positions captured in `[from_ns, to_ns]`, and how many.
    pub fn shuttle_mean(&self, from_ns: u64, to_ns: u64) -> Option<(DVec3, usize)> {
        let (sum, n) = self
            .samples()
            .iter()
            .filter(|s| (from_ns..=to_ns).contains(&s.capture_ns))
            .filter_map(|s| s.shuttle)
            .fold((DVec3::ZERO, 0usize), |(sum, n), p| (sum + p, n + 1));
        (n > 0).then(|| (sum / n as f64, n))
    }
}
