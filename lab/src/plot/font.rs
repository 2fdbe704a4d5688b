//! The font for the figures' text, found at run time.
//!
//! plotters' default text goes through fontconfig and FreeType, which a fresh machine or a
//! slim container may lack; with its `ab_glyph` feature it draws with a TrueType file it is
//! handed instead. That file is `SOAP_PLOT_FONT` when set (only that file: an empty or missing
//! one means no text), else the first of a few well-known sans fonts (Debian's
//! fonts-dejavu-core, which `make setup` installs, and others), else any `.ttf` under the usual
//! font directories. Without one the figure is still drawn, without text, and a warning says so.
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The family name figures ask plotters for.
pub const FAMILY: &str = "sans-serif";

/// Fonts tried first, in order.
const KNOWN: [&str; 5] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/noto/NotoSans-Regular.ttf",
];
/// Where any other `.ttf` is looked for.
const DIRS: [&str; 2] = ["/usr/share/fonts", "/usr/local/share/fonts"];

/// Registers a font as [`FAMILY`] once per process; true when text can be drawn.
pub fn text_available() -> bool {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    *REGISTERED.get_or_init(|| {
        let found = match std::env::var_os("SOAP_PLOT_FONT") {
            Some(path) => register(Path::new(&path)),
            None => {
                KNOWN.iter().map(Path::new).any(register)
                    || DIRS.iter().flat_map(|d| ttf_files(Path::new(d))).any(|p| register(&p))
            }
        };
        if !found {
            tracing::warn!(
                "no TrueType font found (install fonts-dejavu-core, or set SOAP_PLOT_FONT=FILE.ttf): figures are drawn without text"
            );
        }
        found
    })
}

/// Loads `path` and hands it to plotters (which keeps fonts for the process's lifetime, hence
/// the leaked buffer: one font, once).
fn register(path: &Path) -> bool {
    let Ok(bytes) = std::fs::read(path) else { return false };
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    plotters::style::register_font(FAMILY, plotters::style::FontStyle::Normal, bytes).is_ok()
}

/// Every `.ttf` under `dir`, sorted, sans fonts first.
fn ttf_files(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("ttf")) {
                found.push(path);
            }
        }
    }
    found.sort_by_key(|p| (!p.to_string_lossy().contains("Sans"), p.clone()));
    found
}
