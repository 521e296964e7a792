//! Experiment 2, the agonist and antagonist modifiers on the forehand swing, played
//! `iterations + 2` times; per swing hit or miss, miss distance, hit point on the face (the
//! fake hardware's trial outcomes in the run report) and the tensions, and the figures of
//! the trajectories and tensions around the hit.

use super::figures::{SwingPaths, SwingTension, SwingTensions, Trajectories, TrialTensions};
use super::metrics::{self, TrialData};
use super::report::{Table, num};
use super::{
    BadmintonSummary, FIGURE_STEP, Options, Output, RoleTensions, Subject, Trial, antagonist_law,
    conduct,
};
use crate::record::Recording;
use anyhow::Result;
use myoflow_model::Motion;
use myoflow_model::laws::AntagonistParams;
use serde::Serialize;
use serde_json::Value;
use std::path::Path;

/// Experiment 2's pipeline file.
pub const BADMINTON_PIPELINE: &str = "config/pipelines/experiment-badminton.toml";

/// Window of the trajectory figure around the planned hit time, s before and after.
const HIT_WINDOW_S: (f64, f64) = (0.3, 0.2);

/// One swing of experiment 2.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SwingResult {
    pub trial: u32,
    pub hit: bool,
    /// Closest approach of the cork to the face disc, m; null on a hit.
    pub miss_distance_m: Option<f64>,
    /// Hit point in the face frame [u along the long axis, v], m; null without a hit.
    pub hit_point_on_face_m: Option<[f64; 2]>,
    /// The swing's measured tensions by role, N (their fields stand in the row's JSON).
    #[serde(flatten)]
    pub tensions: RoleTensions,
}

impl Trial for SwingResult {
    const NAME: &'static str = "swing";
    const KEY: &'static str = "swings";
    const ERROR_NAME: &'static str = "miss distance, mm (0: hit)";

    fn tensions(&self) -> TrialTensions {
        (self.trial, self.tensions)
    }

    fn error(&self) -> Option<f64> {
        let d = if self.hit {
            Some(0.0)
        } else {
            self.miss_distance_m
        };
        d.map(|d| d * 1e3)
    }

    fn table(swings: &[Self]) -> Table {
        Table {
            header: ["swing", "hit", "miss distance mm", "hit point u,v mm"]
                .into_iter()
                .chain(RoleTensions::HEADER)
                .map(String::from)
                .collect(),
            rows: swings
                .iter()
                .map(|s| {
                    let hit_point = s.hit_point_on_face_m.map_or_else(
                        || "-".to_owned(),
                        |[u, v]| format!("{:.1},{:.1}", u * 1e3, v * 1e3),
                    );
                    [
                        s.trial.to_string(),
                        if s.hit { "yes" } else { "no" }.to_owned(),
                        num(s.miss_distance_m.map(|d| d * 1e3), 1),
                        hit_point,
                    ]
                    .into_iter()
                    .chain(s.tensions.cells())
                    .collect()
                })
                .collect(),
        }
    }
}

/// Experiment 2: runs [`BADMINTON_PIPELINE`] and writes figures and report into `opts.out`.
pub fn badminton(opts: &Options) -> Result<BadmintonSummary> {
    // Swing 1 as planned, swing 2 with the agonist correction, then one per corrected
    // repetition with both.
    conduct(opts, BADMINTON_PIPELINE, 2, |run| {
        analyse_badminton(
            &run.recording,
            &run.report,
            &run.motion,
            run.antagonist.as_ref(),
            Subject {
                seed: opts.seed,
                identity: opts.identity,
                ideal_robot: opts.ideal_robot,
                clock: opts.clock,
            },
            &opts.out,
        )
    })
}

/// The fake hardware's outcome of `trial` in a run report (`trials` array).
fn outcome(report: &Value, trial: u32) -> Option<&Value> {
    report["trials"]
        .as_array()?
        .iter()
        .find(|o| o["trial"].as_u64() == Some(u64::from(trial)))
}

/// Experiment 2's numbers, figures and report from a recording of its run and its report
/// (hit, miss distance and hit point come from the fake hardware's trial outcomes).
pub fn analyse_badminton(
    rec: &Recording,
    run_report: &Value,
    motion: &Motion,
    antagonist: Option<&AntagonistParams>,
    subject: Subject,
    out: &Path,
) -> Result<BadmintonSummary> {
    let trials = metrics::trials(rec)?;
    let swings: Vec<SwingResult> = trials
        .iter()
        .map(|t| {
            let o = outcome(run_report, t.trial);
            let hit_point = o.and_then(|o| {
                let uv = o["hit_point_on_face_m"].as_array()?;
                Some([uv.first()?.as_f64()?, uv.get(1)?.as_f64()?])
            });
            SwingResult {
                trial: t.trial,
                hit: o.and_then(|o| o["hit"].as_bool()).unwrap_or(false),
                miss_distance_m: o.and_then(|o| o["miss_distance_m"].as_f64()),
                hit_point_on_face_m: hit_point,
                tensions: RoleTensions::of(t),
            }
        })
        .collect();
    let mut output = Output::create(out)?;
    let label = |t: &TrialData| {
        let hit = swings.iter().any(|s| s.trial == t.trial && s.hit);
        format!("swing {} ({})", t.trial, if hit { "hit" } else { "miss" })
    };
    output.figure(
        &trajectories(&trials, motion, label),
        "swing_trajectories",
        "Racket face and shuttle trajectories",
    )?;
    let tensions = SwingTensions {
        swings: trials
            .iter()
            .map(|t| SwingTension {
                label: label(t),
                series: metrics::role_tension_series(t)
                    .into_iter()
                    .step_by(FIGURE_STEP)
                    .collect(),
            })
            .collect(),
    };
    output.figure(&tensions, "swing_tensions", "Tensions per swing")?;
    let intro = vec![
        format!(
            "The forehand swing `{}`, planned on the kinematic model alone, played {} times \
             on the fake hardware ({} clock, {}, seed {}); swing 1 as planned. After each \
             swing the modifier computes the next one's corrections: the agonist \
             correction (Eqs. 3-5) from what vision saw of the racket and the shuttle, and \
             from the measured tensions {}.",
            motion.name,
            trials.len(),
            subject.clock.as_str(),
            subject.robot(),
            subject.seed,
            antagonist_law(antagonist)
        ),
        "Hit, miss distance (closest approach of the cork to the face disc) and hit point \
         on the face ([u along the head's long axis, v], m from the face centre) are the \
         fake hardware's ground truth; tensions are the motor driver's measurements, \
         split by the converter's roles."
            .into(),
    ];
    output.finish(
        "Experiment 2: agonist and antagonist modifiers (badminton)",
        intro,
        swings,
        subject,
    )
}

/// Racket face and shuttle, truth and vision, within [`HIT_WINDOW_S`] of the planned hit
/// (every sample without a planned hit); each swing named by `label`.
fn trajectories(
    trials: &[TrialData],
    motion: &Motion,
    label: impl Fn(&TrialData) -> String,
) -> Trajectories {
    let (from, to) = match motion.hit_time_s {
        Some(h) => (h - HIT_WINDOW_S.0, h + HIT_WINDOW_S.1),
        None => (f64::NEG_INFINITY, f64::INFINITY),
    };
    Trajectories {
        swings: trials
            .iter()
            .map(|t| {
                let inside = |ns: u64| (from..=to).contains(&t.time_s(ns));
                let world: Vec<_> = t
                    .world
                    .iter()
                    .filter(|w| inside(w.header.publish_ns))
                    .step_by(FIGURE_STEP)
                    .collect();
                let seen = t.targets.iter().filter(|v| inside(v.capture_ns));
                SwingPaths {
                    label: label(t),
                    truth_racket: world.iter().map(|w| w.racket_face_m).collect(),
                    truth_shuttle: world.iter().map(|w| w.shuttle_m).collect(),
                    vision_racket: seen
                        .clone()
                        .filter(|v| v.racket.valid != 0)
                        .map(|v| v.racket.position_m)
                        .collect(),
                    vision_shuttle: seen
                        .filter(|v| v.shuttle.valid != 0)
                        .map(|v| v.shuttle.position_m)
                        .collect(),
                    racket_at_hit: motion.hit_time_s.and_then(|h| {
                        t.world
                            .iter()
                            .min_by(|a, b| {
                                let d = |w: &&myoflow_schema::WorldState| {
                                    (t.time_s(w.header.publish_ns) - h).abs()
                                };
                                d(a).total_cmp(&d(b))
                            })
                            .map(|w| w.racket_face_m)
                    }),
                }
            })
            .collect(),
    }
}
