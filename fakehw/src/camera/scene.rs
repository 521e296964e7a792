//! What the cameras see: the racket with its marker and the shuttle, in the base frame.
//!
//! A plain description, filled by the world simulation each frame; the renderer does not know
//! about physics. [`Racket::with_marker`] builds the usual racket (marker on the throat, under
//! the face, as in the paper) from a face pose so that callers need not place corners by hand.

use glam::{DQuat, DVec2, DVec3};

/// Semi-axes of the racket head ellipse along face x (long axis) and face y, m.
pub const HEAD_SEMI_AXES_M: DVec2 = DVec2::new(0.14, 0.11);
/// Shaft length from the bottom of the head's rim to the grip, m.
pub const SHAFT_LENGTH_M: f64 = 0.20;
/// Grip (handle) length beyond the end of the shaft, m.
pub const GRIP_LENGTH_M: f64 = 0.18;
/// Side of the ArUco marker's black square, m.
pub const MARKER_SIDE_M: f64 = 0.05;
/// Distance from the head's bottom rim to the marker centre along the shaft, m.
pub const MARKER_BELOW_RIM_M: f64 = 0.05;
/// Offset of the marker plate in front of the face plane (towards face +z), m.
pub const MARKER_STANDOFF_M: f64 = 0.004;
/// Marker id the default racket carries (DICT_4X4_50).
pub const DEFAULT_MARKER_ID: i32 = 7;
/// Radius of the shuttle's cork (Law 2: base 25-28 mm diameter), m.
pub const CORK_RADIUS_M: f64 = 0.013;

/// Pose and shape of the racket.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Racket {
    /// Centre of the string bed, base frame, m.
    pub centre: DVec3,
    /// Face -> base rotation. Face z is the string-bed normal (the side the marker faces),
    /// face x the long axis of the head pointing from the throat to the tip.
    pub orientation: DQuat,
    /// Head semi-axes along face x and face y, m.
    pub semi_axes: DVec2,
    /// Shaft from the head's bottom rim (first) to the start of the grip (second), base frame, m.
    pub shaft: [DVec3; 2],
}

/// The ArUco marker on the racket.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Marker {
    /// Marker id in DICT_4X4_50 (0..50).
    pub id: i32,
    /// Corners of the black square in OpenCV's order (top-left, top-right, bottom-right,
    /// bottom-left, as seen looking at the printed side), base frame, m.
    pub corners: [DVec3; 4],
}

/// The shuttlecock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shuttle {
    /// Centre of the cork, base frame, m.
    pub cork: DVec3,
    /// Unit direction from the cork towards the feathers (against the flight direction;
    /// up for a hanging shuttle).
    pub axis: DVec3,
}

/// One frame's worth of scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scene {
    pub racket: Racket,
    pub marker: Marker,
    pub shuttle: Shuttle,
    /// Image velocity of the racket during the exposure, px/s (left image; used for both).
    /// `None` renders it sharp.
    pub racket_image_velocity_px_s: Option<DVec2>,
}

impl Racket {
    /// The standard racket for a face pose: shaft along -face x from the bottom of the rim.
    pub fn from_face(centre: DVec3, orientation: DQuat) -> Self {
        let long = orientation * DVec3::X;
        let rim_bottom = centre - long * HEAD_SEMI_AXES_M.x;
        Self {
            centre,
            orientation,
            semi_axes: HEAD_SEMI_AXES_M,
            shaft: [rim_bottom, rim_bottom - long * SHAFT_LENGTH_M],
        }
    }

    /// The standard racket and its marker on the throat, square to the face and upright when
    /// the head points up (marker y = face x).
    pub fn with_marker(centre: DVec3, orientation: DQuat, marker_id: i32) -> (Self, Marker) {
        let racket = Self::from_face(centre, orientation);
        let long = orientation * DVec3::X;
        let normal = orientation * DVec3::Z;
        let marker_y = long;
        let marker_x = marker_y.cross(normal);
        let marker_centre =
            centre - long * (HEAD_SEMI_AXES_M.x + MARKER_BELOW_RIM_M) + normal * MARKER_STANDOFF_M;
        let h = MARKER_SIDE_M / 2.0;
        let corner = |x: f64, y: f64| marker_centre + marker_x * x + marker_y * y;
        let marker = Marker {
            id: marker_id,
            corners: [corner(-h, h), corner(h, h), corner(h, -h), corner(-h, -h)],
        };
        (racket, marker)
    }

    /// A point given in face coordinates (m), in the base frame.
    pub fn face_point(&self, x: f64, y: f64) -> DVec3 {
        self.centre + self.orientation * DVec3::new(x, y, 0.0)
    }

    /// String-bed normal (face z) in the base frame.
    pub fn normal(&self) -> DVec3 {
        self.orientation * DVec3::Z
    }
}

impl Marker {
    /// Centre of the black square, base frame, m.
    pub fn centre(&self) -> DVec3 {
        (self.corners[0] + self.corners[1] + self.corners[2] + self.corners[3]) / 4.0
    }

    /// Normal of the printed side (right-handed with OpenCV's corner order), base frame.
    pub fn normal(&self) -> DVec3 {
        let x = self.corners[1] - self.corners[0];
        let y = self.corners[0] - self.corners[3];
        x.cross(y).normalize_or_zero()
    }
}

impl Shuttle {
    /// A shuttle hanging from its string: feathers up.
    pub fn hanging(cork: DVec3) -> Self {
        Self {
            cork,
            axis: DVec3::Z,
        }
    }
}

impl Scene {
    /// The standard racket at a face pose and a shuttle, rendered sharp.
    pub fn new(racket_centre: DVec3, racket_orientation: DQuat, shuttle: Shuttle) -> Self {
        let (racket, marker) =
            Racket::with_marker(racket_centre, racket_orientation, DEFAULT_MARKER_ID);
        Self {
            racket,
            marker,
            shuttle,
            racket_image_velocity_px_s: None,
        }
    }

    /// A forehand just before the hit, for benchmarks and snapshots without a world: the
    /// racket held out to the right with the grip towards the hand, its face turned towards
    /// the eyes, and a shuttle hanging beside it.
    pub fn sample_forehand() -> Self {
        let centre = DVec3::new(0.58, -0.45, 1.17);
        let grip = DVec3::new(0.40, -0.66, 0.98);
        let long = (centre - grip).normalize();
        let eyes = DVec3::new(0.08, 0.0, 1.54);
        // Face the eyes, turned a little towards the shuttle (+y).
        let towards = (eyes - centre).normalize() + DVec3::new(0.0, 0.3, 0.0);
        let normal = (towards - long * towards.dot(long)).normalize();
        let orientation =
            DQuat::from_mat3(&glam::DMat3::from_cols(long, normal.cross(long), normal));
        Self::new(
            centre,
            orientation,
            Shuttle::hanging(DVec3::new(0.64, -0.25, 1.22)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The marker's printed side must face where the string bed faces, with OpenCV's corner
    /// order, or the renderer would draw it mirrored and the detector would read another id.
    #[test]
    fn default_marker_faces_along_the_face_normal() {
        let q = DQuat::from_rotation_y(0.4) * DQuat::from_rotation_z(-0.7);
        let (racket, marker) = Racket::with_marker(DVec3::new(0.5, -0.4, 1.1), q, 3);
        assert!((marker.normal() - racket.normal()).length() < 1e-12);
        let side = (marker.corners[1] - marker.corners[0]).length();
        assert!((side - MARKER_SIDE_M).abs() < 1e-12);
        // Top edge (corners 0-1) is nearer the head than the bottom edge.
        let d_top = ((marker.corners[0] + marker.corners[1]) / 2.0 - racket.centre).length();
        let d_bottom = ((marker.corners[2] + marker.corners[3]) / 2.0 - racket.centre).length();
        assert!(d_top < d_bottom);
        assert!((racket.shaft[0] - racket.face_point(-HEAD_SEMI_AXES_M.x, 0.0)).length() < 1e-12);
    }
}
