//! A `rig search` candidate allocates nothing per plant tick (issue 21):
//! with the counting allocator installed, one candidate of a 10 s tip-in
//! makes as many allocation calls as one of a 7 s tip-in, within a small
//! constant — 3000 more plant ticks, no more allocations for them (buffers
//! are sized from the run's length before the loop; the summary and the
//! verdict allocate once per run).

use rig_tools::search::load;

#[global_allocator]
static ALLOC: hil_core::alloc_count::CountingAllocator = hil_core::alloc_count::CountingAllocator;

fn allocations_of_one_candidate(duration_s: f64) -> u64 {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.toml");
    std::fs::write(
        &path,
        format!(
            "[drive]\ngear = 2\nduration_s = {duration_s:?}\nengine_torque = [[6.0, 10.0], [6.1, 90.0]]\n\
             [controller]\nname = \"linear\"\n[expect]\naccel_p2p_first_mps2 = \"< 0.6\"\n\
             [search]\n\"links.controller_actuator.delay_ms\" = \"0..20\"\n"
        ),
    )
    .unwrap();
    let (target, _) = load(&path.display().to_string(), None, &[]).unwrap();
    let sets = ["links.controller_actuator.delay_ms=5.0".to_string()];
    target.evaluate(&sets); // warm-up: lazily initialised statics
    let before = hil_core::alloc_count::thread_allocations();
    let ev = target.evaluate(&sets);
    let n = hil_core::alloc_count::thread_allocations() - before;
    assert!(ev.error.is_none(), "{ev:?}");
    n
}

#[test]
fn a_candidate_allocates_nothing_per_plant_tick() {
    let short = allocations_of_one_candidate(7.0);
    let long = allocations_of_one_candidate(10.0);
    println!("allocation calls per candidate: 7 s run {short}, 10 s run {long}");
    assert!(short > 0, "the counting allocator is installed");
    // 3000 more plant ticks (and 300 more ECU steps): a per-tick allocation
    // would add thousands.
    assert!(
        long.abs_diff(short) < 100,
        "7 s: {short}, 10 s: {long} allocation calls"
    );
}
