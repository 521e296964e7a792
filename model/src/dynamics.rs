//! Rigid-body dynamics of the arm tree: mass matrix (CRBA), gravity torque, velocity
//! product terms (RNEA with zero acceleration), kinetic and potential energy, and the
//! joint torque a planned motion needs ([`Dynamics::needed_torque`]).
//!
//! Pure robot math, here rather than in the fake hardware: the plant integrates the arm
//! with it, and the antagonist modifier asks it what the muscles must carry along the
//! plan (`laws::need`), so both use one copy of the equations.
//!
//! Everything is computed in the base frame from the frames a [`Kinematics`] cache holds,
//! with `glam` 3-vectors; the tree has a handful of links, so plain loops over links beat
//! spatial-algebra machinery for both speed and readability. All buffers are sized in
//! [`Dynamics::new`]; [`Dynamics::update`] and [`Cholesky`] do not allocate.

use glam::{DMat3, DVec3};
use nalgebra::DMatrix;

use crate::laws::{LawError, NeededTensions};
use crate::{Kinematics, Motion, Robot};

/// Inertia tensor of a point mass `m` at offset `d` about the origin (parallel axis term).
fn parallel_axis(m: f64, d: DVec3) -> DMat3 {
    let dd = d.length_squared();
    DMat3::from_diagonal(DVec3::splat(m * dd)) - m * DMat3::from_cols(d * d.x, d * d.y, d * d.z)
}

/// Per-pose dynamics quantities of one robot, with their buffers.
#[derive(Debug, Clone)]
pub struct Dynamics {
    n: usize,
    gravity: DVec3,
    mass: Vec<f64>,
    com_local: Vec<DVec3>,
    inertia_local: Vec<DVec3>,
    parent: Vec<Option<usize>>,
    joint: Vec<Option<usize>>,
    // Per-link world quantities at the current pose.
    com: Vec<DVec3>,
    inertia: Vec<DMat3>,
    // Composite bodies (link and all its descendants): mass, centre of mass, inertia about it.
    c_mass: Vec<f64>,
    c_com: Vec<DVec3>,
    c_inertia: Vec<DMat3>,
    // RNEA scratch.
    w: Vec<DVec3>,
    wd: Vec<DVec3>,
    acc: Vec<DVec3>,
    f: Vec<DVec3>,
    tq: Vec<DVec3>,
    /// Mass matrix, row-major n x n, kg m^2.
    pub mass_matrix: Vec<f64>,
    /// Torque of gravity on each joint, N m (a generalised force, not the compensation).
    pub gravity_torque: Vec<f64>,
    /// Velocity product terms C(q, qd) qd, N m: what the joints must supply to keep qdd = 0
    /// without gravity, so they appear with a minus sign in the equation of motion.
    pub bias: Vec<f64>,
}

impl Dynamics {
    /// Buffers for `robot`'s links and joints; call [`Dynamics::update`] before reading.
    pub fn new(robot: &Robot) -> Self {
        let l = robot.links.len();
        let n = robot.dof();
        Self {
            n,
            gravity: robot.gravity,
            mass: robot.links.iter().map(|k| k.mass).collect(),
            com_local: robot.links.iter().map(|k| k.com).collect(),
            inertia_local: robot.links.iter().map(|k| k.inertia).collect(),
            parent: robot.links.iter().map(|k| k.parent).collect(),
            joint: robot.links.iter().map(|k| k.joint).collect(),
            com: vec![DVec3::ZERO; l],
            inertia: vec![DMat3::ZERO; l],
            c_mass: vec![0.0; l],
            c_com: vec![DVec3::ZERO; l],
            c_inertia: vec![DMat3::ZERO; l],
            w: vec![DVec3::ZERO; l],
            wd: vec![DVec3::ZERO; l],
            acc: vec![DVec3::ZERO; l],
            f: vec![DVec3::ZERO; l],
            tq: vec![DVec3::ZERO; l],
            mass_matrix: vec![0.0; n * n],
            gravity_torque: vec![0.0; n],
            bias: vec![0.0; n],
        }
    }

    /// Recomputes M, the gravity torque and the bias at the pose `kin` holds and joint
    /// velocities `qd` (rad/s).
    pub fn update(&mut self, kin: &Kinematics, qd: &[f64]) {
        self.world_bodies(kin);
        self.composites();
        self.mass_matrix_and_gravity(kin);
        self.velocity_products(kin, qd);
    }

    fn world_bodies(&mut self, kin: &Kinematics) {
        for i in 0..self.mass.len() {
            let r = kin.link_rotation(i);
            self.com[i] = kin.point(i, self.com_local[i]);
            self.inertia[i] = r * DMat3::from_diagonal(self.inertia_local[i]) * r.transpose();
        }
    }

    fn composites(&mut self) {
        let l = self.mass.len();
        self.c_mass.copy_from_slice(&self.mass);
        self.c_com.copy_from_slice(&self.com);
        self.c_inertia.copy_from_slice(&self.inertia);
        // Children come after parents, so a reverse sweep finishes every composite before
        // it is merged into its parent's.
        for i in (1..l).rev() {
            let Some(p) = self.parent[i] else { continue };
            let (mc, hc, ic) = (self.c_mass[i], self.c_com[i], self.c_inertia[i]);
            let (mp, hp, ip) = (self.c_mass[p], self.c_com[p], self.c_inertia[p]);
            let m = mp + mc;
            let h = (hp * mp + hc * mc) / m;
            self.c_inertia[p] = ip + parallel_axis(mp, hp - h) + ic + parallel_axis(mc, hc - h);
            self.c_mass[p] = m;
            self.c_com[p] = h;
        }
    }

    fn mass_matrix_and_gravity(&mut self, kin: &Kinematics) {
        let n = self.n;
        for i in 1..self.mass.len() {
            let Some(j) = self.joint[i] else { continue };
            let (a, o) = (kin.joint_axis(j), kin.joint_origin(j));
            let (m, d) = (self.c_mass[i], self.c_com[i] - o);
            self.gravity_torque[j] = a.dot(d.cross(self.gravity * m));
            // Composite i driven at unit acceleration of joint j from rest: force f and
            // moment about o_j; joint k upstream feels their moment about o_k.
            let f = a.cross(d) * m;
            let mom = self.c_inertia[i] * a + d.cross(f);
            let mut link = Some(i);
            while let Some(li) = link {
                if let Some(k) = self.joint[li] {
                    let ok = kin.joint_origin(k);
                    let v = kin.joint_axis(k).dot(mom + (o - ok).cross(f));
                    self.mass_matrix[k * n + j] = v;
                    self.mass_matrix[j * n + k] = v;
                }
                link = self.parent[li];
            }
        }
    }

    /// RNEA with qdd = 0 and no gravity.
    fn velocity_products(&mut self, kin: &Kinematics, qd: &[f64]) {
        let l = self.mass.len();
        self.w[0] = DVec3::ZERO;
        self.wd[0] = DVec3::ZERO;
        self.acc[0] = DVec3::ZERO;
        for i in 1..l {
            let (Some(p), Some(j)) = (self.parent[i], self.joint[i]) else {
                continue;
            };
            let a = kin.joint_axis(j);
            let wp = self.w[p];
            let rel = a * qd.get(j).copied().unwrap_or(0.0);
            self.w[i] = wp + rel;
            self.wd[i] = self.wd[p] + wp.cross(rel);
            let dp = kin.link_position(i) - kin.link_position(p);
            self.acc[i] = self.acc[p] + self.wd[p].cross(dp) + wp.cross(wp.cross(dp));
        }
        for i in 0..l {
            let (w, wd) = (self.w[i], self.wd[i]);
            let r = self.com[i] - kin.link_position(i);
            let ac = self.acc[i] + wd.cross(r) + w.cross(w.cross(r));
            let f = ac * self.mass[i];
            let iw = self.inertia[i];
            self.f[i] = f;
            self.tq[i] = iw * wd + w.cross(iw * w) + r.cross(f);
        }
        for i in (1..l).rev() {
            let (Some(p), Some(j)) = (self.parent[i], self.joint[i]) else {
                continue;
            };
            self.bias[j] = kin.joint_axis(j).dot(self.tq[i]);
            let dp = kin.link_position(i) - kin.link_position(p);
            let (fi, ti) = (self.f[i], self.tq[i]);
            self.f[p] += fi;
            self.tq[p] += ti + dp.cross(fi);
        }
    }

    /// The joint torque the actuators must apply for the accelerations `qdd` (rad/s^2) at
    /// the pose and velocities of the last [`Dynamics::update`], with the joints' viscous
    /// `damping_n_m_s_per_rad` (N m s/rad, per joint) at velocities `qd` (rad/s), into
    /// `out`, N m: `M qdd + C qd + D qd - g`, the inverse of the plant's equation of
    /// motion. Does not allocate.
    pub fn needed_torque(
        &self,
        qd: &[f64],
        qdd: &[f64],
        damping_n_m_s_per_rad: &[f64],
        out: &mut [f64],
    ) {
        let n = self.n;
        for (j, o) in out.iter_mut().enumerate().take(n) {
            let inertial: f64 = (0..n)
                .map(|k| self.mass_matrix[j * n + k] * qdd.get(k).copied().unwrap_or(0.0))
                .sum();
            let d = damping_n_m_s_per_rad.get(j).copied().unwrap_or(0.0)
                * qd.get(j).copied().unwrap_or(0.0);
            *o = inertial + self.bias[j] + d - self.gravity_torque[j];
        }
    }

    /// Kinetic energy at the pose `kin` holds and velocities `qd` (rad/s), J.
    /// Allocates: for tests and diagnostics.
    pub fn kinetic_energy(&self, kin: &Kinematics, qd: &[f64]) -> f64 {
        let l = self.mass.len();
        let mut w = vec![DVec3::ZERO; l];
        let mut v = vec![DVec3::ZERO; l];
        let mut e = 0.0;
        for i in 0..l {
            if let (Some(p), Some(j)) = (self.parent[i], self.joint[i]) {
                let dp = kin.link_position(i) - kin.link_position(p);
                v[i] = v[p] + w[p].cross(dp);
                w[i] = w[p] + kin.joint_axis(j) * qd.get(j).copied().unwrap_or(0.0);
            }
            let r = kin.point(i, self.com_local[i]) - kin.link_position(i);
            let vc = v[i] + w[i].cross(r);
            let rot = kin.link_rotation(i);
            let iw = rot * DMat3::from_diagonal(self.inertia_local[i]) * rot.transpose();
            e += 0.5 * self.mass[i] * vc.length_squared() + 0.5 * w[i].dot(iw * w[i]);
        }
        e
    }

    /// Gravitational potential energy of the moving links (the base excluded, it never
    /// moves), J, zero at the base frame's origin height.
    pub fn potential_energy(&self, kin: &Kinematics) -> f64 {
        (1..self.mass.len())
            .map(|i| -self.mass[i] * self.gravity.dot(kin.point(i, self.com_local[i])))
            .sum()
    }
}

/// The tensions the model needs for `motion` at every control cycle (period `period_s`,
/// s), N, cycle-major (`cycle * muscles + i`): the plan's joint torque from inverse
/// dynamics ([`Dynamics::needed_torque`]; velocities and accelerations by central
/// differences of the motion over 1 ms, one-sided at its ends where the motion is held;
/// a passively stiff joint's share of it taken off, below)
/// spread over the muscles by [`NeededTensions`] with weight `weight_m` (m). Allocates:
/// once per motion, at start-up.
pub fn needed_tensions_along(
    robot: &Robot,
    motion: &Motion,
    period_s: f64,
    weight_m: f64,
) -> Result<Vec<f64>, LawError> {
    needed_tensions_along_weighted(robot, motion, period_s, |_, _| weight_m)
}

/// [`needed_tensions_along`] with a weight per cycle and muscle, `weight_m(cycle, muscle)`
/// (> 0), m: a muscle of larger weight is given less of a load that others can share (an
/// antagonist's, so that what it needs is what no agonist could carry instead).
pub fn needed_tensions_along_weighted(
    robot: &Robot,
    motion: &Motion,
    period_s: f64,
    mut weight_m: impl FnMut(usize, usize) -> f64,
) -> Result<Vec<f64>, LawError> {
    let (m, n) = (robot.muscle_count(), robot.dof());
    let cycles = motion.cycles(period_s) as usize;
    let mut out = vec![0.0; cycles * m];
    let mut solver = NeededTensions::new(m, n);
    let mut weights = vec![0.0; m];
    let t_offset: Vec<f64> = robot.muscles.iter().map(|mu| mu.t_offset).collect();
    planned_torques_along(robot, motion, period_s, |c, g, tau| {
        for (i, w) in weights.iter_mut().enumerate() {
            *w = weight_m(c, i);
        }
        solver.solve_weighted(g, tau, &t_offset, &weights, &mut out[c * m..(c + 1) * m])
    })?;
    Ok(out)
}

/// Visits every control cycle of `motion` (period `period_s`, s) in order with the model's
/// moment arms at the planned pose (muscles x joints, m/rad) and the joint torque the
/// muscles must apply there, N m, as [`needed_tensions_along`] spreads it: the plan's
/// inverse dynamics less a passively stiff joint's share. For analyses that spread the same
/// torque another way (the least largest antagonist tension, say). Stops at the first
/// error `visit` returns. Allocates (start-up and analysis).
pub fn planned_torques_along<E>(
    robot: &Robot,
    motion: &Motion,
    period_s: f64,
    mut visit: impl FnMut(usize, &DMatrix<f64>, &[f64]) -> Result<(), E>,
) -> Result<(), E> {
    let (m, n) = (robot.muscle_count(), robot.dof());
    let cycles = motion.cycles(period_s) as usize;
    let (mut kin, mut dynamics) = (Kinematics::new(robot), Dynamics::new(robot));
    let mut g = DMatrix::zeros(m, n);
    let damping: Vec<f64> = robot.joints.iter().map(|j| j.damping).collect();
    let (mut q, mut qm, mut qp) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let (mut qd, mut qdd, mut tau) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    const H_S: f64 = 1e-3;
    for c in 0..cycles {
        let t = c as f64 * period_s;
        motion.sample(t, &mut q);
        motion.sample(t - H_S, &mut qm);
        motion.sample(t + H_S, &mut qp);
        for j in 0..n {
            qd[j] = (qp[j] - qm[j]) / (2.0 * H_S);
            qdd[j] = (qp[j] - 2.0 * q[j] + qm[j]) / (H_S * H_S);
        }
        kin.update(robot, &q);
        kin.muscle_jacobian(robot, &mut g);
        dynamics.update(&kin, &qd);
        dynamics.needed_torque(&qd, &qdd, &damping, &mut tau);
        // A passively stiff joint (the braced scapula) takes its share of the load by
        // deflecting: its spring and the muscles' Eq. (2) springs about it, k g^2 summed,
        // deflect together, so the muscles carry K_muscles / (K_muscles + K_passive) of it
        // (all of it on a joint without passive stiffness), plus the spring's own torque
        // at the planned angle.
        for (j, joint) in robot.joints.iter().enumerate() {
            let k_muscles: f64 = (0..m).map(|i| robot.muscles[i].k * g[(i, j)].powi(2)).sum();
            let total = k_muscles + joint.stiffness;
            let share = if total > 0.0 { k_muscles / total } else { 1.0 };
            tau[j] = share * tau[j] + joint.stiffness * q[j];
        }
        visit(c, &g, &tau)?;
    }
    Ok(())
}

/// In-place Cholesky factorisation and solve of a small dense SPD matrix (row-major),
/// preallocated once; nalgebra's decompositions take their matrix by value.
#[derive(Debug, Clone)]
pub struct Cholesky {
    n: usize,
    l: Vec<f64>,
}

impl Cholesky {
    pub fn new(n: usize) -> Self {
        Self {
            n,
            l: vec![0.0; n * n],
        }
    }

    /// Factorises `a` (row-major n x n, only the lower triangle is read). Returns false,
    /// leaving the factor unusable, when `a` is not numerically positive definite.
    pub fn factor(&mut self, a: &[f64]) -> bool {
        let n = self.n;
        for i in 0..n {
            for j in 0..=i {
                let mut s = a[i * n + j];
                for k in 0..j {
                    s -= self.l[i * n + k] * self.l[j * n + k];
                }
                if i == j {
                    if !(s > 0.0 && s.is_finite()) {
                        return false;
                    }
                    self.l[i * n + i] = s.sqrt();
                } else {
                    self.l[i * n + j] = s / self.l[j * n + j];
                }
            }
        }
        true
    }

    /// Solves A x = b in place (`b` becomes x) with the last successful factor.
    pub fn solve_in_place(&self, b: &mut [f64]) {
        let n = self.n;
        for i in 0..n {
            let row = &self.l[i * n..i * n + i];
            let s = b[i] - row.iter().zip(&b[..i]).map(|(l, x)| l * x).sum::<f64>();
            b[i] = s / self.l[i * n + i];
        }
        for i in (0..n).rev() {
            let s = b[i]
                - (i + 1..n)
                    .zip(&b[i + 1..n])
                    .map(|(k, x)| self.l[k * n + i] * x)
                    .sum::<f64>();
            b[i] = s / self.l[i * n + i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> Robot {
        Robot::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/robots/kengoro-right-arm.toml"
        ))
        .unwrap()
    }

    /// At rest the needed torque is the gradient of the potential energy (what holds the
    /// arm against gravity), and the needed tensions produce it through G.
    #[test]
    fn holding_a_pose_needs_the_potential_energy_gradient_and_the_tensions_supply_it() {
        let robot = shipped();
        let n = robot.dof();
        let q: Vec<f64> = robot
            .joints
            .iter()
            .map(|j| {
                // The braced scapula stays at 0, as the shipped motions keep it.
                if j.stiffness > 0.0 {
                    0.0
                } else {
                    0.3 * j.lower + 0.7 * j.upper
                }
            })
            .collect();
        let (mut kin, mut d) = (Kinematics::new(&robot), Dynamics::new(&robot));
        kin.update(&robot, &q);
        d.update(&kin, &vec![0.0; n]);
        let mut tau = vec![0.0; n];
        d.needed_torque(&vec![0.0; n], &vec![0.0; n], &vec![0.0; n], &mut tau);
        let h = 1e-6;
        for j in 0..n {
            let mut qp = q.clone();
            qp[j] += h;
            kin.update(&robot, &qp);
            let up = d.potential_energy(&kin);
            qp[j] -= 2.0 * h;
            kin.update(&robot, &qp);
            let down = d.potential_energy(&kin);
            let grad = (up - down) / (2.0 * h);
            assert!(
                (tau[j] - grad).abs() < 1e-5 * (1.0 + grad.abs()),
                "joint {j}: {tau:?}"
            );
        }
        assert!(
            tau.iter().any(|t| t.abs() > 0.5),
            "the arm's weight needs torque"
        );
        // A motion that holds this pose: its needed tensions apply -G^T T = tau.
        let names: Vec<&str> = robot.joints.iter().map(|j| j.name.as_str()).collect();
        let keys = format!(
            "[motion]\nname = \"hold\"\njoints = {names:?}\n[[keyframe]]\nt = 0.0\nq = {q:?}\n\
             [[keyframe]]\nt = 0.01\nq = {q:?}\n"
        );
        let motion =
            Motion::from_toml_str(&keys, std::path::Path::new("hold.toml"), &robot).unwrap();
        let need = needed_tensions_along(&robot, &motion, 1e-3, 1e-3).unwrap();
        let m = robot.muscle_count();
        kin.update(&robot, &q);
        let mut g = DMatrix::zeros(m, n);
        kin.muscle_jacobian(&robot, &mut g);
        for (i, mu) in robot.muscles.iter().enumerate() {
            assert!(need[i] >= mu.t_offset - 1e-9, "{}: below offset", mu.name);
        }
        for j in (0..n).filter(|&j| robot.joints[j].stiffness == 0.0) {
            let applied: f64 = -(0..m).map(|i| g[(i, j)] * need[i]).sum::<f64>();
            assert!(
                (applied - tau[j]).abs() < 0.05,
                "joint {j}: {applied} vs {}",
                tau[j]
            );
        }
    }
}
