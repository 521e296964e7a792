//! Export of the robot as a MuJoCo model (MJCF).
//!
//! The export lets the kinematic model be inspected in MuJoCo's viewer and checked by an
//! independent engine: bodies nest as the links do, each with its hinge (axis, range,
//! damping, stiffness), inertial and a capsule for the eye; every via point becomes a site
//! `<muscle>_<k>`, every muscle a spatial tendon with its name, pulled by a motor on that
//! tendon (gear -1: a positive control shortens it, as a tension does); the racket face
//! centre is the site `racket_face`. Spatial tendons through sites compute exactly the
//! via-point path length, so MuJoCo's tendon lengths equal [`crate::Kinematics`]'s.

use crate::robot::Robot;
use glam::DVec3;
use std::fmt::Write;

/// The MJCF document for `robot`.
pub fn export(robot: &Robot) -> String {
    let mut x = String::new();
    let _ = writeln!(x, "<mujoco model=\"{}\">", esc(&robot.name));
    x.push_str("  <compiler angle=\"radian\" autolimits=\"true\"/>\n");
    let _ = writeln!(
        x,
        "  <option timestep=\"0.001\" gravity=\"{}\"/>",
        v3(robot.gravity)
    );
    x.push_str("  <worldbody>\n");
    body(robot, 0, 2, &mut x);
    x.push_str("  </worldbody>\n  <tendon>\n");
    for m in &robot.muscles {
        let _ = writeln!(x, "    <spatial name=\"{}\" width=\"0.003\">", esc(&m.name));
        for k in 0..m.path.len() {
            let _ = writeln!(x, "      <site site=\"{}\"/>", site_name(&m.name, k));
        }
        x.push_str("    </spatial>\n");
    }
    x.push_str("  </tendon>\n  <actuator>\n");
    for m in &robot.muscles {
        let _ = writeln!(
            x,
            "    <motor name=\"{0}\" tendon=\"{0}\" gear=\"-1\" ctrlrange=\"0 {1}\"/>",
            esc(&m.name),
            m.t_max
        );
    }
    x.push_str("  </actuator>\n</mujoco>\n");
    x
}

fn body(robot: &Robot, li: usize, depth: usize, x: &mut String) {
    let link = &robot.links[li];
    let pad = " ".repeat(depth * 2);
    let pos = link
        .joint
        .map(|j| robot.joints[j].origin)
        .unwrap_or(DVec3::ZERO);
    let _ = writeln!(
        x,
        "{pad}<body name=\"{}\" pos=\"{}\">",
        esc(&link.name),
        v3(pos)
    );
    if let Some(ji) = link.joint {
        let j = &robot.joints[ji];
        let _ = writeln!(
            x,
            "{pad}  <joint name=\"{}\" type=\"hinge\" axis=\"{}\" range=\"{} {}\" damping=\"{}\" stiffness=\"{}\"/>",
            esc(&j.name),
            v3(j.axis),
            j.lower,
            j.upper,
            j.damping,
            j.stiffness
        );
    }
    let _ = writeln!(
        x,
        "{pad}  <inertial pos=\"{}\" mass=\"{}\" diaginertia=\"{}\"/>",
        v3(link.com),
        link.mass,
        v3(link.inertia)
    );
    // A capsule from this joint to each child's joint, for the viewer only.
    for child in robot.links.iter().filter(|c| c.parent == Some(li)) {
        if let Some(cj) = child.joint {
            let to = robot.joints[cj].origin;
            if to.length() > 1e-6 {
                let _ = writeln!(
                    x,
                    "{pad}  <geom type=\"capsule\" fromto=\"0 0 0 {}\" size=\"0.02\" contype=\"0\" conaffinity=\"0\" rgba=\"0.7 0.7 0.75 0.5\"/>",
                    v3(to)
                );
            }
        }
    }
    for m in &robot.muscles {
        for (k, p) in m.path.iter().enumerate().filter(|(_, p)| p.link == li) {
            let _ = writeln!(
                x,
                "{pad}  <site name=\"{}\" pos=\"{}\" size=\"0.004\"/>",
                site_name(&m.name, k),
                v3(p.pos)
            );
        }
    }
    let r = &robot.racket;
    if r.link == li {
        let _ = writeln!(
            x,
            "{pad}  <site name=\"racket_face\" pos=\"{}\" size=\"0.01\" rgba=\"1 0.3 0.3 1\"/>",
            v3(r.face_center)
        );
        let _ = writeln!(
            x,
            "{pad}  <site name=\"racket_marker\" pos=\"{}\" size=\"0.008\" rgba=\"0.1 0.1 0.1 1\"/>",
            v3(r.marker.center)
        );
        let _ = writeln!(
            x,
            "{pad}  <geom type=\"capsule\" fromto=\"{} {}\" size=\"0.008\" contype=\"0\" conaffinity=\"0\" rgba=\"0.2 0.2 0.8 1\"/>",
            v3(r.grip),
            v3(r.face_center - r.face_long_axis * r.face_semi_axes[0])
        );
    }
    for (ci, _) in robot
        .links
        .iter()
        .enumerate()
        .filter(|(_, c)| c.parent == Some(li))
    {
        body(robot, ci, depth + 1, x);
    }
    let _ = writeln!(x, "{pad}</body>");
}

/// Name of the site of via point `k` (0-based) of `muscle`.
pub fn site_name(muscle: &str, k: usize) -> String {
    format!("{}_{}", esc(muscle), k)
}

fn v3(v: DVec3) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
