//! Losing the track and finding it again, on frames rendered by the fake cameras: the
//! racket slides out of the view and comes back, then the shuttle does; each return is
//! found by the whole-image search, counted once, and tracked in windows again.

mod common;

use common::*;
use glam::DVec3;
use myoflow_fakehw::camera::{Scene, Shuttle};
use myoflow_schema::Targets;
use myoflow_triangulation::{Search, Triangulator};

fn step(tri: &mut Triangulator, fx: &mut Fixture, scene: &Scene) -> Targets {
    let h = fx.render(scene);
    let mut out = Targets::default();
    tri.step(&h, &fx.left, &fx.right, &mut out).expect("step");
    out
}

/// The scene with the racket (head, shaft, marker) moved by `d`, m.
fn racket_moved(scene: &Scene, d: DVec3) -> Scene {
    let mut s = *scene;
    s.racket.centre += d;
    s.racket.shaft = s.racket.shaft.map(|p| p + d);
    s.marker.corners = s.marker.corners.map(|c| c + d);
    s
}

/// The racket leaves the view to the right, 5 cm per frame (~55 px), stays out, and comes
/// back at once to where it left from: found again (both images), counted as one
/// reacquisition per return, tracked in windows after it, and as accurate as before.
#[test]
fn a_marker_that_leaves_the_view_is_found_again_and_counted() {
    let mut fx = Fixture::new(21);
    let mut tri = fx.triangulator();
    let robot = fx.robot.clone();
    let (scene, face) = scene_at(&robot, &Q_HIT, CORK);
    let right = fx.calib.left_camera().rot_cam_base.row(0);
    let bound = 3.0 * depth_error_m(fx.calib.left_camera().depth(face), 0.5);

    let out = step(&mut tri, &mut fx, &scene);
    assert_eq!(out.racket.valid, 1);
    assert_eq!(
        tri.counts().marker_reacquisitions,
        0,
        "the first acquisition is not a reacquisition"
    );
    for round in 1..=2u64 {
        let mut out_of_view = 0;
        for k in 1..=14 {
            let out = step(
                &mut tri,
                &mut fx,
                &racket_moved(&scene, right * (0.05 * f64::from(k))),
            );
            // 0.7 m to the right is well outside both images (the view is ~0.9 m wide there).
            if k >= 12 {
                assert_eq!(
                    out.racket.detections, 0,
                    "round {round}, frame {k}: out of view"
                );
                assert_eq!(out.racket.valid, 0);
                out_of_view += 1;
            }
            assert_eq!(out.shuttle.valid, 1, "the cork stays tracked meanwhile");
        }
        assert_eq!(out_of_view, 3);
        assert_eq!(tri.counts().marker_reacquisitions, round - 1);

        let out = step(&mut tri, &mut fx, &scene);
        let r = *tri.last_report();
        assert_eq!(
            (out.racket.valid, out.racket.detections),
            (1, 2),
            "round {round}"
        );
        assert!(r.marker_reacquired, "round {round}");
        assert!(
            r.marker_search.contains(&Search::FullFrame),
            "found by the whole-image search: {:?}",
            r.marker_search
        );
        assert_eq!(tri.counts().marker_reacquisitions, round);
        let err = (position(&out, true) - face).length();
        assert!(err < bound, "round {round}: {:.1} mm off", err * 1e3);

        let out = step(&mut tri, &mut fx, &scene);
        let r = tri.last_report();
        assert_eq!(r.marker_search, [Search::Window; 2], "tracked again");
        assert!(!r.marker_reacquired);
        assert_eq!(out.racket.valid, 1);
        assert_eq!(tri.counts().marker_reacquisitions, round);
    }
    assert_eq!(tri.counts().shuttle_reacquisitions, 0);
}

/// The shuttle out of view for a few frames (as after a hit) and back: re-found in both
/// images, counted once, within the cork's bound.
#[test]
fn a_cork_that_leaves_the_view_is_found_again_and_counted() {
    let mut fx = Fixture::new(22);
    let mut tri = fx.triangulator();
    let robot = fx.robot.clone();
    let (scene, _) = scene_at(&robot, &Q_HIT, CORK);
    let mut gone = scene;
    // Behind the eyes: not drawn.
    gone.shuttle = Shuttle::hanging(DVec3::new(-1.0, CORK.y, CORK.z));
    assert_eq!(step(&mut tri, &mut fx, &scene).shuttle.valid, 1);
    for _ in 0..3 {
        let out = step(&mut tri, &mut fx, &gone);
        assert_eq!((out.shuttle.valid, out.shuttle.detections), (0, 0));
        assert_eq!(out.racket.valid, 1, "the racket stays tracked meanwhile");
    }
    assert_eq!(tri.counts().shuttle_reacquisitions, 0);
    let out = step(&mut tri, &mut fx, &scene);
    assert_eq!((out.shuttle.valid, out.shuttle.detections), (1, 2));
    assert!(tri.last_report().shuttle_reacquired);
    assert_eq!(tri.counts().shuttle_reacquisitions, 1);
    let bound = 2.0 * depth_error_m(fx.calib.left_camera().depth(CORK), 0.5);
    assert!((position(&out, false) - CORK).length() < bound);
    step(&mut tri, &mut fx, &scene);
    assert_eq!(tri.last_report().shuttle_search, [Search::Window; 2]);
    assert_eq!(tri.counts().shuttle_reacquisitions, 1);
    assert_eq!(tri.counts().marker_reacquisitions, 0);
}

/// A marker that comes back far smaller than it left (2 m away and turned 0.9 rad: its
/// smallest edge ~13 px, a quarter of that at the hit) is below what the downscaled
/// whole-image search decodes; the periodic full-resolution search still finds it within 16
/// searches (half a second; here on the 16th).
#[test]
fn a_marker_that_comes_back_much_smaller_is_found_by_the_full_resolution_search() {
    let mut fx = Fixture::new(23);
    let mut tri = fx.triangulator();
    let robot = fx.robot.clone();
    let (scene, _) = scene_at(&robot, &Q_HIT, CORK);
    assert_eq!(step(&mut tri, &mut fx, &scene).racket.detections, 2);
    let mut hidden = scene;
    hidden.marker.id = (scene.marker.id + 1) % 50;
    step(&mut tri, &mut fx, &hidden);

    let cam = fx.calib.left_camera();
    let (right, down, axis) = (
        cam.rot_cam_base.row(0),
        cam.rot_cam_base.row(1),
        cam.rot_cam_base.row(2),
    );
    let base = glam::DQuat::from_mat3(&glam::DMat3::from_cols(right, -down, -axis));
    let eyes = myoflow_fakehw::camera::KENGORO_EYE_MIDPOINT_M;
    let far = Scene::new(
        eyes + axis * 2.0 + right * 0.1 - down * 0.1,
        glam::DQuat::from_axis_angle(down, 0.9) * base,
        Shuttle::hanging(CORK),
    );
    let mut found_after = None;
    for k in 1..=16 {
        let out = step(&mut tri, &mut fx, &far);
        if out.racket.detections > 0 {
            found_after = Some(k);
            break;
        }
    }
    let k = found_after.expect("found within 16 whole-image searches");
    assert!(tri.last_report().marker_reacquired);
    assert_eq!(
        tri.counts().marker_reacquisitions,
        1,
        "found after {k} frames"
    );
}

/// A still scene where the marker is out of sight (another id in its place) for a while:
/// the lost search, which looks only at what changed since it last found nothing, still
/// finds the marker the first frame it shows (its bits change the image), counted once.
#[test]
fn a_marker_that_appears_in_a_still_scene_is_found_at_once() {
    let mut fx = Fixture::new(24);
    let mut tri = fx.triangulator();
    let robot = fx.robot.clone();
    let (scene, face) = scene_at(&robot, &Q_HIT, CORK);
    let bound = 3.0 * depth_error_m(fx.calib.left_camera().depth(face), 0.5);
    assert_eq!(step(&mut tri, &mut fx, &scene).racket.valid, 1);
    let mut hidden = scene;
    hidden.marker.id = (scene.marker.id + 1) % 50;
    for round in 1..=2u64 {
        // Long enough for both images to be searched and then found unchanged, past the
        // full-resolution tiles too.
        for k in 0..9 {
            let out = step(&mut tri, &mut fx, &hidden);
            assert_eq!(out.racket.detections, 0, "round {round}, frame {k}");
            assert_eq!(out.shuttle.valid, 1);
        }
        let out = step(&mut tri, &mut fx, &scene);
        let r = *tri.last_report();
        assert_eq!(
            (out.racket.valid, out.racket.detections),
            (1, 2),
            "round {round}"
        );
        assert!(r.marker_reacquired);
        assert!(r.marker_search.contains(&Search::FullFrame));
        assert_eq!(tri.counts().marker_reacquisitions, round);
        assert!((position(&out, true) - face).length() < bound);
    }
}
