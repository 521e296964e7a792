//! Every kind of bad description file gives a clear error naming the file, item and problem.

mod common;

use common::shipped_path;
use myoflow_model::{DescriptionError, Robot};
use std::path::Path;

fn shipped_text() -> String {
    std::fs::read_to_string(shipped_path()).unwrap()
}

/// Loads `text` as if it were `bad.toml` and returns the error message.
fn error_of(text: &str) -> String {
    match Robot::from_toml_str(text, Path::new("bad.toml")) {
        Ok(_) => panic!("the bad description was accepted"),
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.starts_with("bad.toml: "),
                "message does not name the file: {msg}"
            );
            msg
        }
    }
}

fn replace_once(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "fixture text {from:?} not found");
    text.replacen(from, to, 1)
}

#[test]
fn the_shipped_file_is_valid() {
    Robot::from_toml_str(&shipped_text(), Path::new("ok.toml")).unwrap();
}

#[test]
fn unknown_link_in_a_via_point() {
    let t = replace_once(
        &shipped_text(),
        "{ link = \"ulna\", pos",
        "{ link = \"ulnar\", pos",
    );
    let m = error_of(&t);
    assert!(
        m.contains("muscle '") && m.contains("unknown link 'ulnar'"),
        "{m}"
    );
}

#[test]
fn unknown_parent_link() {
    let t = replace_once(
        &shipped_text(),
        "parent = \"upper_arm\"",
        "parent = \"humerus\"",
    );
    let m = error_of(&t);
    assert!(
        m.contains("link 'ulna'") && m.contains("unknown parent link 'humerus'"),
        "{m}"
    );
}

#[test]
fn muscle_with_one_via_point() {
    let t = shipped_text();
    let start = t.find("name = \"brachialis\"").unwrap();
    let path = start + t[start..].find("path = [").unwrap();
    let first_end = path + t[path..].find("},").unwrap() + 2;
    let close = first_end + t[first_end..].find("\n]").unwrap();
    let t = format!("{}{}", &t[..first_end], &t[close..]);
    let m = error_of(&t);
    assert!(
        m.contains("muscle 'brachialis'") && m.contains("at least two via points"),
        "{m}"
    );
}

#[test]
fn nan_and_infinite_numbers() {
    let text = shipped_text();
    let start = text.find("\nk = ").expect("a muscle gain") + 1;
    let end = start + text[start..].find('\n').unwrap();
    let t = format!("{}k = nan{}", &text[..start], &text[end..]);
    let m = error_of(&t);
    assert!(
        m.contains("muscle '") && m.contains("k must be finite"),
        "{m}"
    );
    let t = replace_once(
        &shipped_text(),
        "origin = [0, 0, -0.27]",
        "origin = [0, 0, -inf]",
    );
    let m = error_of(&t);
    assert!(
        m.contains("joint 'elbow_flexion'") && m.contains("origin must be finite"),
        "{m}"
    );
}

#[test]
fn duplicate_names() {
    let t = replace_once(
        &shipped_text(),
        "name = \"brachialis\"",
        "name = \"biceps\"",
    );
    let m = error_of(&t);
    assert!(
        m.contains("muscle 'biceps'") && m.contains("duplicate muscle name"),
        "{m}"
    );
    let t = replace_once(&shipped_text(), "name = \"ulna\"", "name = \"upper_arm\"");
    let m = error_of(&t);
    assert!(
        m.contains("link 'upper_arm'") && m.contains("duplicate link name"),
        "{m}"
    );
    let t = replace_once(
        &shipped_text(),
        "name = \"wrist_flexion\"",
        "name = \"elbow_flexion\"",
    );
    let m = error_of(&t);
    assert!(m.contains("duplicate joint name"), "{m}");
}

#[test]
fn inverted_limits() {
    let t = replace_once(
        &shipped_text(),
        "lower = 0.0\nupper = 2.1",
        "lower = 2.1\nupper = 0.0",
    );
    let m = error_of(&t);
    assert!(
        m.contains("joint 'elbow_flexion'") && m.contains("inverted limits"),
        "{m}"
    );
}

#[test]
fn more_muscles_than_the_schema_carries() {
    let t = shipped_text();
    let start = t.find("[[muscle]]").unwrap();
    let end = t.find("# The racket").unwrap();
    let block = &t[start..end];
    let mut extra = String::new();
    for n in 0..4 {
        extra.push_str(&block.replace("name = \"", &format!("name = \"copy{n}_")));
    }
    let t = format!("{}{}{}", &t[..end], extra, &t[end..]);
    let m = error_of(&t);
    assert!(m.contains("MAX_MUSCLES = 32"), "{m}");
}

#[test]
fn more_joints_than_the_schema_carries() {
    let t = shipped_text();
    let racket = t.find("[[muscle]]").unwrap();
    let mut extra = String::new();
    let mut parent = "hand".to_owned();
    for n in 0..4 {
        extra.push_str(&format!(
            "[[link]]\nname = \"extra{n}\"\nparent = \"{parent}\"\nmass = 0.1\ninertia = [1e-4, 1e-4, 1e-4]\n[link.joint]\nname = \"extra_joint{n}\"\norigin = [0, 0, -0.01]\naxis = [1, 0, 0]\nlower = -1\nupper = 1\n\n"
        ));
        parent = format!("extra{n}");
    }
    let t = format!("{}{}{}", &t[..racket], extra, &t[racket..]);
    let m = error_of(&t);
    assert!(m.contains("MAX_JOINTS = 16"), "{m}");
}

#[test]
fn syntax_errors_and_unknown_fields_give_the_line() {
    let t = replace_once(&shipped_text(), "t_max = 300.0", "t_maximum = 300.0");
    let m = error_of(&t);
    assert!(m.contains("line ") && m.contains("t_maximum"), "{m}");
    let m = error_of("[robot\nname = 1");
    assert!(m.contains("line 1"), "{m}");
}

#[test]
fn a_missing_file_names_the_file() {
    let e = Robot::load("/nonexistent/robot.toml").unwrap_err();
    assert!(matches!(e, DescriptionError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/robot.toml"), "{e}");
}
