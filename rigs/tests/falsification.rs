//! The falsification benchmark's requirements (`rigs/falsification/`,
//! issue 33): every file is a valid search target that holds unperturbed,
//! and CL8, the one that holds, is proven to: its space is finite (every
//! knob on its grid) and in-process runs are deterministic, so running
//! every point is a proof.

use std::path::PathBuf;

use rig_tools::search::explore::{evaluate_all, Point};
use rig_tools::search::load;
use rig_tools::search::space::{Domain, KnobValue};

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("falsification")
}

fn requirement(name: &str) -> String {
    dir().join(format!("{name}.toml")).display().to_string()
}

#[test]
fn every_requirement_loads_and_holds_unperturbed() {
    let mut names: Vec<String> = std::fs::read_dir(dir())
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            (p.extension()? == "toml")
                .then(|| p.file_stem().unwrap().to_string_lossy().into_owned())
        })
        .collect();
    names.sort();
    assert!(
        names.len() >= 6 && names.len() <= 10,
        "six to ten requirements: {names:?}"
    );
    for name in &names {
        assert!(name.starts_with("CL"), "named like ARCH's AT1..: {name}");
        let (target, space) = load(&requirement(name), None, &[]).unwrap();
        assert!(!space.knobs.is_empty(), "{name}: a [search] space");
        let nominal = target.evaluate(&[]);
        assert!(
            nominal.error.is_none() && !nominal.fails,
            "{name}: {nominal:?}"
        );
    }
}

/// Every point of a finite space, as grid values per knob.
fn grid(domain: &Domain) -> Vec<KnobValue> {
    match domain {
        Domain::Float { lo, hi, step } => {
            let n = ((hi - lo) / step).round() as usize;
            (0..=n)
                .map(|i| KnobValue::Float(lo + i as f64 * step))
                .collect()
        }
        other => panic!("CL8's knobs are all floats on a grid, got {other:?}"),
    }
}

#[test]
fn cl8_holds_at_every_point_of_its_space() {
    let (target, space) = load(&requirement("CL8"), None, &[]).unwrap();
    let axes: Vec<Vec<KnobValue>> = space.knobs.iter().map(|k| grid(&k.domain)).collect();
    let mut points = vec![Point::default()];
    for (i, values) in axes.iter().enumerate() {
        points = points
            .iter()
            .flat_map(|p| values.iter().map(move |v| p.with(i, Some(v.clone()))))
            .collect();
    }
    assert_eq!(points.len(), 625, "5 x 5 x 5 x 5 grid points");
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let evals = evaluate_all(&target, &space.knobs, &points, jobs);
    let failing: Vec<_> = points
        .iter()
        .zip(&evals)
        .filter(|(_, e)| e.fails || e.error.is_some())
        .map(|(p, e)| (p.sets(&space.knobs), e.clone()))
        .collect();
    assert!(failing.is_empty(), "CL8 fails at {failing:?}");
    let closest = evals.iter().map(|e| e.margin).fold(f64::INFINITY, f64::min);
    // The bound is 0.01 m/s²; the normalised margin is in its units.
    println!(
        "CL8: {} points, closest margin {:.4} m/s²",
        points.len(),
        closest * 0.01
    );
    assert!(closest > 0.3, "closest normalised margin {closest}");
}
