//! Ground truth of the fake hardware at one instant, for tests, reports and the renderer.

use crate::camera::{Marker as SceneMarker, Racket as SceneRacket, Scene, Shuttle as SceneShuttle};
use crate::plant::Plant;
use crate::world::World;
use glam::{DMat3, DQuat, DVec2, DVec3};
use myoflow_model::{Kinematics, Robot};
use serde::Serialize;

/// What really happened, which nothing on the control path may read.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroundTruth {
    /// Simulated time, s.
    pub t: f64,
    /// True joint angles, rad.
    pub q: Vec<f64>,
    /// Racket face centre, base frame, m.
    pub racket_face: [f64; 3],
    /// Racket face normal (unit), base frame.
    pub racket_normal: [f64; 3],
    /// AR marker corners, base frame, m, OpenCV order.
    pub marker_corners_world: [[f64; 3]; 4],
    pub marker_id: u32,
    /// Shuttlecock cork centre, base frame, m.
    pub shuttle: [f64; 3],
    /// Shuttlecock velocity, base frame, m/s.
    pub shuttle_velocity: [f64; 3],
}

impl GroundTruth {
    /// Reads the truth off the plant (racket, on the true robot) and the world (shuttle).
    pub fn of(plant: &Plant, world: &World) -> Self {
        let robot = plant.true_robot();
        let kin = plant.kinematics();
        let (rot, face) = kin.racket_face_frame(robot);
        Self {
            t: plant.time_ns() as f64 * 1e-9,
            q: plant.q().to_vec(),
            racket_face: face.to_array(),
            racket_normal: rot.col(2).to_array(),
            marker_corners_world: kin.marker_corners(robot).map(|c| c.to_array()),
            marker_id: robot.racket.marker.id,
            shuttle: world.shuttle_position_m().to_array(),
            shuttle_velocity: world.shuttle_velocity_m_s().to_array(),
        }
    }

    /// Racket face rotation (columns: long axis, short axis, normal) of the plant now.
    pub fn face_rotation(plant: &Plant) -> DMat3 {
        plant.kinematics().racket_face_frame(plant.true_robot()).0
    }

    /// The scene the cameras see: the true robot's racket as the plant holds it, and the
    /// shuttle hanging or flying feathers-first-away.
    pub fn scene(plant: &Plant, world: &World) -> Scene {
        let v = world.shuttle_velocity_m_s();
        let axis = if v.length() > 0.5 {
            -v.normalize()
        } else {
            DVec3::Z
        };
        let shuttle = SceneShuttle {
            cork: world.shuttle_position_m(),
            axis,
        };
        scene_from_kinematics(plant.true_robot(), plant.kinematics(), shuttle)
    }
}

/// The scene the cameras see with `robot`'s racket where `kin` (updated to a pose of
/// `robot`) puts it: head and shaft from the racket geometry, and its marker. The one
/// construction the ground truth, the tests and the benchmarks share, so that the marker the
/// renderer draws is the one the description defines.
pub fn scene_from_kinematics(robot: &Robot, kin: &Kinematics, shuttle: SceneShuttle) -> Scene {
    let (rot, face) = kin.racket_face_frame(robot);
    let r = &robot.racket;
    let rim_bottom = face - rot.col(0) * r.face_semi_axes[0];
    Scene {
        racket: SceneRacket {
            centre: face,
            orientation: DQuat::from_mat3(&rot),
            semi_axes: DVec2::from_array(r.face_semi_axes),
            shaft: [rim_bottom, kin.racket_grip(robot)],
        },
        marker: SceneMarker {
            id: r.marker.id as i32,
            corners: kin.marker_corners(robot),
        },
        shuttle,
        racket_image_velocity_px_s: None,
    }
}
