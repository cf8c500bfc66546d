//! The integration test binary: one binary, one module per area.

mod analysis;
mod calibrate;
mod cli;
mod determinism;
mod drum;
mod verify_suite;
mod vision;

/// Runs the drumcal binary: (exit code, stdout, stderr).
pub fn drumcal(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_drumcal"))
        .args(args)
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
