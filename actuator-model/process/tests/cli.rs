//! Makes `cargo test --workspace` build the `actuator-model` binary the end-to-end
//! tests spawn (why: `clutch_hil_tests::assert_built_binary_refuses_an_unknown_flag`).

#[test]
fn the_binary_is_built() {
    clutch_hil_tests::assert_built_binary_refuses_an_unknown_flag(env!(
        "CARGO_BIN_EXE_actuator-model"
    ));
}
