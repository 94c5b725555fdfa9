//! Property tests of the radar `.pcd` codec: the decoder never panics on arbitrary bytes or on
//! mutated valid files, and encode → decode is the identity. Each test prints how many inputs it
//! ran (`cargo test -p dogm-core --test pcd_proptest -- --nocapture`).

use std::cell::Cell;
use std::path::Path;

use dogm_core::dataset::pcd::{RECORD_BYTES, RadarPoint, decode, encode, header};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

fn runner(cases: u32) -> TestRunner {
    TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    })
}

fn any_point() -> impl Strategy<Value = RadarPoint> {
    let floats = proptest::array::uniform8(-1.0e4f32..1.0e4f32);
    let ints = proptest::array::uniform9(any::<i8>());
    (floats, ints, any::<i16>()).prop_map(|(f, i, id)| RadarPoint {
        x: f[0],
        y: f[1],
        z: f[2],
        dyn_prop: i[0],
        id,
        rcs: f[3],
        vx: f[4],
        vy: f[5],
        vx_comp: f[6],
        vy_comp: f[7],
        is_quality_valid: i[1],
        ambig_state: i[2],
        x_rms: i[3],
        y_rms: i[4],
        invalid_state: i[5],
        pdh0: i[6],
        vx_rms: i[7],
        vy_rms: i[8],
    })
}

#[test]
fn random_bytes_never_panic() -> Result<(), String> {
    let n = Cell::new(0u32);
    let header_prefix = header(3).into_bytes();
    let strategy = prop_oneof![
        proptest::collection::vec(any::<u8>(), 0..600),
        // A valid header followed by random bytes: reaches the record decoder.
        proptest::collection::vec(any::<u8>(), 0..400).prop_map(move |tail| {
            let mut v = header_prefix.clone();
            v.extend(tail);
            v
        }),
    ];
    runner(20_000)
        .run(&strategy, |bytes| {
            n.set(n.get() + 1);
            let _ = decode(&bytes, Path::new("random.pcd"));
            Ok(())
        })
        .map_err(|e| e.to_string())?;
    println!("random_bytes_never_panic: {} inputs", n.get());
    assert!(n.get() >= 20_000);
    Ok(())
}

#[derive(Debug, Clone)]
enum Mutation {
    Flip(usize, u8),
    Truncate(usize),
    Insert(usize, u8),
    Remove(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Flip(i, b)),
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Insert(i, b)),
        any::<usize>().prop_map(Mutation::Remove),
    ]
}

#[test]
fn mutated_valid_files_never_panic() -> Result<(), String> {
    let n = Cell::new(0u32);
    let ok = Cell::new(0u32);
    let strategy = (
        proptest::collection::vec(any_point(), 0..20),
        proptest::option::of(0usize..2000),
        proptest::collection::vec(mutation(), 1..6),
    );
    runner(20_000)
        .run(&strategy, |(points, pad, muts)| {
            n.set(n.get() + 1);
            let mut bytes = encode(&points, pad);
            for m in muts {
                let len = bytes.len().max(1);
                match m {
                    Mutation::Flip(i, b) => {
                        if !bytes.is_empty() {
                            bytes[i % len] ^= b | 1;
                        }
                    }
                    Mutation::Truncate(i) => bytes.truncate(i % len),
                    Mutation::Insert(i, b) => bytes.insert(i % (bytes.len() + 1), b),
                    Mutation::Remove(i) => {
                        if !bytes.is_empty() {
                            bytes.remove(i % len);
                        }
                    }
                }
            }
            if let Ok(decoded) = decode(&bytes, Path::new("mutated.pcd")) {
                ok.set(ok.get() + 1);
                // Whatever decodes has at most as many points as the data can hold.
                prop_assert!(decoded.len() * RECORD_BYTES <= bytes.len());
            }
            Ok(())
        })
        .map_err(|e| e.to_string())?;
    println!(
        "mutated_valid_files_never_panic: {} inputs ({} still decoded)",
        n.get(),
        ok.get()
    );
    assert!(n.get() >= 20_000);
    Ok(())
}

#[test]
fn encode_decode_round_trip() -> Result<(), String> {
    let n = Cell::new(0u32);
    let strategy = (
        proptest::collection::vec(any_point(), 0..300),
        proptest::option::of(0usize..20_000),
    );
    runner(2_000)
        .run(&strategy, |(points, pad)| {
            n.set(n.get() + 1);
            let bytes = encode(&points, pad);
            let decoded = decode(&bytes, Path::new("rt.pcd"))
                .map_err(|e| TestCaseError::fail(format!("valid file rejected: {e}")))?;
            prop_assert_eq!(&decoded, &points);
            if pad.is_none() {
                // Default padding: at least the real-file size and at least one trailing byte.
                let content =
                    header(points.len().max(1)).len() + points.len().max(1) * RECORD_BYTES;
                prop_assert!(bytes.len() >= 9471 && bytes.len() > content);
            }
            Ok(())
        })
        .map_err(|e| e.to_string())?;
    println!("encode_decode_round_trip: {} inputs", n.get());
    assert!(n.get() >= 2_000);
    Ok(())
}
