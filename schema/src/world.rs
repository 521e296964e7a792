//! Ground truth of the fake world, for the fake camera only.

use crate::{Header, MAX_JOINTS};
use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// State of the simulated world (fake hardware -> fake camera). Nothing on the control
/// path may read it: the controller must see the world only through the cameras.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("myoflow::WorldState@v2")]
pub struct WorldState {
    pub header: Header,
    /// Simulated time, ns since the start of the run.
    pub sim_time_ns: u64,
    /// Number of valid entries in `joint_angles_rad`.
    pub joint_count: u32,
    /// Non-zero once the racket has hit the shuttle in the current trial.
    pub hit: u32,
    /// AR marker id on the racket.
    pub marker_id: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// True joint angles of the plant, rad.
    pub joint_angles_rad: [f64; MAX_JOINTS],
    /// Racket face centre in the base frame, m.
    pub racket_face_m: [f64; 3],
    /// Racket face orientation as a unit quaternion (x, y, z, w), face frame to base frame;
    /// the face frame's z axis is the face normal.
    pub racket_face_quat: [f64; 4],
    /// Racket grip point (end of the shaft) in the base frame, m.
    pub racket_grip_m: [f64; 3],
    /// AR marker corners in the base frame, m, in OpenCV's order (top-left, top-right,
    /// bottom-right, bottom-left as seen looking at the marker).
    pub marker_corners_m: [[f64; 3]; 4],
    /// Shuttlecock cork centre in the base frame, m.
    pub shuttle_m: [f64; 3],
    /// Shuttlecock velocity in the base frame, m/s.
    pub shuttle_velocity_mps: [f64; 3],
}
