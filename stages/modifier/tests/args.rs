//! The modifier's command line: `--agonist-joints` with helper joints and their costs,
//! `--antagonist-slack-shortening`, and the flags of the antagonist law that does not run.

mod common;

use clap::Parser;
use myoflow_modifier::Args;

fn params(joints: &str) -> Result<myoflow_modifier::ModifierParams, String> {
    with(&["--agonist-joints", joints])
}

/// The parameters of the modifier's required arguments plus `extra`.
fn with(extra: &[&str]) -> Result<myoflow_modifier::ModifierParams, String> {
    let mut argv = vec![
        "myoflow-modifier",
        "--robot",
        "r.toml",
        "--motion",
        "m.toml",
    ];
    argv.extend_from_slice(extra);
    Args::try_parse_from(argv)
        .map_err(|e| e.to_string())?
        .params(&common::robot())
        .map_err(|e| e.to_string())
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
fn slack_shortening_role_edges_and_torque_neutral_are_on_unless_switched_off() {
    let parse = |extra: &[&str]| with(extra).unwrap();
    let law = |p: myoflow_modifier::ModifierParams| p.antagonist.law.internal_force().copied();
    let default = law(parse(&[])).unwrap();
    assert!(default.slack_shortening && default.role_edges && default.torque_neutral);
    let off = law(parse(&["--antagonist-slack-shortening", "false"]));
    let off = off.expect("only the slack part is switched, not the law");
    assert!(!off.slack_shortening && off.role_edges && off.torque_neutral);
    let off = law(parse(&["--antagonist-role-edges", "false"])).unwrap();
    assert!(off.slack_shortening && !off.role_edges && off.torque_neutral);
    let off = law(parse(&["--antagonist-torque-neutral", "false"])).unwrap();
    assert!(off.slack_shortening && off.role_edges && !off.torque_neutral);
    assert_eq!(default.torque_neutral_passes, 2);
    let once = law(parse(&["--antagonist-torque-neutral-passes", "1"])).unwrap();
    assert!(once.torque_neutral && once.torque_neutral_passes == 1);
    let none = with(&["--antagonist-torque-neutral-passes", "0"]).unwrap_err();
    assert!(
        none.contains("--antagonist-torque-neutral-passes"),
        "{none}"
    );
    assert_eq!(default.pose_spread_rad, 0.0);
    let guarded = law(parse(&["--antagonist-pose-spread-rad", "0.1"])).unwrap();
    assert!(guarded.pose_spread_rad == 0.1 && guarded.torque_neutral_passes == 2);
}

#[test]
fn a_flag_of_the_law_that_does_not_run_is_refused() {
    let params = with;
    // The role-gated law's switches under the default internal-force law.
    for flag in ["--antagonist-pose-hold", "--antagonist-need-threshold"] {
        let err = params(&[flag, "false"]).unwrap_err();
        assert!(err.contains(flag) && err.contains("role-gated"), "{err}");
        let gated = params(&["--antagonist-internal-force", "false", flag, "false"]).unwrap();
        assert!(gated.antagonist.law.role_gated().is_some());
    }
    // And the internal-force law's under the role-gated one.
    for (flag, value) in [
        ("--antagonist-slack-shortening", "false"),
        ("--antagonist-internal-weight", "3"),
        ("--antagonist-role-edges", "false"),
        ("--antagonist-torque-neutral", "false"),
        ("--antagonist-torque-neutral-passes", "1"),
        ("--antagonist-pose-spread-rad", "0.2"),
    ] {
        let err = params(&["--antagonist-internal-force", "false", flag, value]).unwrap_err();
        assert!(
            err.contains(flag) && err.contains("internal-force law"),
            "{err}"
        );
        assert!(params(&[flag, value]).is_ok());
    }
    // Both laws' common flags are free.
    assert!(
        params(&[
            "--antagonist-internal-force",
            "false",
            "--antagonist-hold-edges",
            "false"
        ])
        .is_ok()
    );
    assert!(params(&["--antagonist-hold-edges", "false"]).is_ok());
}
