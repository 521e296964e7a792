//! Rigid-body dynamics of the arm tree: mass matrix (CRBA), gravity torque, velocity
//! product terms (RNEA with zero acceleration), kinetic and potential energy.
//!
//! Everything is computed in the base frame from the frames a [`Kinematics`] cache holds,
//! with `glam` 3-vectors; the tree has a handful of links, so plain loops over links beat
//! spatial-algebra machinery for both speed and readability. All buffers are sized in
//! [`Dynamics::new`]; [`Dynamics::update`] and [`Cholesky`] do not allocate.

use glam::{DMat3, DVec3};
use myoflow_model::{Kinematics, Robot};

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
