//! What the tests that run a binary share (`cli/tests/`, and `lab/tests/` by path): running a
//! command of it, what it said on standard error, and the repository's files.
#![allow(dead_code, reason = "each test file uses the part it needs")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `bin` with `args` in `cwd`, the shipped models found as a user's would be.
pub fn run(bin: &str, args: &[&str], cwd: &Path) -> Output {
    Command::new(bin)
        .args(args)
        .current_dir(cwd)
        .env_remove("RADAR_ISM_MODELS")
        .output()
        .expect("the binary runs")
}

/// Its standard error.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// That `bin args` fails, without a panic, saying `needle`.
pub fn fails_with(bin: &str, args: &[&str], needle: &str) {
    let o = run(bin, args, &std::env::temp_dir());
    let err = stderr(&o);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert!(err.contains(needle), "{args:?}: expected {needle:?} in\n{err}");
}

/// The repository's root (the shipped models, samples and results), one folder above the
/// package's.
pub fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("the workspace root")
}

/// A new empty folder for one test, named after its file and `name`.
pub fn tempdir(file: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("radar-ism-{file}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
