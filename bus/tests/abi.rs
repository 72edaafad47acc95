//! The C header `bus/include/clutch_hil_bus.h` is the bus ABI for C/C++
//! peers. This test compiles it with the system C compiler and compares, for
//! every payload, the size, the alignment and every field's name, order,
//! offset and size with the Rust types of `hil_core::msg`; it also checks the
//! ABI version and the iceoryx2 type names the header declares.

use std::collections::BTreeMap;
use std::mem::{align_of, offset_of, size_of};
use std::path::{Path, PathBuf};
use std::process::Command;

use hil_core::msg::{self, ABI_VERSION, TYPE_NAMES};

#[derive(Debug, Clone, PartialEq)]
struct Layout {
    size: usize,
    align: usize,
    /// (name, offset, size) in declaration order.
    fields: Vec<(String, usize, usize)>,
}

fn field_size<T, F>(_: fn(&T) -> &F) -> usize {
    size_of::<F>()
}

macro_rules! rust_layout {
    ($t:ty, $c:literal, [$($f:ident),* $(,)?]) => {
        (
            $c.to_string(),
            Layout {
                size: size_of::<$t>(),
                align: align_of::<$t>(),
                fields: vec![$((stringify!($f).to_string(), offset_of!($t, $f), field_size(|x: &$t| &x.$f))),*],
            },
        )
    };
}

/// Every payload with every field, in declaration order.
fn rust_layouts() -> BTreeMap<String, Layout> {
    use msg::*;
    BTreeMap::from([
        rust_layout!(
            Header,
            "clutch_hil_header",
            [
                abi_version,
                seq,
                session_id,
                tick,
                sim_time_ns,
                plant_stamp_ns,
                sent_ns
            ]
        ),
        rust_layout!(
            Sensors,
            "clutch_hil_sensors",
            [
                header,
                engine_speed_rad_s,
                wheel_speed_rad_s,
                vehicle_speed_mps,
                engine_torque_demand_nm,
                engine_torque_nm,
                road_gradient_rad,
                gear,
                _pad
            ]
        ),
        rust_layout!(
            PlantState,
            "clutch_hil_plant_state",
            [
                header,
                engine_torque_nm,
                engine_speed_rad_s,
                clutch_disc_speed_rad_s,
                clutch_slip_speed_rad_s,
                clutch_friction_torque_nm,
                clutch_capacity_nm,
                clamp_force_n,
                damper_twist_rad,
                damper_torque_nm,
                transmission_speed_rad_s,
                shaft_twist_rad,
                shaft_torque_nm,
                wheel_speed_rad_s,
                tire_slip,
                tire_force_n,
                vehicle_speed_mps,
                vehicle_accel_mps2,
                vehicle_position_m,
                clutch_work_j,
                clutch_slip_angle_rad,
                clutch_stuck,
                backlash_contact,
                overrun,
                _pad,
                actuator_used,
                command_used
            ]
        ),
        rust_layout!(
            ClutchCommand,
            "clutch_hil_clutch_command",
            [
                header,
                clamp_force_cmd_n,
                engine_torque_limit_nm,
                engine_limit_active,
                _pad,
                sensors_used
            ]
        ),
        rust_layout!(
            ControllerState,
            "clutch_hil_controller_state",
            [
                header,
                desired_accel_mps2,
                measured_accel_mps2,
                gain,
                clutch_torque_limit_nm,
                clamp_force_cmd_n,
                engine_torque_limit_nm,
                mode,
                overrun,
                sensor_tick,
                repeated_samples,
                late_samples
            ]
        ),
        rust_layout!(
            ActuatorState,
            "clutch_hil_actuator_state",
            [
                header,
                clamp_force_n,
                clamp_force_cmd_n,
                command_age_s,
                command_stamp_ns,
                failsafe,
                overrun,
                sensors_used,
                command_used
            ]
        ),
        rust_layout!(Consumed, "clutch_hil_consumed", [tick, seq, valid]),
        rust_layout!(
            Percentiles,
            "clutch_hil_percentiles",
            [min, p50, p99, p999, max]
        ),
        rust_layout!(
            TimingReport,
            "clutch_hil_timing_report",
            [
                header,
                process,
                is_final,
                cycles,
                deadline_misses,
                max_consecutive_misses,
                rejected_messages,
                send_failures,
                receive_failures,
                cycle_allocations,
                wake_late_us,
                exec_us,
                period_jitter_us,
                e2e_latency_us
            ]
        ),
        rust_layout!(
            RigControl,
            "clutch_hil_rig_control",
            [session_id, start_mono_ns, stop, abi_version]
        ),
    ])
}

fn header_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("include/clutch_hil_bus.h")
}

fn strip_comments(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find("/*") {
        out.push_str(&rest[..i]);
        rest = rest[i..].find("*/").map_or("", |j| &rest[i + j + 2..]);
    }
    out.push_str(rest);
    out
}

/// The structs of the header: name → field names in order.
fn c_structs(text: &str) -> BTreeMap<String, Vec<String>> {
    let text = strip_comments(text);
    let mut out = BTreeMap::new();
    let mut rest = text.as_str();
    while let Some(i) = rest.find("typedef struct ") {
        rest = &rest[i + "typedef struct ".len()..];
        let name = rest.split_whitespace().next().unwrap().to_string();
        let open = rest.find('{').unwrap();
        let close = rest.find('}').unwrap();
        let fields = rest[open + 1..close]
            .split(';')
            .map(str::trim)
            .filter(|d| !d.is_empty())
            .map(|d| d.split_whitespace().last().unwrap().to_string())
            .collect();
        out.insert(name, fields);
        rest = &rest[close..];
    }
    out
}

fn c_define<'a>(text: &'a str, name: &str) -> &'a str {
    let line = text
        .lines()
        .find(|l| l.split_whitespace().nth(1) == Some(name) && l.starts_with("#define"))
        .unwrap_or_else(|| panic!("{}: no #define {name}", header_path().display()));
    line.split_whitespace().nth(2).unwrap()
}

/// Compiles a program printing what the C compiler makes of every struct.
fn c_layouts(structs: &BTreeMap<String, Vec<String>>) -> BTreeMap<String, Layout> {
    let mut prog = String::from("#include <stdio.h>\n#include <stddef.h>\n#include \"clutch_hil_bus.h\"\nint main(void) {\n");
    for (s, fields) in structs {
        prog += &format!("  printf(\"S {s} %zu %zu\\n\", sizeof({s}), _Alignof({s}));\n");
        for f in fields {
            prog += &format!(
                "  printf(\"F {s} {f} %zu %zu\\n\", offsetof({s}, {f}), sizeof((({s}*)0)->{f}));\n"
            );
        }
    }
    prog += "  return 0;\n}\n";
    let dir = tempfile_dir();
    let src = dir.join("abi_check.c");
    let exe = dir.join("abi_check");
    std::fs::write(&src, prog).unwrap();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let out = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I"])
        .arg(header_path().parent().unwrap())
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| {
            panic!("running the C compiler `{cc}`: {e} (install gcc; .ci/run does)")
        });
    assert!(
        out.status.success(),
        "{cc} failed on {}:\n{}",
        header_path().display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let run = Command::new(&exe).output().unwrap();
    assert!(run.status.success());
    let mut layouts: BTreeMap<String, Layout> = BTreeMap::new();
    for line in String::from_utf8(run.stdout).unwrap().lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w[0] {
            "S" => {
                layouts.insert(
                    w[1].into(),
                    Layout {
                        size: w[2].parse().unwrap(),
                        align: w[3].parse().unwrap(),
                        fields: vec![],
                    },
                );
            }
            _ => layouts.get_mut(w[1]).unwrap().fields.push((
                w[2].into(),
                w[3].parse().unwrap(),
                w[4].parse().unwrap(),
            )),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    layouts
}

fn tempfile_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("clutch-hil-abi-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn rust_layouts_have_no_implicit_padding() {
    // Every byte belongs to a listed field, so the table below is complete
    // (a forgotten field would leave a gap) and no padding byte is undefined.
    for (name, l) in rust_layouts() {
        let mut end = 0;
        for (f, off, size) in &l.fields {
            assert_eq!(*off, end, "{name}.{f}: gap before it");
            end = off + size;
        }
        assert_eq!(end, l.size, "{name}: bytes after the last field");
    }
}

#[test]
fn c_header_matches_the_rust_types_field_by_field() {
    let text = std::fs::read_to_string(header_path()).unwrap();
    let structs = c_structs(&text);
    let rust = rust_layouts();
    assert_eq!(
        structs.keys().collect::<Vec<_>>(),
        rust.keys().collect::<Vec<_>>(),
        "the header declares exactly the Rust payloads"
    );
    let c = c_layouts(&structs);
    for (name, r) in &rust {
        let c = &c[name];
        assert_eq!(
            (c.size, c.align),
            (r.size, r.align),
            "{name}: (size, alignment) C vs Rust"
        );
        assert_eq!(
            c.fields, r.fields,
            "{name}: fields (name, offset, size) C vs Rust"
        );
    }
}

#[test]
fn c_header_declares_the_abi_version_and_type_names() {
    let text = std::fs::read_to_string(header_path()).unwrap();
    assert_eq!(
        c_define(&text, "CLUTCH_HIL_ABI_VERSION"),
        format!("{ABI_VERSION}u")
    );
    for (rust, type_name) in TYPE_NAMES {
        // PlantState -> PLANT_STATE
        let mut upper = String::new();
        for (i, ch) in rust.chars().enumerate() {
            if ch.is_ascii_uppercase() && i > 0 {
                upper.push('_');
            }
            upper.push(ch.to_ascii_uppercase());
        }
        assert_eq!(
            c_define(&text, &format!("CLUTCH_HIL_TYPE_NAME_{upper}")),
            format!("\"{type_name}\""),
            "{rust}"
        );
    }
    assert_eq!(
        c_define(&text, "CLUTCH_HIL_EVENT_ID_STOP"),
        format!("{}u", hil_bus::services::EVENT_ID_STOP)
    );
    assert_eq!(
        c_define(&text, "CLUTCH_HIL_TICK_EVENT_ID_MODULUS"),
        format!("{}u", hil_bus::services::TICK_EVENT_ID_MODULUS)
    );
    assert_eq!(
        c_define(&text, "CLUTCH_HIL_PROCESS_CONTROLLER"),
        format!("{}u", hil_core::topology::TaskId::Controller as u32)
    );
    assert_eq!(
        c_define(&text, "CLUTCH_HIL_PROCESS_ACTUATOR"),
        format!("{}u", hil_core::topology::TaskId::Actuator as u32)
    );
    assert_eq!(
        c_define(&text, "CLUTCH_HIL_PROCESS_PLANT"),
        format!("{}u", hil_core::topology::TaskId::Plant as u32)
    );
}

#[test]
fn docs_list_every_payload_with_its_size() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/bus.md");
    let text = std::fs::read_to_string(&path).unwrap();
    let rust: BTreeMap<String, usize> = rust_layouts()
        .into_iter()
        .map(|(c, l)| (c, l.size))
        .collect();
    for (rust_name, type_name) in TYPE_NAMES {
        let line = text
            .lines()
            .find(|l| l.contains(&format!("`{type_name}`")) && l.starts_with('|'))
            .unwrap_or_else(|| panic!("{}: no table row for {type_name}", path.display()));
        let size: usize = line
            .trim_end_matches('|')
            .rsplit('|')
            .next()
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        let c_name = c_structs(&std::fs::read_to_string(header_path()).unwrap())
            .into_keys()
            .find(|c| c.replace('_', "") == format!("clutchhil{}", rust_name.to_lowercase()))
            .unwrap();
        assert_eq!(
            size,
            rust[&c_name],
            "{}: size of {type_name}",
            path.display()
        );
    }
}

/// `Header` → `clutch_hil_header`, `PlantState` → `clutch_hil_plant_state`.
fn c_name_of(rust: &str) -> String {
    let mut out = String::from("clutch_hil");
    for ch in rust.chars() {
        if ch.is_ascii_uppercase() {
            out.push('_');
        }
        out.push(ch.to_ascii_lowercase());
    }
    out
}

/// The Python ctypes mirror (`examples/python-ecu/clutch_hil_bus.py`), as
/// ctypes lays it out: every payload class with its size, alignment, type
/// name and fields (name, offset, size), and the module's constants.
fn python_mirror() -> serde_json::Value {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/python-ecu");
    let script = r#"
import ctypes, json, sys
import clutch_hil_bus as b
out = {"structs": {}, "consts": {}}
for name in dir(b):
    t = getattr(b, name)
    if not name.startswith("_") and isinstance(t, type) and issubclass(t, b._Payload):
        fields = [[f[0], getattr(t, f[0]).offset, getattr(t, f[0]).size] for f in t._fields_]
        out["structs"][name] = {"size": ctypes.sizeof(t), "align": ctypes.alignment(t),
                                "type_name": t.type_name(), "fields": fields}
for c in ["ABI_VERSION", "TICK_EVENT_ID_MODULUS", "EVENT_ID_STOP", "PROCESS_PLANT", "PROCESS_ACTUATOR", "PROCESS_CONTROLLER"]:
    out["consts"][c] = getattr(b, c)
json.dump(out, sys.stdout)
"#;
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    let out = Command::new(&python)
        .arg("-c")
        .arg(script)
        .current_dir(&dir)
        .output()
        .unwrap_or_else(|e| panic!("running `{python}`: {e} (python3 is needed; .ci/run has it)"));
    assert!(
        out.status.success(),
        "{python} could not import {}/clutch_hil_bus.py:\n{}",
        dir.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn python_mirror_matches_the_rust_types_field_by_field() {
    let py = python_mirror();
    let structs = py["structs"].as_object().unwrap();
    let rust = rust_layouts();
    let py_c_names: Vec<String> = structs.keys().map(|k| c_name_of(k)).collect();
    let mut sorted = py_c_names.clone();
    sorted.sort();
    assert_eq!(
        sorted,
        rust.keys().cloned().collect::<Vec<_>>(),
        "clutch_hil_bus.py declares exactly the Rust payloads (the C header's structs)"
    );
    for (name, p) in structs {
        let r = &rust[&c_name_of(name)];
        let fields: Vec<(String, usize, usize)> = p["fields"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| {
                (
                    f[0].as_str().unwrap().to_string(),
                    f[1].as_u64().unwrap() as usize,
                    f[2].as_u64().unwrap() as usize,
                )
            })
            .collect();
        assert_eq!(
            (
                p["size"].as_u64().unwrap() as usize,
                p["align"].as_u64().unwrap() as usize
            ),
            (r.size, r.align),
            "{name}: (size, alignment) Python vs Rust"
        );
        assert_eq!(
            fields, r.fields,
            "{name}: fields (name, offset, size) Python vs Rust"
        );
    }
    for (rust_name, type_name) in TYPE_NAMES {
        assert_eq!(
            structs[rust_name]["type_name"], type_name,
            "{rust_name}: iceoryx2 type name"
        );
    }
    let c = &py["consts"];
    assert_eq!(c["ABI_VERSION"], ABI_VERSION);
    assert_eq!(
        c["TICK_EVENT_ID_MODULUS"],
        hil_bus::services::TICK_EVENT_ID_MODULUS
    );
    assert_eq!(c["EVENT_ID_STOP"], hil_bus::services::EVENT_ID_STOP);
    assert_eq!(c["PROCESS_PLANT"], hil_core::topology::TaskId::Plant as u32);
    assert_eq!(
        c["PROCESS_ACTUATOR"],
        hil_core::topology::TaskId::Actuator as u32
    );
    assert_eq!(
        c["PROCESS_CONTROLLER"],
        hil_core::topology::TaskId::Controller as u32
    );
}

/// The C client library's header compiles (with the payload header) as
/// strict C11 and declares every function the library exports.
#[test]
fn client_header_compiles_and_declares_the_library() {
    let dir = std::env::temp_dir().join(format!("clutch-hil-client-h-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let include = header_path().parent().unwrap().to_path_buf();
    let client_h = include.join("clutch_hil_client.h");
    let src = dir.join("client_h.c");
    std::fs::write(&src, "#include \"clutch_hil_client.h\"\nint main(void) { return clutch_hil_last_error()[0] != 0; }\n").unwrap();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let out = Command::new(&cc)
        .args([
            "-std=c11",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-fsyntax-only",
            "-I",
        ])
        .arg(&include)
        .arg(&src)
        .output()
        .expect("running the C compiler");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lib =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("client/src/lib.rs"))
            .unwrap();
    let header = std::fs::read_to_string(&client_h).unwrap();
    // `extern "C" fn NAME(` (the publish functions come from a macro: `$name`).
    let exported: Vec<&str> = lib
        .split("extern \"C\" fn ")
        .skip(1)
        .filter_map(|s| s.split('(').next())
        .filter(|s| !s.starts_with('$'))
        .collect();
    assert!(exported.len() > 10, "{exported:?}");
    for f in exported {
        assert!(
            header.contains(&format!("{f}(")),
            "{}: {f} is exported but not declared",
            client_h.display()
        );
    }
    for f in [
        "clutch_hil_publish_command",
        "clutch_hil_publish_state",
        "clutch_hil_publish_timing_report",
    ] {
        assert!(lib.contains(&format!("\n    {f},")), "{f}");
        assert!(header.contains(&format!("{f}(")), "{f}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
