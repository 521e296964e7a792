//! An error and its causes on one line, each said once.
//!
//! Many errors put their cause into their own message *and* expose it as their `source()`,
//! so that a plain `{}` is complete wherever it is printed (the stage binaries, logs);
//! anyhow's `{:#}` then prints that cause twice ("x: cannot read: No such file…: No such
//! file…"). The orchestrator prints errors through [`one_line`] instead.

/// `message: cause: cause's cause`, leaving out each cause that the text before it already
/// ends with.
pub fn one_line(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.ends_with(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::one_line;
    use anyhow::Context;

    #[derive(Debug, thiserror::Error)]
    #[error("robot.toml: cannot read: {source}")]
    struct Repeats {
        source: std::io::Error,
    }

    fn not_found() -> std::io::Error {
        std::io::Error::new(std::io::ErrorKind::NotFound, "no such file")
    }

    #[test]
    fn a_cause_the_message_already_names_is_said_once() {
        let e = anyhow::Error::new(Repeats {
            source: not_found(),
        });
        assert_eq!(
            format!("{e:#}"),
            "robot.toml: cannot read: no such file: no such file"
        );
        assert_eq!(one_line(&e), "robot.toml: cannot read: no such file");
    }

    #[test]
    fn causes_not_in_the_message_are_all_kept_in_order() {
        let e = Err::<(), _>(not_found())
            .context("loading the robot")
            .context("starting the converter")
            .unwrap_err();
        assert_eq!(
            one_line(&e),
            "starting the converter: loading the robot: no such file"
        );
    }
}
