//! The `controller-rt` binary rejects bad arguments with one stderr line and exit
//! code 2 (no panic). Also makes `cargo test --workspace` build the binary.

use std::process::Command;

fn run(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_controller-rt"))
        .args(args)
        .output()
        .expect("running controller-rt");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_arguments_exit_2_with_one_line() {
    for args in [&[][..], &["--mode", "bogus"][..], &["--no-such-flag"][..]] {
        let (code, stderr) = run(args);
        assert_eq!(code, Some(2), "{args:?}: stderr {stderr:?}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert_eq!(
            stderr.trim_end().lines().count(),
            1,
            "{args:?}: expected one line: {stderr:?}"
        );
        assert!(
            stderr.starts_with("controller-rt: "),
            "{args:?}: {stderr:?}"
        );
    }
}
