//! Experiment 1, the antagonist modifier: the dynamic hand motion played `iterations + 1`
//! times; per motion the antagonist peak and mean tension, the agonist mean tension and the
//! hand's tracking error against the plan, and the paper's length-and-tension figure.
//!
//! The hand is the racket's grip point (where the hand holds the racket, at the end of the
//! kinematic chain), computed with the kinematic model both from the true joint angles
//! (world state) and from the planned ones: the error is the joint tracking error seen at
//! the hand, free of the model's tendon errors, which only the plant knows.

use super::figures::{FeaturedMuscle, LengthTension, MotionCurves, TrialTensions};
use super::metrics::{self, TrialData};
use super::need;
use super::report::{Table, num};
use super::{
    AntagonistSummary, FIGURE_STEP, Options, Output, RoleTensions, Subject, Trial, antagonist_law,
    conduct,
};
use crate::record::Recording;
use anyhow::Result;
use myoflow_model::laws::AntagonistParams;
use myoflow_model::{Kinematics, Motion, Robot};
use serde::Serialize;
use std::path::Path;

/// Experiment 1's pipeline file.
pub const ANTAGONIST_PIPELINE: &str = "config/pipelines/experiment-antagonist.toml";

/// One motion of experiment 1.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MotionResult {
    pub trial: u32,
    /// The motion's measured tensions by role, N (their fields stand in the row's JSON).
    #[serde(flatten)]
    pub tensions: RoleTensions,
    /// RMS distance of the true hand (racket grip) from the planned one, m; null without
    /// world states.
    pub hand_rms_error_m: Option<f64>,
    /// The muscle whose tension is the antagonist peak, by name; null without antagonists.
    pub antagonist_peak_muscle: Option<String>,
    /// When the antagonist peak is, s after the motion's start.
    pub antagonist_peak_s: Option<f64>,
    /// What the motion needed of an antagonist at most on the robot that played it, N
    /// ([`need::antagonist_need_peak`]): the part of the peak no modifier that leaves the
    /// motion as it went can remove. Null without the plant's truth.
    #[serde(rename = "antagonist_need_peak_N")]
    pub antagonist_need_peak_n: Option<f64>,
    /// The least largest antagonist tension any spread of the same torque allows, N
    /// ([`need::NeedPeak::floor_n`]): the floor under a modifier that leaves the motion as
    /// it went, whatever law spreads the load. Null without the plant's truth.
    #[serde(rename = "antagonist_floor_peak_N")]
    pub antagonist_floor_peak_n: Option<f64>,
}

impl Trial for MotionResult {
    const NAME: &'static str = "motion";
    const KEY: &'static str = "motions";
    const ERROR_NAME: &'static str = "hand RMS error, mm";

    fn tensions(&self) -> TrialTensions {
        (self.trial, self.tensions)
    }

    fn error(&self) -> Option<f64> {
        self.hand_rms_error_m.map(|e| e * 1e3)
    }

    fn table(motions: &[Self]) -> Table {
        Table {
            header: std::iter::once("motion")
                .chain(RoleTensions::HEADER)
                .chain([
                    "hand RMS error mm",
                    "antagonist peak at",
                    "antagonist need N",
                    "antagonist floor N",
                ])
                .map(String::from)
                .collect(),
            rows: motions
                .iter()
                .map(|m| {
                    std::iter::once(m.trial.to_string())
                        .chain(m.tensions.cells())
                        .chain([
                            num(m.error(), 1),
                            match (&m.antagonist_peak_muscle, m.antagonist_peak_s) {
                                (Some(name), Some(t)) => format!("{name}, {t:.2} s"),
                                _ => "—".into(),
                            },
                            num(m.antagonist_need_peak_n, 1),
                            num(m.antagonist_floor_peak_n, 1),
                        ])
                        .collect()
                })
                .collect(),
        }
    }
}

/// Experiment 1: runs [`ANTAGONIST_PIPELINE`] and writes figures and report into `opts.out`.
pub fn antagonist(opts: &Options) -> Result<AntagonistSummary> {
    // The first motion as planned, then one per corrected repetition.
    conduct(opts, ANTAGONIST_PIPELINE, 1, |run| {
        analyse_antagonist(
            &run.recording,
            &run.robot,
            &run.motion,
            run.antagonist.as_ref(),
            run.truth.as_ref(),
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

/// Experiment 1's numbers, figure and report from a recording of its run.
pub fn analyse_antagonist(
    rec: &Recording,
    robot: &Robot,
    motion: &Motion,
    antagonist: Option<&AntagonistParams>,
    truth: Option<&Robot>,
    subject: Subject,
    out: &Path,
) -> Result<AntagonistSummary> {
    let trials = metrics::trials(rec)?;
    let law = antagonist.copied().unwrap_or_default();
    let mut kin = Kinematics::new(robot);
    let dof = robot.dof();
    let motions = trials
        .iter()
        .map(|t| -> Result<MotionResult> {
            let rms = metrics::hand_rms_error(
                t,
                dof,
                |time, q| motion.sample(time, q),
                |q| {
                    kin.update(robot, q);
                    kin.racket_grip(robot)
                },
            );
            let peak = metrics::antagonist_peak(t);
            let need = truth
                .map(|r| need::antagonist_need_peak(t, r, &law))
                .transpose()?
                .flatten();
            Ok(MotionResult {
                trial: t.trial,
                tensions: RoleTensions::of(t),
                hand_rms_error_m: rms,
                antagonist_peak_muscle: peak
                    .and_then(|(i, _)| robot.muscles.get(i))
                    .map(|mu| mu.name.clone()),
                antagonist_peak_s: peak.map(|(_, c)| t.cycle_time_s(c)),
                antagonist_need_peak_n: need.map(|n| n.least_squares_n),
                antagonist_floor_peak_n: need.map(|n| n.floor_n),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let mut output = Output::create(out)?;
    if let Some(fig) = length_tension(&trials, robot) {
        output.figure(
            &fig,
            "muscle_length_tension",
            "Transition of muscle length and tension",
        )?;
    }
    let intro = vec![
        format!(
            "The dynamic hand motion `{}` played {} times on the fake hardware ({} \
             clock, {}, seed {}); after each motion {} lengthens the next motion's references of \
             the muscles that were loaded antagonists.",
            motion.name,
            trials.len(),
            subject.clock.as_str(),
            subject.robot(),
            subject.seed,
            antagonist_law(antagonist)
        ),
        "Tensions are the motor driver's measured tensions, split by the role the \
         converter gave each muscle at each cycle (antagonist = its reference lengthens). \
         Hand error: RMS over the motion of the distance between the racket grip at the \
         true joint angles and at the planned ones (kinematic model, both). Antagonist \
         need: the largest tension an antagonist needed, by the least tensions that apply \
         the joint torque the measured ones applied through the played robot's true moment \
         arms at its true pose (the plant's truth): what no modifier that leaves the motion \
         as it went can remove."
            .into(),
    ];
    output.finish("Experiment 1: antagonist modifier", intro, motions, subject)
}

/// The first motion's most loaded antagonist and the two agonists pulling against it, over
/// the first motions (all up to three, else the first, second and last).
fn length_tension(trials: &[TrialData], robot: &Robot) -> Option<LengthTension> {
    let first = trials.first()?;
    let (ant, agonists) = metrics::featured_muscles(first, 2)?;
    let muscles: Vec<usize> = std::iter::once(ant).chain(agonists).collect();
    let base: Vec<f64> = muscles
        .iter()
        .map(|&i| {
            first
                .refs
                .iter()
                .flatten()
                .next()
                .map_or(0.0, |r| r.length_ref_m[i])
        })
        .collect();
    let shown: Vec<&TrialData> = if trials.len() <= 3 {
        trials.iter().collect()
    } else {
        vec![&trials[0], &trials[1], &trials[trials.len() - 1]]
    };
    let motions = shown
        .into_iter()
        .map(|t| {
            let mut c = MotionCurves {
                trial: t.trial,
                t_s: Vec::new(),
                ref_mm: vec![Vec::new(); muscles.len()],
                measured_mm: vec![Vec::new(); muscles.len()],
                tension_n: vec![Vec::new(); muscles.len()],
            };
            for k in (0..t.states.len()).step_by(FIGURE_STEP) {
                let (Some(s), Some(r)) = (&t.states[k], &t.refs[k]) else {
                    continue;
                };
                c.t_s.push(t.cycle_time_s(k));
                for (j, &i) in muscles.iter().enumerate() {
                    c.ref_mm[j].push((r.length_ref_m[i] - base[j]) * 1e3);
                    c.measured_mm[j].push((s.length_m[i] - base[j]) * 1e3);
                    c.tension_n[j].push(s.tension_n[i]);
                }
            }
            c
        })
        .collect();
    let name = |i: usize| {
        robot
            .muscles
            .get(i)
            .map_or_else(|| format!("muscle {i}"), |m| m.name.clone())
    };
    Some(LengthTension {
        muscles: muscles
            .iter()
            .enumerate()
            .map(|(j, &i)| FeaturedMuscle {
                name: name(i),
                role: if j == 0 { "antagonist" } else { "agonist" },
            })
            .collect(),
        motions,
    })
}
