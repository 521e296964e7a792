//! The agonist modifier's side of a trial (Eqs. 3-5): the shuttle at rest, the racket at
//! its closest approach from the model and its fitted error, and theta_diff.

use glam::DVec3;
use myoflow_model::laws::{fit_racket_error, position_error, theta_diff};
use myoflow_schema::{MAX_JOINTS, Trace};

use super::Modifier;
use crate::params::RacketEstimate;
use crate::report::{AgonistEstimate, AgonistOutcome, AgonistSkip};
use crate::vision::RacketAt;

impl Modifier {
    pub(super) fn finish_agonist(&mut self) -> AgonistOutcome {
        let outcome = self.estimate_agonist();
        match &outcome {
            Ok((est, trace)) => {
                let n = self.joints;
                if self.params.accumulate_agonist && self.theta_valid {
                    for (t, d) in self.theta_total[..n].iter_mut().zip(&est.theta_diff_rad) {
                        *t += d;
                    }
                } else {
                    self.theta_total = est.theta_diff_rad;
                }
                self.theta_valid = true;
                self.agonist_trace = *trace;
            }
            Err(_) if !self.params.accumulate_agonist => {
                self.theta_valid = false;
                self.theta_total = [0.0; MAX_JOINTS];
            }
            Err(_) => {}
        }
        match outcome {
            Ok((est, _)) => AgonistOutcome::Computed(est),
            Err(skip) => AgonistOutcome::Skipped(skip),
        }
    }

    pub(super) fn estimate_agonist(&mut self) -> Result<(AgonistEstimate, Trace), AgonistSkip> {
        let p = &self.params;
        if !p.agonist_enabled {
            return Err(AgonistSkip::Disabled);
        }
        if self.rec.trial < p.agonist_from_trial {
            return Err(AgonistSkip::BeforeFirstTrial {
                from: p.agonist_from_trial,
            });
        }
        if self.rec.trial > p.agonist_until_trial {
            return Err(AgonistSkip::AfterLastTrial {
                until: p.agonist_until_trial,
            });
        }
        let offset = self.hit_offset_ns.ok_or(AgonistSkip::NoHitTime)?;
        let start = self.rec.start_ns.ok_or(AgonistSkip::NoStartTime)?;
        let hit_ns = start.saturating_add(offset);
        let from_ns = hit_ns.saturating_sub(p.shuttle_window_ns);
        let (shuttle_m, shuttle_samples) = self
            .vision
            .shuttle_at_rest(from_ns, hit_ns, p.shuttle_moved_m)
            .ok_or(AgonistSkip::NoShuttle {
                from_ns,
                to_ns: hit_ns,
            })?;
        let (racket, racket_frames) = match p.racket_estimate {
            RacketEstimate::Bracket => (
                self.vision.racket_closest(
                    shuttle_m,
                    hit_ns,
                    p.racket_search_ns,
                    p.max_bracket_gap_ns,
                )?,
                0,
            ),
            RacketEstimate::ModelError => self.racket_from_model(shuttle_m, start, hit_ns)?,
        };
        let p = &self.params;
        let p_diff_m: DVec3 = position_error(shuttle_m, racket.position_m);
        let at_closest = p.jacobian_at_closest
            && racket.time_ns >= start
            && self.work.racket_jacobian_at(
                ((racket.time_ns - start) / p.period_ns) as usize,
                &self.theta_total[..self.joints],
                &mut self.j_closest,
            );
        let p = &self.params;
        let mut theta_diff_rad = [0.0; MAX_JOINTS];
        let info = theta_diff(
            if at_closest {
                &self.j_closest
            } else {
                &self.j_hit
            },
            p_diff_m,
            &p.agonist,
            &mut theta_diff_rad[..self.joints],
        )
        .map_err(AgonistSkip::Law)?;
        Ok((
            AgonistEstimate {
                hit_ns,
                closest_ns: racket.time_ns,
                racket_m: racket.position_m,
                racket_bracket_ns: racket.bracket_ns,
                racket_frames: u32::try_from(racket_frames).unwrap_or(u32::MAX),
                shuttle_m,
                shuttle_samples: u32::try_from(shuttle_samples).unwrap_or(u32::MAX),
                p_diff_m,
                theta_diff_rad,
                rank: info.rank,
                limit_scale: info.limit_scale,
            },
            racket.trace,
        ))
    }

    /// The racket at its closest approach to the shuttle from the model and the racket's
    /// model error: each observation captured during the motion is compared with the
    /// model's racket at the commanded pose of its cycle (the plan plus the agonist
    /// correction this trial played), the errors are fitted by
    /// [`fit_racket_error`] around the hit, and the model's racket track plus the fitted
    /// error is searched cycle by cycle within `racket_search_ns` of the hit. Returns it
    /// and the number of frames the fit used. Allocates nothing (start-up buffers).
    pub(super) fn racket_from_model(
        &mut self,
        shuttle_m: DVec3,
        start_ns: u64,
        hit_ns: u64,
    ) -> Result<(RacketAt, usize), AgonistSkip> {
        let period = self.params.period_ns;
        let mut theta = [0.0; MAX_JOINTS];
        if self.theta_valid {
            theta = self.theta_total;
        }
        let theta = &theta[..self.joints];
        let window_ns = (self.params.racket_error.window_s * 1e9) as u64;
        let h = &mut self.work;
        h.racket_errors.clear();
        let (mut first, mut last) = (u64::MAX, 0u64);
        let mut nearest: Option<(u64, Trace)> = None;
        for (t, seen, trace) in self.vision.rackets() {
            if t < start_ns || t.abs_diff(hit_ns) > window_ns {
                continue;
            }
            let c = ((t - start_ns) as f64 / period as f64).round() as usize;
            if h.racket_errors.len() == h.racket_errors.capacity() {
                break;
            }
            let Some(model) = h.racket_at(c, theta) else {
                continue;
            };
            h.racket_errors
                .push(((t as f64 - hit_ns as f64) / 1e9, seen - model));
            first = first.min(t);
            last = last.max(t);
            if nearest.is_none_or(|(n, _)| t.abs_diff(hit_ns) < n.abs_diff(hit_ns)) {
                nearest = Some((t, trace));
            }
        }
        let fit = fit_racket_error(h.racket_errors.iter().copied(), &self.params.racket_error)
            .map_err(AgonistSkip::Law)?;
        let (Some(fit), Some((_, trace))) = (fit, nearest) else {
            return Err(AgonistSkip::NoRacketNear { hit_ns, window_ns });
        };
        let search = self.params.racket_search_ns;
        let lo = hit_ns.saturating_sub(search).max(start_ns);
        let hi = hit_ns.saturating_add(search);
        let mut best: Option<(f64, u64, DVec3)> = None;
        let mut t = lo;
        while t <= hi {
            let c = ((t - start_ns) / period) as usize;
            let Some(model) = h.racket_at(c, theta) else {
                break;
            };
            let p = model + fit.at((t as f64 - hit_ns as f64) / 1e9);
            let d = (shuttle_m - p).length();
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, t, p));
            }
            t += period;
        }
        let (_, time_ns, position_m) =
            best.ok_or(AgonistSkip::NoRacketNear { hit_ns, window_ns })?;
        Ok((
            RacketAt {
                position_m,
                time_ns,
                bracket_ns: [first, last],
                trace,
            },
            fit.frames,
        ))
    }
}
