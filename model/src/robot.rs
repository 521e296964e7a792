//! The validated robot: links in topological order, one revolute joint per non-root link,
//! muscles as via-point paths, the racket on the hand.

use glam::DVec3;

/// A rigid body. Its frame sits at its joint and is parallel to the base frame at q = 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    pub name: String,
    /// Index of the parent link; `None` for the base.
    pub parent: Option<usize>,
    /// Index of the joint that moves this link; `None` for the base.
    pub joint: Option<usize>,
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the link frame, m.
    pub com: DVec3,
    /// Principal moments of inertia about the centre of mass, along the link axes, kg m^2.
    pub inertia: DVec3,
    /// Bit j is set when joint j lies on the chain from the base to this link (its own
    /// joint included): exactly the joints whose motion moves points fixed in this link.
    pub ancestor_joints: u32,
}

/// A revolute joint between `parent_link` and `child_link`.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    pub parent_link: usize,
    pub child_link: usize,
    /// Joint position in the parent link frame, m.
    pub origin: DVec3,
    /// Unit rotation axis in the parent link frame.
    pub axis: DVec3,
    /// Lower limit, rad.
    pub lower: f64,
    /// Upper limit, rad.
    pub upper: f64,
    /// Viscous damping, N m s/rad.
    pub damping: f64,
    /// Passive stiffness towards q = 0, N m/rad.
    pub stiffness: f64,
}

impl Joint {
    /// `q` clamped into the joint's limits, rad.
    pub fn clamp(&self, q: f64) -> f64 {
        q.clamp(self.lower, self.upper)
    }
}

/// A point of a tendon path, fixed in a link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViaPoint {
    pub link: usize,
    /// Position in the link frame, m.
    pub pos: DVec3,
}

/// A muscle: motor, wire routed through via points, tension sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Muscle {
    pub name: String,
    /// Stiffness gain k of the muscle-length controller (Eq. 2), N/m.
    pub k: f64,
    /// Offset tension T_offset (Eq. 2), N.
    pub t_offset: f64,
    /// Largest tension the motor may be commanded, N.
    pub t_max: f64,
    /// The tendon path, origin first; at least two points.
    pub path: Vec<ViaPoint>,
}

/// The AR marker on the racket.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// OpenCV predefined dictionary name, e.g. `DICT_4X4_50`.
    pub dictionary: String,
    pub id: u32,
    /// Side length of the black square, m.
    pub size: f64,
    /// Centre in the racket's link frame, m.
    pub center: DVec3,
    /// Unit x axis of the marker frame (OpenCV: to the right in the marker image).
    pub x_axis: DVec3,
    /// Unit normal (marker frame z, out of the printed side).
    pub normal: DVec3,
}

impl Marker {
    /// Unit y axis of the marker frame (up in the marker image).
    pub fn y_axis(&self) -> DVec3 {
        self.normal.cross(self.x_axis)
    }

    /// Corners in the racket's link frame, m, in OpenCV's order: top-left, top-right,
    /// bottom-right, bottom-left — the object points (-s/2, s/2), (s/2, s/2), (s/2, -s/2),
    /// (-s/2, -s/2) that solvePnP takes.
    pub fn corners_local(&self) -> [DVec3; 4] {
        let h = self.size / 2.0;
        let (x, y) = (self.x_axis * h, self.y_axis() * h);
        [
            self.center - x + y,
            self.center + x + y,
            self.center + x - y,
            self.center - x - y,
        ]
    }
}

/// The racket, rigid on a link.
#[derive(Debug, Clone, PartialEq)]
pub struct Racket {
    pub link: usize,
    /// Grip point in the link frame, m.
    pub grip: DVec3,
    /// Face centre in the link frame, m.
    pub face_center: DVec3,
    /// Unit face normal in the link frame.
    pub face_normal: DVec3,
    /// Unit long axis of the head (in the face plane) in the link frame.
    pub face_long_axis: DVec3,
    /// Semi-axes of the face ellipse (long, short), m.
    pub face_semi_axes: [f64; 2],
    pub marker: Marker,
}

/// A validated robot description.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    pub name: String,
    /// Gravity in the base frame, m/s^2.
    pub gravity: DVec3,
    /// Links, parents before children; index 0 is the base.
    pub links: Vec<Link>,
    /// Joints, in the order of the links they move (the order of q).
    pub joints: Vec<Joint>,
    pub muscles: Vec<Muscle>,
    pub racket: Racket,
}

impl Robot {
    /// Number of joints (length of q).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Number of muscles.
    pub fn muscle_count(&self) -> usize {
        self.muscles.len()
    }

    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Index of the muscle called `name`.
    pub fn muscle_index(&self, name: &str) -> Option<usize> {
        self.muscles.iter().position(|m| m.name == name)
    }

    /// Index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Joint names in q order.
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.joints.iter().map(|j| j.name.as_str())
    }

    /// Muscle names in muscle order.
    pub fn muscle_names(&self) -> impl Iterator<Item = &str> {
        self.muscles.iter().map(|m| m.name.as_str())
    }

    /// Whether every angle of `q` lies within its joint's limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof()
            && q.iter()
                .zip(&self.joints)
                .all(|(&v, j)| v >= j.lower && v <= j.upper)
    }
}
