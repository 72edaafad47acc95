//! Export: the driveline as an FMI 2.0 or 3.0 co-simulation FMU (`rig fmu
//! export`). One binary serves both (its fmi2* and fmi3* functions).
//! The model and its life cycle are [`instance::Instance`]; the C ABI that
//! exposes it is the `driveline-fmu` cdylib (plant-rt/fmu/cdylib); this
//! module writes the archive around that binary.

pub mod description;
pub mod instance;
pub mod variables;

use std::io::Write;
use std::path::{Path, PathBuf};

pub use description::MODEL_IDENTIFIER;
pub use variables::Variant;

/// The cdylib's file name as cargo builds it.
pub const BINARY_FILE: &str = "libclutch_driveline.so";

/// Why an FMU could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{path}: the FMU's binary was not found (build it: cargo build --release -p driveline-fmu, or name it with --binary)")]
    NoBinary { path: String },
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
}

/// Where the FMU's binary is: next to `exe` (cargo puts the cdylib beside
/// the binaries in target/<profile>/), or in its deps/ (a dependency's build).
pub fn find_binary(exe: &Path) -> Result<PathBuf, ExportError> {
    let dir = exe.parent().unwrap_or(Path::new("."));
    [dir.join(BINARY_FILE), dir.join("deps").join(BINARY_FILE)]
        .into_iter()
        .find(|p| p.is_file())
        .ok_or_else(|| ExportError::NoBinary {
            path: dir.join(BINARY_FILE).display().to_string(),
        })
}

/// The FMI version of an export.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FmiVersion {
    /// FMI 2.0 co-simulation: what importers accept most widely.
    V2,
    /// FMI 3.0 co-simulation.
    V3,
}

impl FmiVersion {
    /// Where the binary goes in the archive.
    fn binary_in_archive(self) -> String {
        match self {
            FmiVersion::V2 => format!("binaries/linux64/{MODEL_IDENTIFIER}.so"),
            FmiVersion::V3 => format!("binaries/x86_64-linux/{MODEL_IDENTIFIER}.so"),
        }
    }
}

/// What was written.
#[derive(Debug, Clone)]
pub struct Exported {
    pub guid: String,
    pub variables: usize,
    pub bytes: u64,
}

/// Writes the FMU to `out` (through a temporary file, so a failed export
/// leaves no partial FMU): the model description and `binary`.
pub fn write_fmu(
    out: &Path,
    binary: &Path,
    version: FmiVersion,
    variant: Variant,
    generated_utc: &str,
) -> Result<Exported, ExportError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |e: std::io::Error| ExportError::Io {
            path: path.clone(),
            reason: e.to_string(),
        }
    };
    let defaults = plant_rt::DrivelineParams::default();
    let vars = variables::variables(&defaults, variant);
    let about = description::About {
        generated_utc: generated_utc.to_string(),
        tick_s: defaults.sim.tick_s,
        with_actuator: variant == Variant::WithActuator,
    };
    let xml = match version {
        FmiVersion::V2 => description::fmi2(&vars, &about),
        FmiVersion::V3 => description::fmi3(&vars, &about),
    };
    let so = std::fs::read(binary).map_err(io(binary))?;
    let tmp = out.with_extension("fmu.partial");
    let file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
    let mut zip = zip::ZipWriter::new(file);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let zerr = |e: zip::result::ZipError| ExportError::Io {
        path: tmp.display().to_string(),
        reason: e.to_string(),
    };
    zip.start_file("modelDescription.xml", opts).map_err(zerr)?;
    zip.write_all(xml.as_bytes()).map_err(io(&tmp))?;
    zip.start_file(version.binary_in_archive(), opts)
        .map_err(zerr)?;
    zip.write_all(&so).map_err(io(&tmp))?;
    zip.finish().map_err(zerr)?;
    std::fs::rename(&tmp, out).map_err(io(out))?;
    Ok(Exported {
        guid: variables::guid(&vars),
        variables: vars.len(),
        bytes: std::fs::metadata(out).map_err(io(out))?.len(),
    })
}
