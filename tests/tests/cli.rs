//! The CLI's surface: help and version.

use rgmp_tests::run_ok;

#[test]
fn help_lists_subcommands() {
    let dir = tempfile::tempdir().unwrap();
    let out = run_ok(dir.path(), &["--help"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("scene"), "help:\n{text}");
}
