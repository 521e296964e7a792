//! The racket as vision needs it: which marker to look for, its size, and where the face
//! centre sits relative to it, all taken from the robot description.

use glam::{DMat3, DVec3};
use myoflow_model::Robot;

/// Why the description's racket cannot be tracked.
#[derive(Debug, thiserror::Error)]
pub enum RacketError {
    #[error(
        "robot `{robot}`: racket.marker.dictionary `{name}` is not an OpenCV predefined ArUco dictionary (expected e.g. DICT_4X4_50)"
    )]
    UnknownDictionary { robot: String, name: String },
    #[error("robot `{robot}`: racket.marker.id {id} is not in {dictionary} (ids 0..{size})")]
    IdOutOfRange {
        robot: String,
        id: u32,
        dictionary: String,
        size: u32,
    },
    #[error("robot `{robot}`: racket.marker.{item} is invalid: {reason}")]
    Invalid {
        robot: String,
        item: &'static str,
        reason: String,
    },
}

/// OpenCV's predefined dictionaries (`cv::aruco::PREDEFINED_DICTIONARY_NAME` order) with
/// their number of markers.
const DICTIONARIES: [(&str, u32); 21] = [
    ("DICT_4X4_50", 50),
    ("DICT_4X4_100", 100),
    ("DICT_4X4_250", 250),
    ("DICT_4X4_1000", 1000),
    ("DICT_5X5_50", 50),
    ("DICT_5X5_100", 100),
    ("DICT_5X5_250", 250),
    ("DICT_5X5_1000", 1000),
    ("DICT_6X6_50", 50),
    ("DICT_6X6_100", 100),
    ("DICT_6X6_250", 250),
    ("DICT_6X6_1000", 1000),
    ("DICT_7X7_50", 50),
    ("DICT_7X7_100", 100),
    ("DICT_7X7_250", 250),
    ("DICT_7X7_1000", 1000),
    ("DICT_ARUCO_ORIGINAL", 1024),
    ("DICT_APRILTAG_16h5", 30),
    ("DICT_APRILTAG_25h9", 35),
    ("DICT_APRILTAG_36h10", 2320),
    ("DICT_APRILTAG_36h11", 587),
];

/// Marker and face geometry, fixed at start-up.
#[derive(Debug, Clone, PartialEq)]
pub struct RacketGeometry {
    /// Dictionary name as the description spells it.
    pub dictionary_name: String,
    /// Index into OpenCV's predefined dictionaries (`getPredefinedDictionary(int)`).
    pub dictionary: i32,
    /// Marker id to look for; every other marker is ignored.
    pub marker_id: i32,
    /// Side of the black square, m.
    pub marker_side_m: f64,
    /// The four corners in the marker frame (x right, y up in the marker image, z out of the
    /// printed side; origin at the square's centre), OpenCV's order, m.
    pub corners_marker: [DVec3; 4],
    /// Face centre in the marker frame, m: the lever from the marker to what the modifier
    /// needs, computed once so that a frame costs one rotation.
    pub face_offset_marker: DVec3,
}

impl RacketGeometry {
    /// Reads the marker and the face centre off the description (both in the hand frame).
    pub fn from_robot(robot: &Robot) -> Result<Self, RacketError> {
        let m = &robot.racket.marker;
        let invalid = |item: &'static str, reason: String| RacketError::Invalid {
            robot: robot.name.clone(),
            item,
            reason,
        };
        let (index, size) = DICTIONARIES
            .iter()
            .enumerate()
            .find(|(_, (name, _))| *name == m.dictionary)
            .map(|(i, (_, n))| (i as i32, *n))
            .ok_or_else(|| RacketError::UnknownDictionary {
                robot: robot.name.clone(),
                name: m.dictionary.clone(),
            })?;
        if m.id >= size {
            return Err(RacketError::IdOutOfRange {
                robot: robot.name.clone(),
                id: m.id,
                dictionary: m.dictionary.clone(),
                size,
            });
        }
        if !(m.size.is_finite() && m.size > 0.0) {
            return Err(invalid(
                "size",
                format!("must be a positive side length in m, got {}", m.size),
            ));
        }
        let (x, n) = (m.x_axis, m.normal);
        if (x.length() - 1.0).abs() > 1e-6 || (n.length() - 1.0).abs() > 1e-6 {
            return Err(invalid(
                "x_axis",
                format!("x_axis {x:?} and normal {n:?} must be unit vectors"),
            ));
        }
        if x.dot(n).abs() > 1e-6 {
            return Err(invalid(
                "normal",
                format!("normal {n:?} must be perpendicular to x_axis {x:?}"),
            ));
        }
        // Columns: the marker axes in the hand frame; its transpose takes hand-frame
        // differences into the marker frame.
        let marker_in_hand = DMat3::from_cols(x, m.y_axis(), n);
        let face_offset_marker = marker_in_hand.transpose() * (robot.racket.face_center - m.center);
        let h = m.size / 2.0;
        Ok(Self {
            dictionary_name: m.dictionary.clone(),
            dictionary: index,
            marker_id: m.id as i32,
            marker_side_m: m.size,
            corners_marker: [
                DVec3::new(-h, h, 0.0),
                DVec3::new(h, h, 0.0),
                DVec3::new(h, -h, 0.0),
                DVec3::new(-h, -h, 0.0),
            ],
            face_offset_marker,
        })
    }
}
