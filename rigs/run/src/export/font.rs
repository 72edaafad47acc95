//! The one system font the figures use, registered with plotters once.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::anyhow;
use plotters::style::FontStyle;

/// The font tried first.
pub const DEFAULT_FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
/// Environment variable naming a TTF to use instead.
pub const FONT_ENV: &str = "RIG_FONT";
pub(super) const FONT_DIR: &str = "/usr/share/fonts";
pub(super) const FAMILY: &str = "sans-serif";

pub(super) static FONT: OnceLock<Result<PathBuf, String>> = OnceLock::new();

/// Registers a system TrueType font as plotters' `"sans-serif"` (once per
/// process) and returns its path: `$RIG_FONT` if set, else
/// [`DEFAULT_FONT`], else any `*.ttf` under `/usr/share/fonts` (regular
/// sans faces first).
pub fn ensure_font() -> anyhow::Result<&'static Path> {
    match FONT.get_or_init(register_system_font) {
        Ok(p) => Ok(p.as_path()),
        Err(e) => Err(anyhow!("{e}")),
    }
}

pub(super) fn register_system_font() -> Result<PathBuf, String> {
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(p) = std::env::var_os(FONT_ENV) {
        candidates.push(PathBuf::from(p));
    }
    candidates.push(PathBuf::from(DEFAULT_FONT));
    let mut found = Vec::new();
    find_ttf(Path::new(FONT_DIR), 6, &mut found);
    // Regular sans faces first, then the rest, each alphabetically.
    found.sort_by_key(|p| {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        let styled = [
            "bold",
            "italic",
            "oblique",
            "light",
            "mono",
            "math",
            "condensed",
        ]
        .iter()
        .any(|s| name.contains(s));
        (!name.contains("sans"), styled, p.clone())
    });
    candidates.extend(found);
    for path in &candidates {
        let Ok(bytes) = std::fs::read(path) else {
            continue;
        };
        // plotters keeps a 'static reference: the font lives for the process.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        if plotters::style::register_font(FAMILY, FontStyle::Normal, bytes).is_ok() {
            return Ok(path.clone());
        }
    }
    Err(format!(
        "no usable TrueType font for figures (tried ${FONT_ENV}, {DEFAULT_FONT} and *.ttf under {FONT_DIR}); \
         install one, e.g. `apt-get install fonts-dejavu-core`, or set {FONT_ENV}=/path/to/font.ttf"
    ))
}

pub(super) fn find_ttf(dir: &Path, depth: u32, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            if depth > 0 {
                find_ttf(&p, depth - 1, out);
            }
        } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("ttf")) {
            out.push(p);
        }
    }
}
