//! Bad input to the `labeler` binary: a clear message, exit code 1, no panic.

use std::path::Path;
use std::process::{Command, Output};

fn labeler(args: &[&str]) -> std::io::Result<Output> {
    Command::new(env!("CARGO_BIN_EXE_labeler"))
        .arg("--config")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/ci.toml"))
        .args(args)
        .output()
}

fn assert_clean_failure(out: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "stderr lacks {n:?}: {stderr}");
    }
}

#[test]
fn missing_dataroot_and_unknown_scene() -> std::io::Result<()> {
    let tmp = tempfile::tempdir()?;
    let out_dir = tmp.path().join("out").to_string_lossy().into_owned();
    let out = labeler(&[
        "--dataroot",
        "/nonexistent/root",
        "--scene",
        "scene-0001",
        "--out",
        &out_dir,
    ])?;
    assert_clean_failure(&out, &["/nonexistent/root", "does not exist"]);

    // A dataset whose 13 tables are all empty loads, and knows no scene.
    let v = tmp.path().join("v1.0-mini");
    std::fs::create_dir_all(&v)?;
    for t in [
        "category",
        "attribute",
        "visibility",
        "instance",
        "sensor",
        "calibrated_sensor",
        "ego_pose",
        "log",
        "scene",
        "sample",
        "sample_data",
        "sample_annotation",
        "map",
    ] {
        std::fs::write(v.join(format!("{t}.json")), "[]")?;
    }
    let root = tmp.path().to_string_lossy().into_owned();
    let out = labeler(&[
        "--dataroot",
        &root,
        "--version",
        "v1.0-mini",
        "--scene",
        "scene-4242",
        "--out",
        &out_dir,
    ])?;
    assert_clean_failure(&out, &["scene-4242", "no scenes"]);
    assert!(
        !Path::new(&out_dir).exists(),
        "nothing is written on failure"
    );
    Ok(())
}

#[test]
fn missing_required_arguments_is_a_usage_error() -> std::io::Result<()> {
    let out = Command::new(env!("CARGO_BIN_EXE_labeler")).output()?;
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--scene"));
    Ok(())
}
