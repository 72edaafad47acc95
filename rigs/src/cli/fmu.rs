//! `rig fmu export`: the driveline as an FMI 2.0 or 3.0 co-simulation FMU, for the
//! users' own tools (plant-rt/fmu). The model is the one `rig run` steps.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand};

use rig_run::error::bad;

#[derive(Args, Debug, Clone)]
pub struct FmuArgs {
    #[command(subcommand)]
    pub cmd: FmuCmd,
}

#[derive(Subcommand, Debug, Clone)]
pub enum FmuCmd {
    /// Write the driveline (Table 3 parameters, the rig's equations and fixed step) as a co-simulation FMU.
    Export(ExportFmuArgs),
}

#[derive(Args, Debug, Clone)]
pub struct ExportFmuArgs {
    /// The .fmu file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// FMI version: 2 (2.0 co-simulation, what importers accept most widely) or 3 (3.0 co-simulation).
    #[arg(long, default_value = "2", value_parser = ["2", "3"])]
    pub fmi: String,
    /// Put the clutch actuator (0.1 s engagement, a scenario's [actuator] defaults) in front: the input is the clamp-force command.
    #[arg(long)]
    pub with_actuator: bool,
    /// The FMU's binary (default: libclutch_driveline.so beside this rig).
    #[arg(long)]
    pub binary: Option<PathBuf>,
}

pub fn fmu(a: FmuArgs) -> anyhow::Result<ExitCode> {
    match a.cmd {
        FmuCmd::Export(e) => export(e),
    }
}

fn export(a: ExportFmuArgs) -> anyhow::Result<ExitCode> {
    use plant_fmu::export::{find_binary, write_fmu, FmiVersion, Variant};
    if a.out.extension().is_none_or(|e| e != "fmu") {
        return Err(bad(format!(
            "--out {}: an FMU's file name ends in .fmu",
            a.out.display()
        )));
    }
    let binary = match a.binary {
        Some(b) => b,
        None => find_binary(&std::env::current_exe()?).map_err(bad)?,
    };
    let stamp = rig_run::utc::now_timestamp();
    let iso = format!(
        "{}-{}-{}T{}:{}:{}Z",
        &stamp[0..4],
        &stamp[4..6],
        &stamp[6..8],
        &stamp[9..11],
        &stamp[11..13],
        &stamp[13..15]
    );
    let version = if a.fmi == "3" {
        FmiVersion::V3
    } else {
        FmiVersion::V2
    };
    let variant = if a.with_actuator {
        Variant::WithActuator
    } else {
        Variant::Plant
    };
    let done = write_fmu(&a.out, &binary, version, variant, &iso).map_err(|e| match e {
        plant_fmu::export::ExportError::NoBinary { .. } => bad(e),
        other => anyhow::Error::new(other),
    })?;
    println!(
        "wrote {} (FMI {}.0 co-simulation{}, {} variables, GUID {}, {} kB)",
        a.out.display(),
        a.fmi,
        if a.with_actuator {
            ", with the actuator"
        } else {
            ""
        },
        done.variables,
        done.guid,
        done.bytes.div_ceil(1024)
    );
    Ok(ExitCode::SUCCESS)
}
