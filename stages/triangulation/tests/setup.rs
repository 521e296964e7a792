//! What `Triangulator::new` is built from: the calibration file and the racket geometry.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use glam::DVec3;
use myoflow_model::Kinematics;
use myoflow_triangulation::geometry::fit_rigid;
use myoflow_triangulation::{
    CalibrationError, RacketError, RacketGeometry, StereoCalibration, TriangulationError,
    Triangulator, TriangulatorParams,
};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "myoflow-triangulation-setup-{}-{name}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The stage's epipolar check (Sampson distance) passes true correspondences of the shipped
/// file's cameras. (That the file projects like the renderer's cameras needs no test any
/// more: both read it with `myoflow_camera_model`.)
#[test]
fn shipped_calibration_satisfies_the_stages_epipolar_check() {
    let rig = StereoCalibration::load(&calibration_file()).unwrap();
    let ours = rig.cameras();
    assert_eq!((rig.image_width, rig.image_height), (960, 540));
    let f = rig.fundamental();
    for p in [DVec3::new(0.6, -0.4, 1.2), DVec3::new(1.5, 0.3, 0.9)] {
        let (l, r) = (
            ours[0].project_undistorted(p).unwrap(),
            ours[1].project_undistorted(p).unwrap(),
        );
        assert!(myoflow_triangulation::geometry::sampson_px(&f, l, r) < 1e-9);
    }
}

fn write_edit(dir: &Path, name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(calibration_file()).unwrap();
    let path = dir.join(format!("{name}.yaml"));
    std::fs::write(&path, edit(text)).unwrap();
    path
}

#[test]
fn bad_calibration_files_name_the_file_and_node() {
    let dir = scratch("bad");
    let e = StereoCalibration::load(&dir.join("nope.yaml")).unwrap_err();
    assert!(matches!(e, CalibrationError::Open { .. }) && e.to_string().contains("nope.yaml"));

    let missing = write_edit(&dir, "missing", |t| {
        t.replace("T_base_left:", "T_elsewhere:")
    });
    let e = StereoCalibration::load(&missing).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(
            e,
            CalibrationError::MissingNode {
                node: "T_base_left",
                ..
            }
        ) && msg.contains("missing.yaml"),
        "{msg}"
    );

    let skewed = write_edit(&dir, "skewed", |t| {
        t.replacen(
            "data: [ 1., 0., 0., 0., 1., 0., 0., 0., 1. ]",
            "data: [ 1., 0.1, 0., 0., 1., 0., 0., 0., 1. ]",
            1,
        )
    });
    let e = StereoCalibration::load(&skewed).unwrap_err();
    assert!(
        matches!(e, CalibrationError::Invalid { node: "R", .. })
            && e.to_string().contains("rotation"),
        "{e}"
    );

    let short = write_edit(&dir, "short", |t| {
        t.replacen(
            "   rows: 1\n   cols: 5\n   dt: d\n   data: [ 0., 0., 0., 0., 0. ]",
            "   rows: 1\n   cols: 4\n   dt: d\n   data: [ 0., 0., 0., 0. ]",
            1,
        )
    });
    let e = StereoCalibration::load(&short).unwrap_err();
    assert!(
        matches!(e, CalibrationError::WrongShape { node: "D1", .. })
            && e.to_string().contains("1x4"),
        "{e}"
    );

    let e = Triangulator::from_files(
        &short,
        Path::new("robot.toml"),
        TriangulatorParams::default(),
    )
    .err()
    .unwrap();
    assert!(matches!(e, TriangulationError::Calibration(_)), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The face offset in the marker frame, applied to the marker's true pose, gives the
/// kinematic face centre at any pose (the geometry is rigid on the hand).
#[test]
fn face_offset_reproduces_the_kinematic_face_centre() {
    let robot = robot();
    let g = RacketGeometry::from_robot(&robot).unwrap();
    assert_eq!((g.marker_id, g.dictionary, g.marker_side_m), (7, 0, 0.05));
    assert!(
        (g.face_offset_marker.length() - 0.2157).abs() < 1e-3,
        "{:?}",
        g.face_offset_marker
    );
    let mut kin = Kinematics::new(&robot);
    for q in [
        vec![0.0; robot.dof()],
        Q_HIT.to_vec(),
        Q_HIT.map(|v| -0.5 * v).to_vec(),
    ] {
        kin.update(&robot, &q);
        let pose = fit_rigid(&g.corners_marker, &kin.marker_corners(&robot)).unwrap();
        let face = pose.apply(g.face_offset_marker);
        assert!((face - kin.racket_face_center(&robot)).length() < 1e-12);
    }
}

#[test]
fn bad_racket_descriptions_are_named() {
    let mut robot = robot();
    robot.racket.marker.dictionary = "DICT_4X4_51".into();
    let e = RacketGeometry::from_robot(&robot).unwrap_err();
    assert!(
        matches!(e, RacketError::UnknownDictionary { .. }) && e.to_string().contains("DICT_4X4_51")
    );
    robot.racket.marker.dictionary = "DICT_4X4_50".into();
    robot.racket.marker.id = 50;
    let e = RacketGeometry::from_robot(&robot).unwrap_err();
    assert!(e.to_string().contains("racket.marker.id 50"), "{e}");
    robot.racket.marker.id = 7;
    robot.racket.marker.normal = DVec3::new(1.0, 0.0, 0.0);
    let e = RacketGeometry::from_robot(&robot).unwrap_err();
    assert!(e.to_string().contains("perpendicular"), "{e}");
}

#[test]
fn bad_params_are_named() {
    let rig = StereoCalibration::load(&calibration_file()).unwrap();
    let g = RacketGeometry::from_robot(&robot()).unwrap();
    let e = Triangulator::new(
        &rig,
        &g,
        TriangulatorParams {
            epipolar_max_px: 0.0,
            ..TriangulatorParams::default()
        },
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("epipolar_max_px"), "{e}");
    let e = Triangulator::new(
        &rig,
        &g,
        TriangulatorParams {
            max_depth_m: 0.1,
            ..TriangulatorParams::default()
        },
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("max_depth_m"), "{e}");
}
