//! The timestamped vision observations of the last few seconds, and what the agonist
//! modifier asks of them: the shuttle where it hung before the swing reached it, and the
//! racket where it passed closest to it.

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

/// The racket at its closest approach to the shuttle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RacketAt {
    pub position_m: DVec3,
    /// When it was there (linear between two frames), ns.
    pub time_ns: u64,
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

    /// Every valid racket observation kept, as (capture time ns, position m, trace), in
    /// ring order (not sorted).
    pub fn rackets(&self) -> impl Iterator<Item = (u64, DVec3, Trace)> + '_ {
        self.samples()
            .iter()
            .filter_map(|s| Some((s.capture_ns, s.racket?, s.trace)))
    }

    /// The racket where it passed closest to `shuttle_m`, within `search_ns` of the planned
    /// hit `hit_ns`: the racket track is linear in time between consecutive valid
    /// observations (at swing speed a frame is ~10 cm of travel, so the nearest frame is
    /// not enough), and each piece is searched for its closest point. Closest approach
    /// rather than the racket at the planned instant, because a swing that runs early or
    /// late still passes the shuttle, and only the miss across its path is what a joint
    /// correction can remove (along the path it is timing). The track must cover the
    /// planned hit itself (observations before and after it, at most `max_gap_ns` apart),
    /// and pieces longer than `max_gap_ns` (lost frames) are not searched. Capture times
    /// decide, not arrival order.
    pub fn racket_closest(
        &self,
        shuttle_m: DVec3,
        hit_ns: u64,
        search_ns: u64,
        max_gap_ns: u64,
    ) -> Result<RacketAt, AgonistSkip> {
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
        let (t0, p0, trace0) = before.ok_or(AgonistSkip::NoRacketBefore { hit_ns })?;
        let (t1, p1, trace1) = after.ok_or(AgonistSkip::NoRacketAfter { hit_ns })?;
        if t1 - t0 > max_gap_ns {
            return Err(AgonistSkip::BracketTooWide {
                before_ns: t0,
                after_ns: t1,
                max_gap_ns,
            });
        }
        // The racket at the planned instant is the first candidate (the only one when a
        // frame was captured exactly then).
        let at_hit = if t1 == t0 {
            p0
        } else {
            p0 + (p1 - p0) * ((hit_ns - t0) as f64 / (t1 - t0) as f64)
        };
        let mut best = (
            (shuttle_m - at_hit).length(),
            RacketAt {
                position_m: at_hit,
                time_ns: hit_ns,
                bracket_ns: [t0, t1],
                trace: if t1 == t0 { trace0 } else { trace1 },
            },
        );
        let (lo, hi) = (
            hit_ns.saturating_sub(search_ns),
            hit_ns.saturating_add(search_ns),
        );
        // Walk the racket observations in capture order without sorting a copy: each step
        // takes the earliest one captured after the previous (a handful of frames lie in
        // the window, so the rescans cost little and nothing is allocated).
        let mut prev: Option<(u64, DVec3)> = None;
        let mut after_ns = lo.checked_sub(1);
        while let Some(next) = self.next_after(after_ns, hi, |s| s.racket) {
            if let Some((ta, pa)) = prev {
                let (tb, pb, trace) = next;
                if tb - ta <= max_gap_ns {
                    let d = pb - pa;
                    let f = if d.length_squared() > 0.0 {
                        ((shuttle_m - pa).dot(d) / d.length_squared()).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let position_m = pa + d * f;
                    let dist = (shuttle_m - position_m).length();
                    if dist < best.0 {
                        let time_ns = ta + ((tb - ta) as f64 * f).round() as u64;
                        let at = RacketAt {
                            position_m,
                            time_ns,
                            bracket_ns: [ta, tb],
                            trace,
                        };
                        best = (dist, at);
                    }
                }
            }
            prev = Some((next.0, next.1));
            after_ns = Some(next.0);
        }
        Ok(best.1)
    }

    /// The observation captured earliest after `after_ns` (any, if `None`) and at or before
    /// `until_ns` that `pick` finds a position in: its capture time, position and trace.
    fn next_after(
        &self,
        after_ns: Option<u64>,
        until_ns: u64,
        pick: fn(&Sample) -> Option<DVec3>,
    ) -> Option<(u64, DVec3, Trace)> {
        let mut best: Option<(u64, DVec3, Trace)> = None;
        for s in self.samples() {
            let Some(p) = pick(s) else { continue };
            let t = s.capture_ns;
            if after_ns.is_some_and(|a| t <= a) || t > until_ns {
                continue;
            }
            if best.is_none_or(|b| t < b.0) {
                best = Some((t, p, s.trace));
            }
        }
        best
    }

    /// The hanging shuttle before the racket reached it: the mean of the valid shuttle
    /// positions captured in `[from_ns, to_ns]`, taken in capture order up to the first
    /// that lies more than `moved_m` from the mean so far (struck: a swing that arrives
    /// early hits it before the planned hit time, and the flying shuttle must not drag
    /// the mean). Returns the mean and how many positions went into it.
    pub fn shuttle_at_rest(
        &self,
        from_ns: u64,
        to_ns: u64,
        moved_m: f64,
    ) -> Option<(DVec3, usize)> {
        let (mut sum, mut n) = (DVec3::ZERO, 0usize);
        let mut after_ns = from_ns.checked_sub(1);
        while let Some((t, p, _)) = self.next_after(after_ns, to_ns, |s| s.shuttle) {
            if n > 0 && (p - sum / n as f64).length() > moved_m {
                break;
            }
            sum += p;
            n += 1;
            after_ns = Some(t);
        }
        (n > 0).then(|| (sum / n as f64, n))
    }
}
