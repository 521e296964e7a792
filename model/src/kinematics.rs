//! Forward kinematics, tendon lengths and the closed-form Jacobians.
//!
//! [`Kinematics`] caches every link frame for one pose; the queries then cost a few dot
//! products each. It allocates only in [`Kinematics::new`], so that the 1 kHz loops can call
//! [`Kinematics::update`] and the Jacobians every cycle.
//!
//! The muscle Jacobian follows DOMAIN.md: for a path p_1..p_K,
//! `G_ij = sum_k u_k . (dp_{k+1}/dq_j - dp_k/dq_j)` with `dp/dq_j = a_j x (p - o_j)` when the
//! point's link lies distal to joint j. Joints that move both ends of a segment do not
//! change its length, so only joints in the symmetric difference of the two links' ancestor
//! sets contribute.

use crate::robot::Robot;
use glam::{DMat3, DVec3};
use nalgebra::DMatrix;

/// Link frames of one pose.
#[derive(Debug, Clone)]
pub struct Kinematics {
    rot: Vec<DMat3>,
    pos: Vec<DVec3>,
    axis: Vec<DVec3>,
    origin: Vec<DVec3>,
}

impl Kinematics {
    /// A cache for `robot`, at q = 0.
    pub fn new(robot: &Robot) -> Self {
        let mut k = Self {
            rot: vec![DMat3::IDENTITY; robot.links.len()],
            pos: vec![DVec3::ZERO; robot.links.len()],
            axis: vec![DVec3::ZERO; robot.joints.len()],
            origin: vec![DVec3::ZERO; robot.joints.len()],
        };
        k.update(robot, &vec![0.0; robot.dof()]);
        k
    }

    /// Recomputes every frame for joint angles `q` (rad, `robot.dof()` of them; missing
    /// angles count as 0, extra ones are ignored).
    pub fn update(&mut self, robot: &Robot, q: &[f64]) {
        for (li, link) in robot.links.iter().enumerate().skip(1) {
            let (Some(p), Some(ji)) = (link.parent, link.joint) else {
                continue;
            };
            let joint = &robot.joints[ji];
            let (rp, pp) = (self.rot[p], self.pos[p]);
            let o = pp + rp * joint.origin;
            let a = rp * joint.axis;
            let angle = q.get(ji).copied().unwrap_or(0.0);
            self.rot[li] = rp * DMat3::from_axis_angle(joint.axis, angle);
            self.pos[li] = o;
            self.axis[ji] = a;
            self.origin[ji] = o;
        }
    }

    /// Rotation of link `link`'s frame into the base frame.
    pub fn link_rotation(&self, link: usize) -> DMat3 {
        self.rot[link]
    }

    /// Origin of link `link`'s frame in the base frame, m.
    pub fn link_position(&self, link: usize) -> DVec3 {
        self.pos[link]
    }

    /// Joint `joint`'s unit axis in the base frame.
    pub fn joint_axis(&self, joint: usize) -> DVec3 {
        self.axis[joint]
    }

    /// Joint `joint`'s position in the base frame, m.
    pub fn joint_origin(&self, joint: usize) -> DVec3 {
        self.origin[joint]
    }

    /// A point fixed in `link` (`local`, m) in the base frame, m.
    pub fn point(&self, link: usize, local: DVec3) -> DVec3 {
        self.pos[link] + self.rot[link] * local
    }

    /// Length of muscle `i`'s path, m.
    pub fn muscle_length(&self, robot: &Robot, i: usize) -> f64 {
        let path = &robot.muscles[i].path;
        path.windows(2)
            .map(|w| (self.point(w[1].link, w[1].pos) - self.point(w[0].link, w[0].pos)).length())
            .sum()
    }

    /// Every muscle's path length into `out` (m, one per muscle; extra entries untouched).
    pub fn muscle_lengths(&self, robot: &Robot, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate().take(robot.muscle_count()) {
            *o = self.muscle_length(robot, i);
        }
    }

    /// The muscle Jacobian G = dl/dq (m/rad) into `g`, resized to muscles x joints if needed.
    pub fn muscle_jacobian(&self, robot: &Robot, g: &mut DMatrix<f64>) {
        let (m, n) = (robot.muscle_count(), robot.dof());
        if g.shape() != (m, n) {
            *g = DMatrix::zeros(m, n);
        }
        g.fill(0.0);
        for (i, muscle) in robot.muscles.iter().enumerate() {
            for w in muscle.path.windows(2) {
                let (a, b) = (&w[0], &w[1]);
                let (pa, pb) = (self.point(a.link, a.pos), self.point(b.link, b.pos));
                let d = pb - pa;
                let len = d.length();
                if len < 1e-12 {
                    continue; // a zero-length segment has no direction and no moment arm
                }
                let u = d / len;
                let (ma, mb) = (
                    robot.links[a.link].ancestor_joints,
                    robot.links[b.link].ancestor_joints,
                );
                for_each_bit(mb & !ma, |j| {
                    g[(i, j)] += u.dot(self.axis[j].cross(pb - self.origin[j]));
                });
                for_each_bit(ma & !mb, |j| {
                    g[(i, j)] -= u.dot(self.axis[j].cross(pa - self.origin[j]));
                });
            }
        }
    }

    /// The Jacobian of a point fixed in `link` (given here in the base frame, m) with respect
    /// to q, 3 x joints (m/rad), into `j`, resized if needed.
    pub fn point_jacobian(&self, robot: &Robot, link: usize, point: DVec3, j: &mut DMatrix<f64>) {
        let n = robot.dof();
        if j.shape() != (3, n) {
            *j = DMatrix::zeros(3, n);
        }
        j.fill(0.0);
        let mask = robot.links[link].ancestor_joints;
        for_each_bit(mask, |k| {
            let c = self.axis[k].cross(point - self.origin[k]);
            j[(0, k)] = c.x;
            j[(1, k)] = c.y;
            j[(2, k)] = c.z;
        });
    }

    /// Racket face centre in the base frame, m.
    pub fn racket_face_center(&self, robot: &Robot) -> DVec3 {
        self.point(robot.racket.link, robot.racket.face_center)
    }

    /// Racket face frame: its rotation into the base frame (columns: long axis, short axis,
    /// normal) and its centre, m.
    pub fn racket_face_frame(&self, robot: &Robot) -> (DMat3, DVec3) {
        let r = &robot.racket;
        let rot = self.rot[r.link];
        let x = rot * r.face_long_axis;
        let z = rot * r.face_normal;
        (
            DMat3::from_cols(x, z.cross(x), z),
            self.racket_face_center(robot),
        )
    }

    /// The racket-position Jacobian J = d(face centre)/dq, 3 x joints (m/rad), into `j`.
    pub fn racket_jacobian(&self, robot: &Robot, j: &mut DMatrix<f64>) {
        let p = self.racket_face_center(robot);
        self.point_jacobian(robot, robot.racket.link, p, j);
    }

    /// The AR marker's corners in the base frame, m, in OpenCV's corner order.
    pub fn marker_corners(&self, robot: &Robot) -> [DVec3; 4] {
        let r = &robot.racket;
        r.marker.corners_local().map(|c| self.point(r.link, c))
    }

    /// The racket's grip point in the base frame, m.
    pub fn racket_grip(&self, robot: &Robot) -> DVec3 {
        self.point(robot.racket.link, robot.racket.grip)
    }
}

/// Every muscle's path length along `motion` as planned, m, cycle-major (`cycle * muscles +
/// i`), for `cycles` control cycles of `period_ns` (cycle c at `c * period_ns`): the model's
/// reference lengths before any correction, from which the paper's roles come. Allocates
/// (start-up and analysis).
pub fn muscle_lengths_along(
    robot: &Robot,
    motion: &crate::Motion,
    cycles: usize,
    period_ns: u64,
) -> Vec<f64> {
    let m = robot.muscle_count();
    let mut kin = Kinematics::new(robot);
    let mut q = vec![0.0; robot.dof()];
    let mut lengths = vec![0.0; cycles * m];
    for (c, l) in lengths.chunks_exact_mut(m.max(1)).enumerate() {
        motion.sample((c as u64 * period_ns) as f64 / 1e9, &mut q);
        kin.update(robot, &q);
        kin.muscle_lengths(robot, l);
    }
    lengths
}

/// The model's moment arms G (muscles x joints, m/rad) at every cycle of `motion` as
/// planned, for `cycles` control cycles of `period_ns` (cycle c at `c * period_ns`, as
/// [`muscle_lengths_along`]). The plan does not change between motions, so a stage that
/// needs G at the planned pose on every cycle (the modifier's antagonist laws, per cycle
/// and again at the end of each motion) poses the model once here at start-up instead of
/// once per use. Allocates (start-up).
pub fn moment_arms_along(
    robot: &Robot,
    motion: &crate::Motion,
    cycles: usize,
    period_ns: u64,
) -> Vec<DMatrix<f64>> {
    let mut kin = Kinematics::new(robot);
    let mut q = vec![0.0; robot.dof()];
    (0..cycles)
        .map(|c| {
            motion.sample((c as u64 * period_ns) as f64 / 1e9, &mut q);
            kin.update(robot, &q);
            let mut g = DMatrix::zeros(robot.muscle_count(), robot.dof());
            kin.muscle_jacobian(robot, &mut g);
            g
        })
        .collect()
}

fn for_each_bit(mut mask: u32, mut f: impl FnMut(usize)) {
    while mask != 0 {
        let j = mask.trailing_zeros() as usize;
        f(j);
        mask &= mask - 1;
    }
}

/// Finite-difference step of [`moment_arm_spread`], rad: the central difference's error goes
/// as its square (about 1e-10 of a moment arm's change), rounding as its inverse.
const SPREAD_STEP_RAD: f64 = 1e-5;

/// The joints muscle `i`'s path spans, as a bit mask (bit j: joint j): those that move one
/// end of a segment and not the other, the only ones its moment arms and their change
/// with the pose can involve.
pub fn spanned_joints(robot: &Robot, i: usize) -> u32 {
    robot.muscles[i].path.windows(2).fold(0, |mask, w| {
        mask | (robot.links[w[0].link].ancestor_joints ^ robot.links[w[1].link].ancestor_joints)
    })
}

/// How the model's moment arms change with the pose at `q` (rad): `S = sum_j (dG/dq_j)
/// (dG/dq_j)^T`, muscles x muscles row-major, m^2/rad^2, into `out` (muscles^2 long).
///
/// Why: a set of tension changes `d` (N) that applies no torque at the planned pose applies
/// `(dG/dq_j)^T d` per radian of error in joint j where the arm really is. With independent
/// joint errors of `sigma` rad the expected squared torque is `sigma^2 d^T S d` (N m)^2:
/// what a law that changes tensions without turning a joint must keep small when it cannot
/// know the true pose ([`crate::laws::internal`]). Central differences of
/// [`Kinematics::muscle_jacobian`], summed over the joints two muscles both span
/// (`spans`, from [`spanned_joints`]): 54 us on the shipped arm (`cargo bench -p
/// myoflow-bench --bench hot_math`), most of it the 26 posings. `kin` is left posed near
/// `q`, `q` as it was; `work` holds two muscles x joints matrices. Does not allocate once
/// `work` has that shape.
pub fn moment_arm_spread(
    robot: &Robot,
    spans: &[u32],
    kin: &mut Kinematics,
    q: &mut [f64],
    work: &mut [DMatrix<f64>; 2],
    out: &mut [f64],
) {
    let (m, n) = (robot.muscle_count(), robot.dof());
    out[..m * m].fill(0.0);
    let [up, down] = work;
    for j in 0..n.min(q.len()) {
        if spans.iter().all(|s| s & (1 << j) == 0) {
            continue;
        }
        let q0 = q[j];
        q[j] = q0 + SPREAD_STEP_RAD;
        kin.update(robot, q);
        kin.muscle_jacobian(robot, up);
        q[j] = q0 - SPREAD_STEP_RAD;
        kin.update(robot, q);
        kin.muscle_jacobian(robot, down);
        q[j] = q0;
        // up = dG/dq_j; S += up up^T, over the joints both muscles span.
        *up -= &*down;
        *up /= 2.0 * SPREAD_STEP_RAD;
        for a in (0..m).filter(|&a| spans[a] & (1 << j) != 0) {
            for b in (0..=a).filter(|&b| spans[b] & (1 << j) != 0) {
                let mut common = spans[a] & spans[b];
                let mut v = 0.0;
                while common != 0 {
                    let k = common.trailing_zeros() as usize;
                    v += up[(a, k)] * up[(b, k)];
                    common &= common - 1;
                }
                out[a * m + b] += v;
                if a != b {
                    out[b * m + a] += v;
                }
            }
        }
    }
}
