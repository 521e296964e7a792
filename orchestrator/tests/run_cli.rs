//! `myoflow run` refuses bad pipeline files before starting anything.

use std::process::Command;

fn run_with(text: &str, tag: &str) -> (Option<i32>, String) {
    let dir = std::env::temp_dir().join(format!("myoflow-runcli-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("p.toml");
    std::fs::write(&file, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_myoflow"))
        .args(["run", file.to_str().unwrap(), "--duration", "1"])
        .output()
        .unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const HEAD: &str = "[pipeline]\nname = \"t\"\nnamespace = \"runcli\"\n";

#[test]
fn duplicate_stages_unknown_fields_and_missing_binaries_are_input_errors() {
    let (code, err) = run_with(
        &format!(
            "{HEAD}[[stage]]\nname = \"a\"\nbinary = \"x\"\n[[stage]]\nname = \"a\"\nbinary = \"y\"\n"
        ),
        "dup",
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("p.toml") && err.contains("stage 'a'") && err.contains("duplicate"),
        "{err}"
    );

    let (code, err) = run_with(
        &format!("{HEAD}[[stage]]\nname = \"a\"\nbinary = \"x\"\nargz = []\n"),
        "field",
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("line 7") && err.contains("argz"), "{err}");

    let (code, err) = run_with(
        &format!("{HEAD}[[stage]]\nname = \"a\"\nbinary = \"/nonexistent/stage\"\n"),
        "bin",
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("/nonexistent/stage") && err.contains("does not exist"),
        "{err}"
    );

    let (code, err) = run_with(
        "[pipeline]\nname = \"t\"\nnamespace = \"bad/ns\"\n[[stage]]\nname = \"a\"\nbinary = \"x\"\n",
        "ns",
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("pipeline.namespace"), "{err}");
}
