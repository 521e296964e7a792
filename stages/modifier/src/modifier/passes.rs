//! The internal-force law's rows turned into the next motion's corrections while the
//! motion goes on: the role edges held, Eq. (1)'s edges held, the moving average, then each
//! torque-neutral pass and its own average ([`myoflow_model::laws::neutral`]).
//!
//! Why: run on the whole motion at its end, these stages took 61-107 ms on this 2-core
//! machine (robots 36 and 5; the compensation 8.9 µs per cycle and pass, 3451 cycles),
//! one stage step in which the next motion's corrections wait and no heartbeat goes out.
//! As stages behind the law's rows they cost those microseconds per state, and the end of
//! a motion computes only the last few hundred cycles: 2.8-5.5 ms.
//!
//! Each stage's row reads the stage before it within W/2 cycles (a window) or at its own
//! cycle (the compensation), so a stage runs as far as the one before it is final less
//! that look-ahead, and all of them run to the end once the motion's last row is in. A law
//! row computed again (a late state or reference, [`Frontier`](crate::frontier::Frontier))
//! puts every stage back by the look-ahead between it and the rows. The rows are the
//! whole-motion functions' own (`*_rows`), so the corrections are the ones the end of the
//! motion would give, to the bit.

use myoflow_model::laws::{
    CorrectionTrajectory, LawError, hold_edges_rows, hold_role_edges_rows, moving_average_rows,
    near_antagonist_mask, roles_from_mask,
};

use super::Modifier;

/// What one stage computes from the one before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    /// [`hold_role_edges_rows`] on the law rows (a copy without the role edges).
    RoleEdges,
    /// Eq. (1)'s [`hold_edges_rows`] (a copy without them).
    Edges,
    /// The moving average: the smoothed law.
    Average,
    /// One compensation pass's per-cycle change on the corrections so far.
    Compensate,
    /// The corrections so far plus the moving average of the pass before.
    AddAverage,
}

/// The stages' rows and how far each is computed, allocated once.
#[derive(Debug, Clone)]
pub(super) struct Passes {
    stages: Vec<Stage>,
    /// Per stage: rows `[0, done)` are computed.
    done: Vec<usize>,
    /// Per stage: how many cycles past a row the stage before must be final, cycles.
    lag: Vec<usize>,
    /// Per stage: its rows, m, cycle-major.
    rows: Vec<Vec<f64>>,
    /// The first compensation pass's largest balanced torque per cycle, N m.
    balanced_n_m: Vec<f64>,
    /// The first failed row (stage, cycle) and why; cleared when that row is computed again.
    error: Option<(usize, usize, LawError)>,
}

impl Passes {
    /// The stages for `passes` compensation passes (0: the smoothed law alone), for a motion
    /// of `cycles` cycles of `muscles`, with Eq. (1)'s window half `half` (cycles).
    pub(super) fn new(
        cycles: usize,
        muscles: usize,
        half: usize,
        role_edges: bool,
        hold_edges: bool,
        passes: usize,
    ) -> Self {
        let mut stages = vec![Stage::RoleEdges, Stage::Edges, Stage::Average];
        for _ in 0..passes {
            stages.extend([Stage::Compensate, Stage::AddAverage]);
        }
        let lag = stages
            .iter()
            .map(|s| match s {
                Stage::RoleEdges if role_edges => half,
                Stage::Edges if hold_edges => half,
                Stage::RoleEdges | Stage::Edges | Stage::Compensate => 0,
                Stage::Average | Stage::AddAverage => half,
            })
            .collect();
        Self {
            done: vec![0; stages.len()],
            lag,
            rows: vec![vec![0.0; cycles * muscles]; stages.len()],
            balanced_n_m: vec![0.0; cycles],
            error: None,
            stages,
        }
    }

    /// A new motion: nothing computed.
    pub(super) fn reset(&mut self) {
        self.done.fill(0);
        self.error = None;
    }

    /// Law rows from `c` on changed: every stage back to what they reach.
    fn redo_from(&mut self, c: usize) {
        let mut reach = c;
        for (s, done) in self.done.iter_mut().enumerate() {
            reach = reach.saturating_sub(self.lag[s]);
            *done = (*done).min(reach);
        }
        if self
            .error
            .as_ref()
            .is_some_and(|(s, c, _)| self.done[*s] <= *c)
        {
            self.error = None;
        }
    }

    /// The corrections of the last stage, once every stage has reached `cycles`.
    fn result(&self, cycles: usize) -> Option<&[f64]> {
        (self.done.iter().all(|&d| d >= cycles)).then(|| self.rows[self.rows.len() - 1].as_slice())
    }
}

/// Most rows a stage computes per muscle state while the motion plays. Why: in order, each
/// state makes one row of every stage final, but a law row computed again (a reference
/// that came late) puts the stages back by their look-ahead, about 180 cycles with two
/// passes; at 2 x 9 us per compensated row, catching up at once would take one state
/// about 3 ms. At this budget a stage catches up 15 rows per state (a few tenths of a
/// millisecond at most), and the end of the motion computes whatever is left.
pub(super) const ROWS_PER_STATE: usize = 16;

impl Modifier {
    /// Runs the internal-force law's stages as far as the law rows computed so far allow
    /// (all of them to the end once the rows are), each by at most `budget` rows (None: no
    /// limit, the end of the motion). Nothing for the role-gated law, whose pose hold runs
    /// at the end of the motion.
    pub(super) fn advance_passes(&mut self, budget: Option<usize>) {
        if self.params.antagonist.law.internal_force().is_none() {
            return;
        }
        if let Some(c) = self.frontier.take_redone() {
            self.work.passes.redo_from(c);
        }
        let cycles = self.cycles;
        let mut before = self.frontier.done();
        for s in 0..self.work.passes.stages.len() {
            let p = &self.work.passes;
            let to = if before >= cycles {
                cycles
            } else {
                before.saturating_sub(p.lag[s])
            };
            let from = p.done[s];
            let to = budget.map_or(to, |b| to.min(from + b));
            if to > from {
                if let Err(e) = self.stage_rows(s, from..to) {
                    let p = &mut self.work.passes;
                    if p.error.is_none() {
                        p.error = Some((s, from, e));
                    }
                }
                self.work.passes.done[s] = to;
            }
            before = self.work.passes.done[s];
        }
    }

    /// Rows `rows` of stage `s`.
    fn stage_rows(&mut self, s: usize, rows: std::ops::Range<usize>) -> Result<(), LawError> {
        let (m, cycles) = (self.muscles, self.cycles);
        let half = self.params.antagonist.window_cycles / 2;
        let window = self.params.antagonist.window_cycles;
        let role_edges = self
            .params
            .antagonist
            .law
            .internal_force()
            .is_some_and(|l| l.role_edges);
        let h = &mut self.work;
        // Out of the workspace while the stage runs (no allocation): the compensation
        // borrows the rest of it.
        let mut stage_rows = std::mem::take(&mut h.passes.rows);
        let (before, this) = stage_rows.split_at_mut(s);
        let out = &mut this[0];
        let src: &[f64] = match before.last() {
            Some(b) => b,
            None => &h.rows_m,
        };
        let span = rows.start * m..rows.end * m;
        let result = match h.passes.stages[s] {
            Stage::RoleEdges if role_edges => {
                hold_role_edges_rows(src, &h.masks[..cycles], m, half, rows, out)
            }
            Stage::Edges if self.params.antagonist.hold_edges => {
                hold_edges_rows(src, m, half, rows, out)
            }
            Stage::RoleEdges | Stage::Edges => {
                out[span.clone()].copy_from_slice(&src[span]);
                Ok(())
            }
            Stage::Average => moving_average_rows(src, m, window, rows, out),
            Stage::AddAverage => {
                let so_far = &before[s - 2];
                for c in rows {
                    moving_average_rows(src, m, window, c..c + 1, &mut h.smooth_m)?;
                    let smoothed = &h.smooth_m[c * m..(c + 1) * m];
                    let row = &mut out[c * m..(c + 1) * m];
                    for ((o, &t), &d) in row.iter_mut().zip(&so_far[c * m..]).zip(smoothed) {
                        *o = t + d;
                    }
                }
                Ok(())
            }
            Stage::Compensate => {
                // Never the first stage: it reads the corrections so far.
                let src = &before[s - 1];
                // The log reports the first pass's balanced torque.
                let first_pass = !h.passes.stages[..s].contains(&Stage::Compensate);
                for c in rows {
                    let row = &mut out[c * m..(c + 1) * m];
                    let source = h.source[c];
                    if !h.spring_at(self.rec.trial, source, &self.rec.length_m) {
                        row.fill(0.0);
                        if first_pass {
                            h.passes.balanced_n_m[c] = 0.0;
                        }
                        continue;
                    }
                    // A muscle that is an antagonist within W/2 cycles counts as one here:
                    // the compensation is smoothed over W cycles too, and what it gave back
                    // to an agonist must not reach the antagonist cycles beside it.
                    let near = near_antagonist_mask(&h.masks[..cycles], c, half);
                    roles_from_mask(near, &mut self.roles);
                    let balanced = h.neutral.compensate(
                        &h.g_plan[c],
                        &h.stiffness_n_per_m,
                        &h.spring_n,
                        &h.t_offset_n,
                        &self.roles,
                        &src[c * m..(c + 1) * m],
                        &self.params.antagonist,
                        row,
                    );
                    let balanced = match balanced {
                        Ok(b) => b,
                        Err(e) => {
                            row.fill(0.0);
                            return Err(e);
                        }
                    };
                    if first_pass {
                        h.passes.balanced_n_m[c] = balanced;
                    }
                }
                Ok(())
            }
        };
        h.passes.rows = stage_rows;
        result
    }

    /// The internal-force law's corrections for the next motion once every stage has run to
    /// the end, and the first compensation pass's largest balanced torque (N m).
    pub(super) fn passes_result(&self) -> Result<(CorrectionTrajectory, f64), LawError> {
        let p = &self.work.passes;
        if let Some((_, _, e)) = &p.error {
            return Err(e.clone());
        }
        let rows = p.result(self.cycles).ok_or(LawError::LengthMismatch {
            item: "modifier::passes",
            arg: "stages run",
            got: p.done.iter().copied().min().unwrap_or(0),
            expected: self.cycles,
        })?;
        let mut trajectory = CorrectionTrajectory::zeros(self.cycles, self.muscles);
        trajectory.as_mut_slice().copy_from_slice(rows);
        let largest = p.balanced_n_m[..self.cycles]
            .iter()
            .copied()
            .fold(0.0, f64::max);
        Ok((trajectory, largest))
    }
}
