//! The modifier's command line: `--agonist-joints` with helper joints and their costs,
//! `--antagonist-slack-shortening`.

mod common;

use clap::Parser;
use myoflow_modifier::Args;

fn params(joints: &str) -> Result<myoflow_modifier::ModifierParams, String> {
    let args = Args::try_parse_from([
        "myoflow-modifier",
        "--robot",
        "r.toml",
        "--motion",
        "m.toml",
        "--agonist-joints",
        joints,
    ])
    .map_err(|e| e.to_string())?;
    args.params(&common::robot()).map_err(|e| e.to_string())
}

fn index(name: &str) -> usize {
    let robot = common::robot();
    robot.joints.iter().position(|j| j.name == name).unwrap()
}

#[test]
fn a_helper_joint_takes_its_cost_and_the_others_none() {
    let p = params("shoulder_flexion,elbow_flexion,shoulder_abduction:0.3").unwrap();
    assert_eq!(
        p.agonist.joints,
        vec![
            index("shoulder_flexion"),
            index("elbow_flexion"),
            index("shoulder_abduction")
        ]
    );
    assert_eq!(p.agonist.damping_m_per_rad, vec![0.0, 0.0, 0.3]);
    // Without costs the paper's pseudo-inverse: no damping at all.
    let p = params("shoulder_flexion,elbow_flexion").unwrap();
    assert!(p.agonist.damping_m_per_rad.is_empty());
}

#[test]
fn a_bad_cost_or_joint_is_named() {
    let e = params("elbow_flexion:x").unwrap_err();
    assert!(
        e.contains("elbow_flexion:x") && e.contains("not a number"),
        "{e}"
    );
    let e = params("elbow_flexion:-0.1").unwrap_err();
    assert!(e.contains(">= 0"), "{e}");
    let e = params("elbow:0.1").unwrap_err();
    assert!(e.contains("no joint 'elbow'"), "{e}");
}

#[test]
fn slack_shortening_is_on_unless_switched_off() {
    let parse = |extra: &[&str]| {
        let mut argv = vec![
            "myoflow-modifier",
            "--robot",
            "r.toml",
            "--motion",
            "m.toml",
        ];
        argv.extend_from_slice(extra);
        Args::try_parse_from(argv)
            .unwrap()
            .params(&common::robot())
            .unwrap()
    };
    assert!(parse(&[]).antagonist.slack_shortening);
    let off = parse(&["--antagonist-slack-shortening", "false"]);
    assert!(!off.antagonist.slack_shortening);
    assert!(
        off.antagonist.internal_force,
        "only the slack part is switched"
    );
}
