//! Helpers shared by the CLI's end-to-end tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the `deixis` binary.
pub fn deixis(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_deixis"))
        .args(args)
        .output()
        .expect("the deixis binary runs")
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// A log header: the Bebop 2 camera.
pub const HEADER: &str = r#"{"format":"deixis-observations","version":1,"camera":{"width":856,"height":480,"fx":537.29,"fy":527.0,"cx":427.33,"cy":240.23}}"#;

/// Writes `text` to `dir/name`.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}
