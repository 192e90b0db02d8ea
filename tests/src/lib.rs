//! Helpers for rgmp's end-to-end tests: locate (and if needed build) the `rgmp` binary and run it.
//!
//! The binary lives in the same target directory as the test executable
//! (`target/<profile>/rgmp`). `cargo test --workspace` does not build another package's binary,
//! so the first call builds it with the same profile. It builds the workspace's binaries
//! (`--workspace --bins`) rather than `-p rgmp-app` alone, so that features resolve as in
//! `cargo test --workspace` and the build reuses what the test build compiled instead of
//! compiling the rerun stack again with other features.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// Path to the `rgmp` binary, built on first use.
pub fn rgmp_bin() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable path");
        // target/<profile>/deps/<test-exe>
        let profile_dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("test executable lives in target/<profile>/deps")
            .to_path_buf();
        let bin = profile_dir.join(format!("rgmp{}", std::env::consts::EXE_SUFFIX));
        let profile = profile_dir
            .file_name()
            .and_then(|s| s.to_str())
            .unwrap_or("debug")
            .to_string();
        let target_dir = profile_dir.parent().expect("target dir").to_path_buf();
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml");
        let mut cmd = Command::new(cargo);
        // Cargo runs this test with the package's variables set (CARGO_PKG_NAME,
        // CARGO_MANIFEST_DIR, OUT_DIR, ...). Build scripts that read them through
        // `rerun-if-env-changed` (ring's does) would see other values than in a plain shell
        // and rebuild ring, rustls, the rerun stack and `rgmp` here, and again at the next
        // `cargo build` outside the tests: minutes each in CI.
        let set_for_tests = [
            "CARGO_PKG_",
            "CARGO_MANIFEST_",
            "CARGO_CRATE_",
            "CARGO_BIN_",
            "CARGO_PRIMARY_PACKAGE",
            "CARGO_TARGET_TMPDIR",
            "OUT_DIR",
        ];
        for (key, _) in std::env::vars_os() {
            let key = key.to_string_lossy();
            if set_for_tests.iter().any(|p| key.starts_with(p)) {
                cmd.env_remove(key.as_ref());
            }
        }
        cmd.args(["build", "--quiet", "--workspace", "--bins"])
            .arg("--manifest-path")
            .arg(&manifest)
            .arg("--target-dir")
            .arg(&target_dir);
        match profile.as_str() {
            "debug" => {}
            "release" => {
                cmd.arg("--release");
            }
            other => {
                cmd.args(["--profile", other]);
            }
        }
        let status = cmd.status().expect("run cargo build for the rgmp binary");
        assert!(status.success(), "building the rgmp binary failed");
        assert!(bin.exists(), "rgmp binary not found at {}", bin.display());
        bin
    })
}

/// A command for the `rgmp` binary, run in `dir`.
pub fn rgmp(dir: &Path) -> Command {
    let mut cmd = Command::new(rgmp_bin());
    cmd.current_dir(dir);
    cmd
}

/// Run `rgmp ARGS` in `dir`; panics with both streams if it does not exit 0.
pub fn run_ok(dir: &Path, args: &[&str]) -> Output {
    let out = rgmp(dir).args(args).output().expect("spawn rgmp");
    assert!(
        out.status.success(),
        "rgmp {args:?} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Run `rgmp ARGS` in `dir` and expect a failure; returns stderr.
pub fn run_err(dir: &Path, args: &[&str]) -> String {
    let out = rgmp(dir).args(args).output().expect("spawn rgmp");
    assert!(
        !out.status.success(),
        "rgmp {args:?} unexpectedly succeeded:\nstdout:\n{}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Runs `rgmp scene --seed SEED --objects OBJECTS` in `dir` (writing `s.png` and `s.json`) and
/// returns the scene's JSON (camera, objects with boxes and expert targets).
pub fn scene_json(dir: &Path, seed: &str, objects: &str) -> serde_json::Value {
    run_ok(
        dir,
        &[
            "scene",
            "--seed",
            seed,
            "--objects",
            objects,
            "--out",
            "s.png",
            "--json",
            "s.json",
        ],
    );
    let text = std::fs::read_to_string(dir.join("s.json")).expect("rgmp scene wrote s.json");
    serde_json::from_str(&text).expect("rgmp scene wrote JSON")
}
