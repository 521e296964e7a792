//! The internal force in measured tensions: what is above the least tensions that give the
//! same joint torque.
//!
//! Why: the paper's roles come from the reference-length velocity, and Eq. (1) loosens the
//! stretched muscles only. Internal force is not tied to a role: two muscles that both
//! shorten can pull against each other about a joint the motion does not turn (a shoulder
//! flexor and an adductor both shortening during a reach), and a muscle that carries the
//! arm while the motion lengthens it is an "antagonist" whose load is needed. On the fake
//! robots whose experiment 1 fell short, the peak of the corrected motion was a muscle
//! loaded 100 N above its need during an *agonist* phase just before it became an
//! antagonist: Eq. (1) never saw that phase, and the load carried over.
//!
//! What: the joint torque the muscles applied at a cycle, `-G^T T` (model moment arms at
//! the planned pose, measured tensions), is what moved the arm the way it moved. Any other
//! set of tensions with the same torque moves it the same way; the least of them
//! (`T* = T_offset + x`, `x >= 0`, weighted least squares, [`super::need`]'s solve, an
//! antagonist's tension weighing [`InternalForceLaw::antagonist_weight`] times an agonist's so that a
//! load either could carry goes to the muscles that make the motion) holds no internal
//! force. `T - T*` is the internal force, per muscle and cycle, and it has no
//! torque: changing every muscle's reference by `(T - T*) / k` (Eq. 1's C for 1/k) removes
//! it without turning a joint, so no pose hold is needed.
//!
//! T* may load a muscle more than it measured, and then its reference is shortened. That is
//! what the fake robots' twin wires need (Kengoro's strongest muscles have two motors on one
//! route): with different path errors one twin carries the whole load while the other hangs
//! slack, several millimetres below its reference, at offset tension. Loosening the loaded
//! twin alone only lets the arm give way until the slack one takes up (half of the load
//! goes, per motion); T* shares it between the two, and the slack twin is shortened by its
//! slack, which Eq. (2)'s spring with its sign kept, `T_offset + k (L - L_ref)`, measures.
//!
//! Slack is read from that spring, not from the tension alone. Eq. (2)'s spring is
//! one-sided: while the wire is shorter than its reference the target is the offset, and
//! what the muscle carries above it is the motor's drag as a stretching motion pays the
//! wire out (about 20 N on the fake robots' fast antagonists). Such a twin reads well above
//! T_threshold yet its spring does nothing: shortened by `(T - T*) / k` alone its reference
//! stays short of the wire and its tension stays the drag, so the loaded twin keeps the
//! load and one correction takes off only part of it (robot 36: biceps at 128 N beside its
//! twin on drag at 20 N, 7 mm short; the biceps carried 76, 67 and 58 N after one, two and
//! three corrections, and 48 N after one with the travel taken up). It is shortened by its
//! disengaged travel first; and a longer reference cannot lower a drag, so where T* would
//! unload such a wire it is left.
//!
//! The plan's pose is not the arm's. `T - T*` has no torque through the model at the planned
//! pose, but the model error puts the arm 0.2-0.4 rad off it (robot 5's first reach: shoulder
//! abduction 0.23-0.33 rad, rotation up to 0.21, wrist deviation 0.30-0.40), where the
//! loosened muscles' moment arms differ: on robot 5 the change leaves 0.57 N m about
//! shoulder rotation that only infraspinatus holds, and the corrected motion's peak is
//! infraspinatus's. With `pose_spread_rad = sigma > 0` ([`InternalForceLaw`]) the solve
//! also pulls T* towards the measured tensions by `sigma^2 (T - T*)^T S (T - T*)`, S from
//! [`crate::kinematics::moment_arm_spread`]: the expected squared torque that the change
//! would apply with independent joint errors of sigma rad, weighed as the torque at the
//! plan is. Off by default: it helps where the peak is such a released torque and costs
//! where the muscle it keeps is the peak (the README has the sweep's figures).
//!
//! What it cannot remove: torque that the arm's actual motion needs. The model error moves
//! the arm off its plan (up to 130 mm at the hand on the fake robots), and the torque of
//! that trajectory stays until the pose is corrected, which needs vision.

use nalgebra::DMatrix;

use super::antagonist::AntagonistParams;
#[cfg(doc)]
use super::antagonist::InternalForceLaw;
use super::error::{LawError, check_len};
use super::need::{Anchor, NeededTensions};
use super::roles::Role;

/// Workspace of the internal-force law for one robot, allocated once.
#[derive(Debug, Clone)]
pub struct InternalForce {
    muscles: usize,
    joints: usize,
    need: NeededTensions,
    /// Moment arms with the rows of held muscles zeroed, m/rad.
    g_free: DMatrix<f64>,
    /// The torque the free muscles must apply, N m.
    tau_free: Vec<f64>,
    /// Lower bounds: the offset, or the measured tension of a held muscle, N.
    floor: Vec<f64>,
    /// The least equivalent tensions of the last cycle, N.
    least: Vec<f64>,
    /// Each muscle's weight in the solve, m.
    weights: Vec<f64>,
    /// The pose-spread pull on the free muscles, m^2, muscles x muscles row-major.
    pull_m2: Vec<f64>,
    /// The measured tensions above offset, N: where the pull holds the solve.
    measured_above_n: Vec<f64>,
}

impl InternalForce {
    /// A workspace for `muscles` muscles on `joints` joints.
    pub fn new(muscles: usize, joints: usize) -> Self {
        Self {
            muscles,
            joints,
            need: NeededTensions::new(muscles, joints),
            g_free: DMatrix::zeros(muscles, joints),
            tau_free: vec![0.0; joints],
            floor: vec![0.0; muscles],
            least: vec![0.0; muscles],
            weights: vec![0.0; muscles],
            pull_m2: vec![0.0; muscles * muscles],
            measured_above_n: vec![0.0; muscles],
        }
    }

    /// The least equivalent tensions of the last [`Self::least_tensions`] or
    /// [`Self::corrections`], N.
    pub fn least(&self) -> &[f64] {
        &self.least
    }

    /// T*, N: the least tensions (each at least its offset) that apply the joint torque the
    /// measured ones applied through `g`; a held muscle keeps its measured tension. The
    /// arguments are those of [`Self::corrections`]. Does not allocate.
    #[allow(clippy::too_many_arguments)]
    pub fn least_tensions(
        &mut self,
        g: &DMatrix<f64>,
        spread_m2: Option<&[f64]>,
        tensions_n: &[f64],
        spring_n: Option<&[f64]>,
        roles: &[Role],
        t_offset_n: &[f64],
        params: &AntagonistParams,
    ) -> Result<&[f64], LawError> {
        const ITEM: &str = "internal::InternalForce::least_tensions";
        let (m, n) = (self.muscles, self.joints);
        check_len(ITEM, "g rows", g.nrows(), m)?;
        check_len(ITEM, "g columns", g.ncols(), n)?;
        check_len(ITEM, "tensions_n", tensions_n.len(), m)?;
        if let Some(s) = spread_m2 {
            check_len(ITEM, "spread_m2", s.len(), m * m)?;
        }
        if let Some(s) = spring_n {
            check_len(ITEM, "spring_n", s.len(), m)?;
        }
        check_len(ITEM, "roles", roles.len(), m)?;
        check_len(ITEM, "t_offset_n", t_offset_n.len(), m)?;
        let law = params.internal_force_law(ITEM)?;
        // Without slack shortening a slack muscle's slack is not used: it is held.
        let spring_n = spring_n.filter(|_| law.slack_shortening);
        for (w, &r) in self.weights.iter_mut().zip(roles) {
            *w = params.need_weight_m
                * match r {
                    Role::Antagonist => law.antagonist_weight,
                    Role::Agonist => 1.0,
                };
        }
        let held = |i: usize| held(tensions_n[i], spring(spring_n, i), params.threshold_n);
        self.g_free.copy_from(g);
        for j in 0..n {
            // The muscles' torque is -G^T T; the held muscles keep their share of it.
            self.tau_free[j] = -(0..m)
                .filter(|&i| !held(i))
                .map(|i| g[(i, j)] * tensions_n[i])
                .sum::<f64>();
        }

        for i in 0..m {
            if held(i) {
                // Out of the solve: a zero row, and a finite floor (an unread tension would
                // make every torque NaN through 0 * NaN).
                self.g_free.row_mut(i).fill(0.0);
                self.floor[i] = if tensions_n[i].is_finite() {
                    tensions_n[i]
                } else {
                    0.0
                };
            } else {
                self.floor[i] = t_offset_n[i];
            }
        }
        let sigma2 = law.pose_spread_rad * law.pose_spread_rad;
        match spread_m2.filter(|_| sigma2 > 0.0) {
            Some(spread) => {
                // sigma^2 S on the free muscles: a held one's tension is not the solve's.
                for a in 0..m {
                    let free_a = !held(a);
                    self.measured_above_n[a] = if free_a {
                        tensions_n[a] - t_offset_n[a]
                    } else {
                        0.0
                    };
                    for b in 0..m {
                        self.pull_m2[a * m + b] = if free_a && !held(b) {
                            sigma2 * spread[a * m + b]
                        } else {
                            0.0
                        };
                    }
                }
                self.need.solve_anchored(
                    &self.g_free,
                    &self.tau_free,
                    &self.floor,
                    &self.weights,
                    Anchor {
                        pull_m2: &self.pull_m2,
                        above_offset_n: &self.measured_above_n,
                    },
                    &mut self.least,
                )?;
            }
            None => self.need.solve_weighted(
                &self.g_free,
                &self.tau_free,
                &self.floor,
                &self.weights,
                &mut self.least,
            )?,
        }
        for i in (0..m).filter(|&i| held(i)) {
            self.least[i] = tensions_n[i];
        }
        Ok(&self.least)
    }

    /// One cycle's length corrections, m, into `out`: `C (T - max(T*, T_threshold))` per
    /// muscle, T* the [least tensions](Self::least_tensions).
    ///
    /// - `g`: model moment arms at the cycle's pose, muscles x joints, m/rad;
    /// - `spread_m2`: how they change with the pose there, muscles x muscles row-major,
    ///   m^2/rad^2 ([`crate::kinematics::moment_arm_spread`]), or `None`; read only with
    ///   [`InternalForceLaw::pose_spread_rad`] above 0, which then pulls T* towards the
    ///   measured tensions by `sigma^2 (T - T*)^T S (T - T*)` (see the module doc);
    /// - `tensions_n`: measured tensions, N (non-finite: the muscle is held as measured and
    ///   gets no correction);
    /// - `spring_n`: Eq. (2)'s spring with its sign kept, `T_offset + k (L - L_ref)`, N, or
    ///   `None` where the reference is not known. A muscle at or below T_threshold is slack
    ///   or nearly so and its tension does not say by how much; with its spring it may take
    ///   load in T* and is shortened by its slack plus what T* gives it (a negative
    ///   correction), without it is held at its measured tension;
    /// - `roles`: the cycle's roles. An antagonist's tension weighs
    ///   [`InternalForceLaw::antagonist_weight`] times an agonist's in T*, so a load that both could
    ///   share goes to the agonists, the muscles that make the motion;
    /// - `t_offset_n`: offsets, N.
    ///
    /// A muscle above T_threshold that T* loads more than it measured gets a negative
    /// correction too: the torque it takes over is what lets the others be loosened
    /// without turning the joint. One above T_threshold whose spring is disengaged (below
    /// its offset: the tension is drag) is shortened by that travel as well, or left where
    /// T* would unload it (see the module doc). Does not allocate.
    #[allow(clippy::too_many_arguments)]
    pub fn corrections(
        &mut self,
        g: &DMatrix<f64>,
        spread_m2: Option<&[f64]>,
        tensions_n: &[f64],
        spring_n: Option<&[f64]>,
        roles: &[Role],
        t_offset_n: &[f64],
        params: &AntagonistParams,
        out: &mut [f64],
    ) -> Result<(), LawError> {
        check_len(
            "internal::InternalForce::corrections",
            "out",
            out.len(),
            self.muscles,
        )?;
        let least = self.least_tensions(
            g, spread_m2, tensions_n, spring_n, roles, t_offset_n, params,
        )?;
        // The solve refused any other law's parameters.
        let spring_n = spring_n.filter(|_| {
            params
                .law
                .internal_force()
                .is_some_and(|l| l.slack_shortening)
        });
        let (threshold, c) = (params.threshold_n, params.gain_m_per_n);
        for (i, (o, &least)) in out.iter_mut().zip(least).enumerate() {
            let (tension, spring) = (tensions_n[i], spring(spring_n, i));
            let target = least.max(threshold);
            // How far Eq. (2)'s one-sided spring is below engaging, N (<= 0): the wire is
            // shorter than its reference, the target is the offset, and what the muscle
            // carries above it is the motor's drag as the motion pays the wire out.
            let disengaged = spring.map_or(0.0, |s| (s - t_offset_n[i]).min(0.0));
            *o = if held(tension, spring, threshold) {
                0.0
            } else if tension > threshold && disengaged < 0.0 {
                // Tension from drag alone: a longer reference cannot lower it, and a
                // shorter one adds tension only once it has taken up the disengaged travel.
                if target > tension {
                    c * (tension - target + disengaged)
                } else {
                    0.0
                }
            } else if tension > threshold {
                c * (tension - target)
            } else if least > threshold {
                // Slack: its own spring (below offset by the slack) to what T* gives it.
                spring.map_or(0.0, |s| c * (s.min(tension) - target))
            } else {
                0.0
            };
        }
        Ok(())
    }
}

/// Muscle `i`'s spring, N, where it is known and finite.
fn spring(spring_n: Option<&[f64]>, i: usize) -> Option<f64> {
    spring_n.map(|s| s[i]).filter(|v| v.is_finite())
}

/// A muscle out of the solve, held at its measured tension: unread, or slack (at or below
/// T_threshold) without a spring to say by how much.
fn held(tension_n: f64, spring_n: Option<f64>, threshold_n: f64) -> bool {
    !tension_n.is_finite() || (tension_n <= threshold_n && spring_n.is_none())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::{AntagonistLaw, InternalForceLaw};

    const C: f64 = 6e-5;
    const AG2: [Role; 2] = [Role::Agonist; 2];

    fn params() -> AntagonistParams {
        AntagonistParams::default()
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn a_co_contracted_pair_keeps_only_its_net_torque() {
        // One joint, flexor +r and extensor -r at 100 N and 60 N: the net torque
        // -0.02 * 100 + 0.02 * 60 = -0.8 N m is carried by the flexor alone, 5 + 40 N.
        let g = DMatrix::from_row_slice(2, 1, &[0.02, -0.02]);
        let mut law = InternalForce::new(2, 1);
        let mut out = [0.0; 2];
        law.corrections(
            &g,
            None,
            &[100.0, 60.0],
            None,
            &AG2,
            &[5.0, 5.0],
            &params(),
            &mut out,
        )
        .unwrap();
        let least = law.least();
        // The tension weight w = 1 mm costs w^2 / r^2 = 0.25 % of the torque: 0.1 N here.
        assert!(
            close(least[0], 45.0, 0.2) && close(least[1], 5.0, 1e-9),
            "{least:?}"
        );
        let torque = |t: &[f64]| -0.02 * t[0] + 0.02 * t[1];
        assert!(close(torque(least), -0.8, 0.01), "the excess is internal");
        // Both loosened, each down to max(T*, T_threshold).
        assert!(close(out[0], C * 55.0, C * 0.2), "{out:?}");
        assert!(close(out[1], C * (60.0 - 9.80665), 1e-12), "{out:?}");
    }

    #[test]
    fn a_change_that_would_turn_the_arm_off_its_plan_is_kept_small() {
        // One joint: a flexor (+20 mm) at 100 N against two extensors at 40 N, one on a
        // fixed -20 mm arm, the other on one that grows 20 mm per radian off the plan.
        let g = DMatrix::from_row_slice(3, 1, &[0.02, -0.02, -0.02]);
        let mut spread = [0.0; 9];
        spread[8] = 0.02 * 0.02;
        let (t, off) = ([100.0, 40.0, 40.0], [5.0; 3]);
        let mut guard = params();
        if let AntagonistLaw::InternalForce(l) = &mut guard.law {
            l.pose_spread_rad = 0.1;
        }
        let least = |spread: Option<&[f64]>| {
            let mut law = InternalForce::new(3, 1);
            let roles = [Role::Agonist; 3];
            law.least_tensions(&g, spread, &t, None, &roles, &off, &guard)
                .unwrap()
                .to_vec()
        };
        let (plain, guarded) = (least(None), least(Some(&spread)));
        // The same torque at the plan either way.
        let torque = |g: &[f64; 3], t: &[f64]| -> f64 { (0..3).map(|i| -g[i] * t[i]).sum() };
        let measured = torque(&[0.02, -0.02, -0.02], &t);
        for l in [&plain, &guarded] {
            assert!(
                close(torque(&[0.02, -0.02, -0.02], l), measured, 0.01),
                "{l:?}"
            );
        }
        // Unguarded, both extensors go to offset; guarded, the one whose arm changes keeps
        // more of its tension and the fixed one gives more.
        assert!(close(plain[1], plain[2], 1e-9), "{plain:?}");
        assert!(
            guarded[2] > plain[2] + 1.0 && guarded[1] <= plain[1],
            "{guarded:?}"
        );
        // With the arm 0.1 rad off its plan, the change from the measured tensions turns
        // the joint less.
        let off_plan = [0.02, -0.02, -0.022];
        let turn = |l: &[f64]| {
            let d: Vec<f64> = t.iter().zip(l).map(|(a, b)| b - a).collect();
            torque(&off_plan, &d).abs()
        };
        assert!(
            turn(&guarded) < 0.8 * turn(&plain),
            "{guarded:?} vs {plain:?}"
        );
        // Without the guard (0 rad, the default) the spread changes nothing.
        let p = params();
        let mut law = InternalForce::new(3, 1);
        let roles = [Role::Agonist; 3];
        let zero = law
            .least_tensions(&g, Some(&spread), &t, None, &roles, &off, &p)
            .unwrap();
        assert_eq!(zero, &plain[..]);
        assert!(
            law.least_tensions(&g, Some(&spread[..4]), &t, None, &roles, &off, &guard)
                .is_err()
        );
    }

    #[test]
    fn a_slack_twin_is_shortened_by_its_slack_and_takes_half_of_the_load() {
        // Two wires on one route (0.02 m/rad): one carries 100 N, the other hangs 6 mm
        // slack at its 8 N offset (its signed spring 8 + 18000 * -0.006 = -100 N).
        let g = DMatrix::from_row_slice(2, 1, &[0.02, 0.02]);
        let (t, spring) = ([100.0, 8.0], [100.0, -100.0]);
        let mut law = InternalForce::new(2, 1);
        let mut out = [0.0; 2];
        law.corrections(
            &g,
            None,
            &t,
            Some(&spring),
            &AG2,
            &[8.0, 8.0],
            &params(),
            &mut out,
        )
        .unwrap();
        // Torque -0.02 * 108 shared: 54 N each.
        let least = law.least().to_vec();
        assert!(
            close(least[0], 54.0, 0.2) && close(least[1], 54.0, 0.2),
            "{least:?}"
        );
        assert!(close(out[0], C * 46.0, C * 0.2), "loosened: {out:?}");
        assert!(
            close(out[1], C * (-100.0 - 54.0), C * 0.2),
            "shortened: {out:?}"
        );
        // Without the reference the slack twin's slack is unknown: it is held, and the
        // loaded one carries the whole torque, so neither changes.
        law.corrections(&g, None, &t, None, &AG2, &[8.0, 8.0], &params(), &mut out)
            .unwrap();
        assert!(out[0].abs() < C * 0.5 && out[1] == 0.0, "{out:?}");
        // The same with the reference known but slack shortening switched off.
        let off = AntagonistParams {
            law: AntagonistLaw::InternalForce(InternalForceLaw {
                slack_shortening: false,
                ..InternalForceLaw::default()
            }),
            ..params()
        };
        let mut out_off = [1.0; 2];
        law.corrections(
            &g,
            None,
            &t,
            Some(&spring),
            &AG2,
            &[8.0, 8.0],
            &off,
            &mut out_off,
        )
        .unwrap();
        assert_eq!(out_off, out, "held as without the reference");
    }

    #[test]
    fn a_wire_on_drag_alone_takes_up_its_disengaged_travel_first() {
        // Twin wires on one route (0.02 m/rad), both above T_threshold: one carries 100 N on
        // its spring, the other 20 N of motor drag while its wire sits 6 mm short of its
        // reference (signed spring 8 + 18000 * -0.006 = -100 N, 108 N below engaging).
        let g = DMatrix::from_row_slice(2, 1, &[0.02, 0.02]);
        let (t, spring, offsets) = ([100.0, 20.0], [100.0, -100.0], [8.0, 8.0]);
        let mut law = InternalForce::new(2, 1);
        let mut out = [0.0; 2];
        law.corrections(
            &g,
            None,
            &t,
            Some(&spring),
            &AG2,
            &offsets,
            &params(),
            &mut out,
        )
        .unwrap();
        let least = law.least().to_vec();
        assert!(
            close(least[0], 60.0, 0.2) && close(least[1], 60.0, 0.2),
            "{least:?}"
        );
        assert!(close(out[0], C * 40.0, C * 0.2), "loosened: {out:?}");
        // 6 mm to engage the spring, then 40 N more: not the 40 N alone, which would leave
        // the reference still short of the wire and the tension at its drag.
        assert!(
            close(out[1], C * (20.0 - 60.0 - 108.0), C * 0.2),
            "shortened past its travel: {out:?}"
        );
        // A disengaged wire the least tensions would unload is left: its tension is drag,
        // and a longer reference would not lower it.
        let pair = DMatrix::from_row_slice(2, 1, &[0.02, -0.02]);
        law.corrections(
            &pair,
            None,
            &t,
            Some(&spring),
            &AG2,
            &offsets,
            &params(),
            &mut out,
        )
        .unwrap();
        // The flexor keeps the net torque, 1.6 N m: 80 N plus the extensor's 8 N offset.
        assert!(close(out[0], C * 12.0, C * 0.5) && out[1] == 0.0, "{out:?}");
    }

    #[test]
    fn unread_muscles_are_left_alone_and_shapes_checked() {
        let g = DMatrix::from_row_slice(3, 1, &[0.02, -0.02, -0.02]);
        let mut law = InternalForce::new(3, 1);
        let mut out = [1.0; 3];
        law.corrections(
            &g,
            None,
            &[90.0, 50.0, f64::NAN],
            None,
            &[Role::Agonist; 3],
            &[5.0; 3],
            &params(),
            &mut out,
        )
        .unwrap();
        assert_eq!(out[2], 0.0);
        assert!(out[0] > 0.0 && out[1] > 0.0, "{out:?}");
        let short = law.corrections(
            &g,
            None,
            &[1.0; 2],
            None,
            &[Role::Agonist; 3],
            &[5.0; 3],
            &params(),
            &mut out,
        );
        assert!(short.is_err());
        let gated = AntagonistParams {
            law: AntagonistLaw::RoleGated(Default::default()),
            ..params()
        };
        let wrong_law = law.corrections(
            &g,
            None,
            &[90.0, 50.0, 5.0],
            None,
            &[Role::Agonist; 3],
            &[5.0; 3],
            &gated,
            &mut out,
        );
        assert!(
            matches!(
                wrong_law,
                Err(LawError::InvalidParameter { param: "law", .. })
            ),
            "{wrong_law:?}"
        );
    }
}
