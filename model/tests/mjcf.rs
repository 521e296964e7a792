//! The exported MJCF, read back by an independent forward kinematics over its XML, gives the
//! same tendon lengths and racket face position as the model.

mod common;

use common::{random_pose, rng, shipped};
use glam::{DMat3, DVec3};
use myoflow_model::{Kinematics, mjcf};
use std::collections::BTreeMap;

fn parse_v3(s: &str) -> DVec3 {
    let v: Vec<f64> = s.split_whitespace().map(|x| x.parse().unwrap()).collect();
    assert_eq!(v.len(), 3, "{s}");
    DVec3::new(v[0], v[1], v[2])
}

/// World positions of every site at joint angles `q_by_name`, walking the body tree the way
/// MuJoCo does for hinge joints with `pos` offsets and no body rotations.
fn site_positions(xml: &str, q_by_name: &BTreeMap<String, f64>) -> BTreeMap<String, DVec3> {
    let doc = roxmltree::Document::parse(xml).unwrap();
    let world = doc
        .descendants()
        .find(|n| n.has_tag_name("worldbody"))
        .unwrap();
    let mut out = BTreeMap::new();
    fn walk(
        node: roxmltree::Node,
        rot: DMat3,
        pos: DVec3,
        q: &BTreeMap<String, f64>,
        out: &mut BTreeMap<String, DVec3>,
    ) {
        for child in node.children().filter(|c| c.is_element()) {
            match child.tag_name().name() {
                "body" => {
                    let p = pos + rot * parse_v3(child.attribute("pos").unwrap_or("0 0 0"));
                    let mut r = rot;
                    for j in child.children().filter(|c| c.has_tag_name("joint")) {
                        assert_eq!(j.attribute("type"), Some("hinge"));
                        let axis = parse_v3(j.attribute("axis").unwrap()).normalize();
                        let angle = q[j.attribute("name").unwrap()];
                        r *= DMat3::from_axis_angle(axis, angle);
                    }
                    walk(child, r, p, q, out);
                }
                "site" => {
                    let p = pos + rot * parse_v3(child.attribute("pos").unwrap());
                    out.insert(child.attribute("name").unwrap().to_owned(), p);
                }
                _ => {}
            }
        }
    }
    walk(world, DMat3::IDENTITY, DVec3::ZERO, q_by_name, &mut out);
    out
}

#[test]
fn tendon_lengths_and_racket_site_match_the_model() {
    let robot = shipped();
    let xml = mjcf::export(&robot);
    let doc = roxmltree::Document::parse(&xml).unwrap();
    let tendons: Vec<(String, Vec<String>)> = doc
        .descendants()
        .filter(|n| n.has_tag_name("spatial"))
        .map(|t| {
            let sites = t
                .children()
                .filter(|c| c.has_tag_name("site"))
                .map(|s| s.attribute("site").unwrap().to_owned())
                .collect();
            (t.attribute("name").unwrap().to_owned(), sites)
        })
        .collect();
    assert_eq!(tendons.len(), robot.muscle_count());
    let ranges: BTreeMap<&str, (f64, f64)> = doc
        .descendants()
        .filter(|n| n.has_tag_name("joint"))
        .map(|j| {
            let r: Vec<f64> = j
                .attribute("range")
                .unwrap()
                .split_whitespace()
                .map(|v| v.parse().unwrap())
                .collect();
            (j.attribute("name").unwrap(), (r[0], r[1]))
        })
        .collect();
    for j in &robot.joints {
        assert_eq!(ranges[j.name.as_str()], (j.lower, j.upper));
    }
    let mut kin = Kinematics::new(&robot);
    let mut lengths = vec![0.0; robot.muscle_count()];
    let mut rng = rng(11);
    for _ in 0..20 {
        let q = random_pose(&robot, &mut rng);
        let by_name = robot
            .joint_names()
            .map(str::to_owned)
            .zip(q.iter().copied())
            .collect();
        let sites = site_positions(&xml, &by_name);
        kin.update(&robot, &q);
        kin.muscle_lengths(&robot, &mut lengths);
        for (i, (name, path)) in tendons.iter().enumerate() {
            assert_eq!(name, &robot.muscles[i].name);
            let l: f64 = path
                .windows(2)
                .map(|w| (sites[&w[1]] - sites[&w[0]]).length())
                .sum();
            assert!(
                (l - lengths[i]).abs() < 1e-12,
                "{name}: {l} vs {}",
                lengths[i]
            );
        }
        let face = kin.racket_face_center(&robot);
        assert!((sites["racket_face"] - face).length() < 1e-12);
    }
}
