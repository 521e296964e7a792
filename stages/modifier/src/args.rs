//! The stage binary's command line, in the library so that the supervisor's in-process
//! mode parses a pipeline file's arguments exactly as the process would.

use clap::Parser;
use myoflow_model::laws::AntagonistLaw;
use myoflow_runtime::{Schedule, StageArgs};
use std::path::PathBuf;
use std::time::Duration;

/// How many muscle states the modifier's queue holds: every cycle of a trial must reach Eq. 1,
/// and at 1 kHz the queue must outlast the longest time the modifier is not reading it. That
/// is its own end-of-trial work (Eq. 1, the pose hold and the agonist estimate: up to 240 ms
/// measured on the loaded 2-core VM) or the vision stages holding its CPU; 1024 states are
/// one second, four times the worst measured. (The 64 of before lost ~12 % of a trial's
/// states in real time.) A loss would still be counted, per service, in the stage summary.
pub const STATE_QUEUE: myoflow_runtime::Keep = myoflow_runtime::Keep::All(1024);

/// The converter's references the modifier keeps unread, for each muscle's slack at the end
/// of a motion: the service's deepest queue, a quarter second at 1 kHz. The modifier reads
/// them with the states, which it never leaves for long during a motion; a reference lost
/// leaves its cycle's slack muscles as measured (and is counted in the stage summary).
pub const REF_QUEUE: myoflow_runtime::Keep = myoflow_runtime::Keep::All(256);

/// The stage's schedule unless its arguments set one: every 10 ms besides waking on
/// its inputs, so that a trial that ended without its last state is still noticed.
pub const DEFAULT_SCHEDULE: Schedule = Schedule::Periodic {
    period: Duration::from_millis(10),
};

#[derive(Parser)]
#[command(about = "Antagonist and agonist modifier")]
pub struct Args {
    #[command(flatten)]
    pub stage: StageArgs,
    #[arg(long)]
    pub robot: PathBuf,
    #[arg(long)]
    pub motion: PathBuf,
    /// Joints the agonist modifier corrects (Eq. 4's set S), by name, comma-separated
    /// (default: the elbow, as in the paper). `NAME:COST` gives a helper joint a cost,
    /// m/rad (>= 0): it moves only where it cuts the miss by more than COST per rad, so it
    /// reaches what the others cannot without taking over what they reach.
    #[arg(long, value_delimiter = ',')]
    pub agonist_joints: Vec<String>,
    /// Gain on theta_diff (default 1: the paper's full correction).
    #[arg(long)]
    pub agonist_gain: Option<f64>,
    /// Eq. (1)'s C, m/N (default 6e-5).
    #[arg(long)]
    pub antagonist_gain: Option<f64>,
    /// Moving-average window over Eq. (1)'s corrections, cycles (odd; default 51).
    #[arg(long)]
    pub antagonist_window: Option<usize>,
    /// Lengthen the loaded agonists with the antagonists so that the loosening does not
    /// turn the joints (default true; false = the paper's Eq. (1) alone).
    #[arg(long)]
    pub antagonist_pose_hold: Option<bool>,
    /// Hold each antagonist phase's corrections W/2 cycles past its ends before the moving
    /// average (default true; false = the moving average over the raw Eq. (1) record).
    #[arg(long)]
    pub antagonist_hold_edges: Option<bool>,
    /// Raise Eq. (1)'s threshold per muscle and cycle to the tension the planned motion
    /// needs (inverse dynamics on the model, least tensions above offset), so only the
    /// tension above it is loosened (default true; false = the paper's fixed T_threshold).
    #[arg(long)]
    pub antagonist_need_threshold: Option<bool>,
    /// Eq. (1) on every muscle against the least tensions with the measured joint torque:
    /// only internal force is taken off, whatever the role, slack twins are shortened by
    /// their slack, and no pose hold is needed (default true; false = the role-gated Eq. (1)
    /// with the pose hold and the need threshold).
    #[arg(long)]
    pub antagonist_internal_force: Option<bool>,
    /// With the internal-force law: how many times an antagonist's tension weighs an
    /// agonist's where a load can go to either (>= 1; default 10).
    #[arg(long)]
    pub antagonist_internal_weight: Option<f64>,
    /// With the internal-force law: shorten a slack muscle by its slack so that it shares a
    /// load, twin wires above all (default true; false holds it at its measured tension).
    #[arg(long)]
    pub antagonist_slack_shortening: Option<bool>,
    /// With the internal-force law: keep an agonist phase's shortening out of the
    /// antagonist cycles beside it, where the smoothing would spread it (default true).
    #[arg(long)]
    pub antagonist_role_edges: Option<bool>,
    /// With the internal-force law: balance the joint torque the smoothed corrections still
    /// apply in the model by loosening engaged muscles (default true).
    #[arg(long)]
    pub antagonist_torque_neutral: Option<bool>,
    /// With the torque-neutral compensation: how many times it runs, each on the torque
    /// the last one's smoothing left (>= 1; default 2).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub antagonist_torque_neutral_passes: Option<u32>,
    /// With the internal-force law: how far the arm may be off its plan in each joint, rad;
    /// the least tensions keep small the torque their change would apply with the arm that
    /// far off (>= 0; default 0.1; 0: at the planned pose alone).
    #[arg(long)]
    pub antagonist_pose_spread_rad: Option<f64>,
    /// Where Eq. (3)'s racket comes from: `model-error` (default: the model's racket plus
    /// its error fitted to every frame that saw the marker) or `bracket` (the two frames
    /// around the hit, interpolated; none when the marker was not seen there).
    #[arg(long, value_parser = parse_racket)]
    pub agonist_racket: Option<crate::params::RacketEstimate>,
    /// Eq. (4)'s Jacobian at the pose of the racket's closest approach (default true) or at
    /// the planned hit pose (false: the paper's).
    #[arg(long)]
    pub agonist_jacobian_at_closest: Option<bool>,
    /// The racket's closest approach to the shuttle is searched within this much of the
    /// planned hit time, s (> 0; default 0.15).
    #[arg(long)]
    pub agonist_search_s: Option<f64>,
    /// First trial whose vision the agonist modifier learns from (default 1).
    #[arg(long, default_value_t = 1)]
    pub agonist_from_trial: u32,
    /// Last trial whose vision the agonist modifier learns from (default: every trial;
    /// the paper's experiment 2 learns from swing 1 only: 1).
    #[arg(long)]
    pub agonist_until_trial: Option<u32>,
    /// First trial whose tensions the antagonist modifier learns from (default 1; the
    /// paper's experiment 2 starts it with swing 2).
    #[arg(long, default_value_t = 1)]
    pub antagonist_from_trial: u32,
}

fn parse_racket(s: &str) -> Result<crate::params::RacketEstimate, String> {
    use crate::params::RacketEstimate;
    match s {
        "model-error" => Ok(RacketEstimate::ModelError),
        "bracket" => Ok(RacketEstimate::Bracket),
        _ => Err(format!("'{s}': expected model-error or bracket")),
    }
}

/// One entry of `--agonist-joints`, `NAME` or `NAME:COST`: the joint's index in `robot`
/// and its cost, m/rad (0 without one).
fn agonist_joint(robot: &myoflow_model::Robot, entry: &str) -> Result<(usize, f64), ArgsError> {
    let (name, cost) = match entry.split_once(':') {
        Some((name, cost)) => {
            let c: f64 = cost.trim().parse().map_err(|_| {
                ArgsError(format!(
                    "--agonist-joints: '{entry}': the cost '{cost}' is not a number (m/rad)"
                ))
            })?;
            if !(c.is_finite() && c >= 0.0) {
                return Err(ArgsError(format!(
                    "--agonist-joints: '{entry}': the cost must be finite and >= 0 m/rad"
                )));
            }
            (name.trim(), c)
        }
        None => (entry.trim(), 0.0),
    };
    let index = robot
        .joints
        .iter()
        .position(|j| j.name == name)
        .ok_or_else(|| {
            ArgsError(format!(
                "--agonist-joints: robot '{}' has no joint '{name}'",
                robot.name
            ))
        })?;
    Ok((index, cost))
}

/// The arguments name something the robot does not have.
#[derive(Debug, thiserror::Error)]
#[error("modifier arguments: {0}")]
pub struct ArgsError(pub String);

impl Args {
    /// The modifier's parameters these arguments give, for `robot`.
    pub fn params(&self, robot: &myoflow_model::Robot) -> Result<crate::ModifierParams, ArgsError> {
        let mut p = crate::ModifierParams::default();
        if !self.agonist_joints.is_empty() {
            let (joints, costs): (Vec<usize>, Vec<f64>) = self
                .agonist_joints
                .iter()
                .map(|entry| agonist_joint(robot, entry))
                .collect::<Result<Vec<_>, _>>()?
                .into_iter()
                .unzip();
            p.agonist.joints = joints;
            p.agonist.damping_m_per_rad = if costs.iter().any(|&c| c != 0.0) {
                costs
            } else {
                Vec::new()
            };
        }
        if let Some(g) = self.agonist_gain {
            p.agonist.gain = g;
        }
        if let Some(c) = self.antagonist_gain {
            p.antagonist.gain_m_per_n = c;
        }
        if let Some(w) = self.antagonist_window {
            p.antagonist.window_cycles = w;
        }
        if let Some(h) = self.antagonist_hold_edges {
            p.antagonist.hold_edges = h;
        }
        p.antagonist.law = self.antagonist_law(p.antagonist.law)?;
        if let Some(r) = self.agonist_racket {
            p.racket_estimate = r;
        }
        if let Some(j) = self.agonist_jacobian_at_closest {
            p.jacobian_at_closest = j;
        }
        if let Some(s) = self.agonist_search_s {
            if !(s.is_finite() && s > 0.0) {
                return Err(ArgsError(format!(
                    "--agonist-search-s: must be > 0 s, got {s}"
                )));
            }
            p.racket_search_ns = (s * 1e9).round() as u64;
        }
        p.agonist_from_trial = self.agonist_from_trial;
        if let Some(t) = self.agonist_until_trial {
            p.agonist_until_trial = t;
        }
        p.antagonist_from_trial = self.antagonist_from_trial;
        Ok(p)
    }

    /// The antagonist law these arguments choose (`default` where they do not say), with
    /// its own flags applied.
    fn antagonist_law(&self, default: AntagonistLaw) -> Result<AntagonistLaw, ArgsError> {
        const INTERNAL: &str = "the internal-force law (the default)";
        const GATED: &str = "the role-gated law (--antagonist-internal-force false)";
        let internal = self
            .antagonist_internal_force
            .unwrap_or(default.internal_force().is_some());
        Ok(if internal {
            refuse_flags_of(
                GATED,
                INTERNAL,
                [
                    (
                        "--antagonist-pose-hold",
                        self.antagonist_pose_hold.is_some(),
                    ),
                    (
                        "--antagonist-need-threshold",
                        self.antagonist_need_threshold.is_some(),
                    ),
                ],
            )?;
            let mut l = default.internal_force().copied().unwrap_or_default();
            if let Some(w) = self.antagonist_internal_weight {
                l.antagonist_weight = w;
            }
            if let Some(s) = self.antagonist_slack_shortening {
                l.slack_shortening = s;
            }
            if let Some(e) = self.antagonist_role_edges {
                l.role_edges = e;
            }
            if let Some(t) = self.antagonist_torque_neutral {
                l.torque_neutral = t;
            }
            if let Some(n) = self.antagonist_torque_neutral_passes {
                l.torque_neutral_passes = n;
            }
            if let Some(sigma) = self.antagonist_pose_spread_rad {
                l.pose_spread_rad = sigma;
            }
            AntagonistLaw::InternalForce(l)
        } else {
            refuse_flags_of(
                INTERNAL,
                GATED,
                [
                    (
                        "--antagonist-internal-weight",
                        self.antagonist_internal_weight.is_some(),
                    ),
                    (
                        "--antagonist-slack-shortening",
                        self.antagonist_slack_shortening.is_some(),
                    ),
                    (
                        "--antagonist-role-edges",
                        self.antagonist_role_edges.is_some(),
                    ),
                    (
                        "--antagonist-torque-neutral",
                        self.antagonist_torque_neutral.is_some(),
                    ),
                    (
                        "--antagonist-torque-neutral-passes",
                        self.antagonist_torque_neutral_passes.is_some(),
                    ),
                    (
                        "--antagonist-pose-spread-rad",
                        self.antagonist_pose_spread_rad.is_some(),
                    ),
                ],
            )?;
            let mut l = default.role_gated().copied().unwrap_or_default();
            if let Some(h) = self.antagonist_pose_hold {
                l.pose_hold = h;
            }
            if let Some(h) = self.antagonist_need_threshold {
                l.need_threshold = h;
            }
            AntagonistLaw::RoleGated(l)
        })
    }
}

/// A flag of the antagonist law that does not run would do nothing: a run meant to measure
/// a switch would measure nothing and say it did. Refused instead, naming the flag, the law
/// it acts on (`law`) and the one these arguments run (`runs`).
fn refuse_flags_of<const N: usize>(
    law: &str,
    runs: &str,
    flags: [(&str, bool); N],
) -> Result<(), ArgsError> {
    match flags.iter().find(|(_, given)| *given) {
        Some((flag, _)) => Err(ArgsError(format!(
            "{flag} acts on {law} only, and these arguments run {runs}: it would change nothing"
        ))),
        None => Ok(()),
    }
}
