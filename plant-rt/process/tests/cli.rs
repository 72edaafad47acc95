//! Makes `cargo test --workspace` build the `plant-rt` binary that the
//! end-to-end tests (tests/) spawn: cargo builds a package's binaries only for
//! that package's own integration tests, and a stale binary left in the target
//! dir would otherwise be tested instead. The argument checks themselves are
//! tests/tests/e2e.rs `process_binaries_reject_bad_arguments`.

#[test]
fn the_binary_is_built_and_refuses_an_unknown_flag() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_plant-rt"))
        .arg("--no-such-flag")
        .output()
        .expect("running plant-rt");
    assert_eq!(out.status.code(), Some(2), "{out:?}");
}
