//! Helpers shared by the `stopgo` command-line tests.

use std::process::Command;

/// Runs `stopgo ARGS`: (success, stdout, stderr).
pub fn stopgo(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_stopgo"))
        .args(args)
        .output()
        .expect("stopgo runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
