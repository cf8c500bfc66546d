//! The integration test binary: one binary, one module per area.

mod analysis;
mod calibrate;
mod cli;
mod determinism;
mod drum;
mod faults;
mod faults_flags;
mod faults_sim;
mod formats;
mod liggghts;
mod slurm;
mod surface;
mod verify_suite;
mod views;
mod vision;

/// The drumcal binary as a command that takes Ctrl-C as from a terminal: a test run as a
/// background job would pass SIGINT on ignored, and drumcal keeps an ignored signal ignored.
pub fn drumcal_command() -> std::process::Command {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_drumcal"));
    // SAFETY: only an async-signal-safe call between fork and exec.
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(&mut cmd, || {
            libc::signal(libc::SIGINT, libc::SIG_DFL);
            Ok(())
        });
    }
    cmd
}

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

/// Writes `scenario` to `dir/scenario.toml` and simulates it into `dir/run` with the bed cache
/// `dir/cache`: (the run folder, exit code, stderr).
pub fn simulate_in(dir: &std::path::Path, scenario: &str) -> (std::path::PathBuf, i32, String) {
    let file = dir.join("scenario.toml");
    std::fs::write(&file, scenario).unwrap();
    let (out, cache) = (dir.join("run"), dir.join("cache"));
    let (code, _, stderr) = drumcal(&[
        "simulate",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--cache",
        cache.to_str().unwrap(),
    ]);
    (out, code, stderr)
}
