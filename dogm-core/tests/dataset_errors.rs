//! Bad input → typed errors that name the file and the token/line, never a panic.
//! `.pcd` cases work on encoded bytes; table cases mutate a copy of the fixture dataset.

use std::path::{Path, PathBuf};

use dogm_core::dataset::fixture::{self, FIXTURE_VERSION};
use dogm_core::dataset::pcd::{self, RadarPoint, decode, encode, read_pcd};
use dogm_core::dataset::{NuScenes, PointFilter};
use dogm_core::error::{DatasetError, PcdError};
use serde_json::Value;

type TestResult = Result<(), Box<dyn std::error::Error>>;

fn points(n: usize) -> Vec<RadarPoint> {
    (0..n)
        .map(|i| RadarPoint {
            x: 1.0 + i as f32,
            y: 0.5,
            ambig_state: 3,
            ..RadarPoint::default()
        })
        .collect()
}

fn replace_line(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
    let head_len = pcd::header(5).len();
    let head = std::str::from_utf8(&bytes[..head_len]).unwrap_or_default();
    let mut out = head.replacen(from, to, 1).into_bytes();
    out.extend_from_slice(&bytes[head_len..]);
    out
}

fn header_line_error(bytes: &[u8]) -> Option<(usize, String, String)> {
    match decode(bytes, Path::new("bad.pcd")) {
        Err(PcdError::HeaderLine {
            path,
            line,
            expected,
            found,
        }) => {
            assert_eq!(path, PathBuf::from("bad.pcd"));
            Some((line, expected, found))
        }
        _ => None,
    }
}

#[test]
fn pcd_wrong_fields_size_type_lines() {
    let good = encode(&points(5), None);
    let cases = [
        ("FIELDS x y z dyn_prop id", "FIELDS x y z id dyn_prop", 3),
        ("SIZE 4 4 4 1 2", "SIZE 4 4 4 2 2", 4),
        ("TYPE F F F I I", "TYPE F F F U I", 5),
        ("COUNT 1 1 1", "COUNT 2 1 1", 6),
        ("HEIGHT 1", "HEIGHT 2", 8),
        ("DATA binary", "DATA ascii", 11),
        ("VERSION 0.7", "VERSIO 0.7", 2),
        ("POINTS 5", "POINTS 4", 10),
        ("WIDTH 5", "WIDTH -5", 7),
        ("# .PCD", "; .PCD", 1),
    ];
    for (from, to, line) in cases {
        let bad = replace_line(&good, from, to);
        let (l, expected, found) =
            header_line_error(&bad).unwrap_or_else(|| panic!("no HeaderLine error for {to:?}"));
        assert_eq!(l, line, "{to:?}: expected {expected:?}, found {found:?}");
        let msg = decode(&bad, Path::new("bad.pcd"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            msg.contains("bad.pcd") && msg.contains(&format!("line {line}")),
            "{msg}"
        );
    }
}

#[test]
fn pcd_truncated_file() {
    let good = encode(&points(5), Some(0));
    let head = pcd::header(5).len();
    // Cut inside the records.
    let err = decode(&good[..head + 3 * 43 + 10], Path::new("cut.pcd"));
    assert!(
        matches!(err, Err(PcdError::Truncated { width: 5, needed_bytes: 215, available_bytes: 139, ref path }) if path == Path::new("cut.pcd")),
        "{err:?}"
    );
    // Cut inside the header: the error names the missing line.
    let err = decode(&good[..60], Path::new("cut.pcd"));
    assert!(
        matches!(err, Err(PcdError::HeaderTruncated { line: 3, .. })),
        "{err:?}"
    );
    assert!(matches!(
        decode(b"", Path::new("e.pcd")),
        Err(PcdError::HeaderTruncated { line: 1, .. })
    ));
}

#[test]
fn pcd_width_larger_than_data() {
    // Unpadded file with 5 records but WIDTH/POINTS 300.
    let good = encode(&points(5), Some(0));
    let bad = replace_line(
        &replace_line(&good, "WIDTH 5", "WIDTH 300"),
        "POINTS 5",
        "POINTS 300",
    );
    let err = decode(&bad, Path::new("w.pcd"));
    assert!(
        matches!(
            err,
            Err(PcdError::Truncated {
                width: 300,
                needed_bytes: 12_900,
                available_bytes: 215,
                ..
            })
        ),
        "{err:?}"
    );
    let msg = err.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(msg.contains("w.pcd") && msg.contains("WIDTH 300"), "{msg}");
    // Absurd WIDTH (overflow of WIDTH × 43) is an error too, not a panic.
    let huge = format!("WIDTH {}", usize::MAX);
    let bad = replace_line(&good, "WIDTH 5", &huge);
    assert!(decode(&bad, Path::new("w.pcd")).is_err());
}

#[test]
fn pcd_non_utf8_header_and_missing_file() -> TestResult {
    let mut bad = encode(&points(2), None);
    bad[2] = 0xff;
    assert!(matches!(
        decode(&bad, Path::new("u.pcd")),
        Err(PcdError::HeaderLine { line: 1, .. })
    ));
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("absent.pcd");
    match read_pcd(&path, PointFilter::Default) {
        Err(PcdError::Io { path: p, .. }) => assert_eq!(p, path),
        other => return Err(format!("unexpected {other:?}").into()),
    }
    Ok(())
}

/// A fixture copy whose table `table` is rewritten by `edit` (as untyped JSON).
fn mutated(
    table: &str,
    edit: impl FnOnce(&mut Vec<Value>),
) -> Result<(tempfile::TempDir, PathBuf), Box<dyn std::error::Error>> {
    let dir = tempfile::tempdir()?;
    fixture::write_fixture(dir.path())?;
    let path = dir
        .path()
        .join(FIXTURE_VERSION)
        .join(format!("{table}.json"));
    let mut records: Vec<Value> = serde_json::from_slice(&std::fs::read(&path)?)?;
    edit(&mut records);
    std::fs::write(&path, serde_json::to_vec_pretty(&records)?)?;
    Ok((dir, path))
}

fn load(dir: &tempfile::TempDir) -> Result<NuScenes, DatasetError> {
    NuScenes::load(dir.path(), FIXTURE_VERSION)
}

fn token_of(records: &[Value], i: usize) -> String {
    records[i]["token"].as_str().unwrap_or_default().to_owned()
}

#[test]
fn missing_table_file() -> TestResult {
    let dir = tempfile::tempdir()?;
    fixture::write_fixture(dir.path())?;
    let path = dir.path().join(FIXTURE_VERSION).join("visibility.json");
    std::fs::remove_file(&path)?;
    let err = load(&dir).err().ok_or("expected an error")?;
    assert!(
        matches!(&err, DatasetError::MissingTable { table: "visibility", path: p } if *p == path),
        "{err:?}"
    );
    assert!(err.to_string().contains("visibility.json"));
    // A missing version folder reports the first table.
    let err = NuScenes::load(dir.path(), "v1.0-nope")
        .err()
        .ok_or("expected an error")?;
    assert!(matches!(
        err,
        DatasetError::MissingTable {
            table: "category",
            ..
        }
    ));
    Ok(())
}

#[test]
fn dangling_token() -> TestResult {
    let mut victim = String::new();
    let (dir, _) = mutated("sample_data", |r| {
        victim = token_of(r, 5);
        r[5]["ego_pose_token"] = Value::from("deadbeef");
    })?;
    let err = load(&dir).err().ok_or("expected an error")?;
    match &err {
        DatasetError::DanglingToken {
            table,
            token,
            field,
            target_table,
            target,
        } => {
            assert_eq!(
                (
                    *table,
                    token.as_str(),
                    *field,
                    *target_table,
                    target.as_str()
                ),
                (
                    "sample_data",
                    victim.as_str(),
                    "ego_pose_token",
                    "ego_pose",
                    "deadbeef"
                )
            );
        }
        other => return Err(format!("unexpected {other:?}").into()),
    }
    assert!(err.to_string().contains(&victim));
    // A dangling prev pointer of an annotation.
    let (dir, _) = mutated("sample_annotation", |r| {
        r[0]["prev"] = Value::from("0123");
    })?;
    assert!(matches!(
        load(&dir),
        Err(DatasetError::DanglingToken {
            table: "sample_annotation",
            field: "prev",
            ..
        })
    ));
    Ok(())
}

#[test]
fn invalid_json() -> TestResult {
    let dir = tempfile::tempdir()?;
    fixture::write_fixture(dir.path())?;
    let path = dir.path().join(FIXTURE_VERSION).join("sample.json");
    let text = std::fs::read_to_string(&path)?;
    std::fs::write(&path, &text[..text.len() / 2])?;
    let err = load(&dir).err().ok_or("expected an error")?;
    assert!(
        matches!(&err, DatasetError::InvalidJson { table: "sample", path: p, line, .. } if *p == path && *line > 1),
        "{err:?}"
    );
    Ok(())
}

/// A NaN literal (what Python's `json` writes for NaN) is not JSON: reported with its position.
#[test]
fn nan_literal_is_invalid_json_with_position() -> TestResult {
    let dir = tempfile::tempdir()?;
    fixture::write_fixture(dir.path())?;
    let path = dir.path().join(FIXTURE_VERSION).join("ego_pose.json");
    let text = std::fs::read_to_string(&path)?;
    std::fs::write(
        &path,
        text.replacen("\"rotation\": [\n", "\"rotation\": [\n NaN,\n", 1),
    )?;
    let err = load(&dir).err().ok_or("expected an error")?;
    assert!(
        matches!(&err, DatasetError::InvalidJson { table: "ego_pose", line, .. } if *line > 1),
        "{err:?}"
    );
    Ok(())
}

#[test]
fn malformed_records_name_token_and_field() -> TestResult {
    let mut victim = String::new();
    let (dir, path) = mutated("sample_annotation", |r| {
        victim = token_of(r, 4);
        r[4]["rotation"][2] = Value::from("x");
    })?;
    match load(&dir) {
        Err(DatasetError::MalformedRecord {
            table,
            path: p,
            index,
            token,
            field,
            ..
        }) => {
            assert_eq!(
                (table, index, field.as_str()),
                ("sample_annotation", 4, "rotation[2]")
            );
            assert_eq!((p, token), (path, victim.clone()));
        }
        other => return Err(format!("unexpected {other:?}").into()),
    }
    // Missing field.
    let (dir, _) = mutated("sample", |r| {
        victim = token_of(r, 2);
        if let Some(o) = r[2].as_object_mut() {
            o.remove("timestamp");
        }
    })?;
    let err = load(&dir).err().ok_or("expected an error")?;
    assert!(
        matches!(&err, DatasetError::MalformedRecord { table: "sample", index: 2, token, field, .. } if *token == victim && field == "timestamp"),
        "{err:?}"
    );
    // Wrong scalar type.
    let (dir, _) = mutated("sample_data", |r| {
        r[1]["is_key_frame"] = Value::from("yes");
    })?;
    let err = load(&dir).err().ok_or("expected an error")?;
    assert!(
        matches!(&err, DatasetError::MalformedRecord { table: "sample_data", index: 1, field, .. } if field == "is_key_frame"),
        "{err:?}"
    );
    // Not an array at all.
    let dir = tempfile::tempdir()?;
    fixture::write_fixture(dir.path())?;
    std::fs::write(
        dir.path().join(FIXTURE_VERSION).join("log.json"),
        "{\"token\": \"a\"}",
    )?;
    assert!(matches!(
        load(&dir),
        Err(DatasetError::MalformedRecord { table: "log", .. })
    ));
    Ok(())
}

#[test]
fn nan_and_zero_quaternions() -> TestResult {
    // JSON null (how serde_json and JavaScript write NaN) reaches the quaternion check.
    let mut victim = String::new();
    let (dir, _) = mutated("ego_pose", |r| {
        victim = token_of(r, 3);
        r[3]["rotation"][0] = Value::Null;
    })?;
    let err = load(&dir).err().ok_or("expected an error")?;
    match &err {
        DatasetError::InvalidQuaternion {
            table,
            token,
            field,
            value,
        } => {
            assert_eq!(
                (*table, token.as_str(), *field),
                ("ego_pose", victim.as_str(), "rotation")
            );
            assert!(value[0].is_nan());
        }
        other => return Err(format!("unexpected {other:?}").into()),
    }
    assert!(err.to_string().contains(&victim));
    let (dir, _) = mutated("calibrated_sensor", |r| {
        r[1]["rotation"] = serde_json::json!([0.0, 0.0, 0.0, 0.0]);
    })?;
    assert!(matches!(
        load(&dir),
        Err(DatasetError::InvalidQuaternion {
            table: "calibrated_sensor",
            ..
        })
    ));
    let (dir, _) = mutated("sample_annotation", |r| {
        r[7]["translation"][1] = Value::Null;
    })?;
    assert!(matches!(
        load(&dir),
        Err(DatasetError::NonFinite {
            table: "sample_annotation",
            field: "translation",
            ..
        })
    ));
    Ok(())
}

#[test]
fn duplicate_token_and_unmapped_log() -> TestResult {
    let (dir, _) = mutated("sample", |r| {
        r[1]["token"] = r[0]["token"].clone();
    })?;
    assert!(matches!(
        load(&dir),
        Err(DatasetError::DuplicateToken {
            table: "sample",
            ..
        })
    ));
    let (dir, _) = mutated("map", |r| {
        r[0]["log_tokens"] = serde_json::json!([]);
    })?;
    assert!(matches!(
        load(&dir),
        Err(DatasetError::Inconsistent { table: "log", .. })
    ));
    Ok(())
}
