//! Fuzz test of the `.safetensors` reader: a small valid PNSE weight file, mutated
//! (bytes replaced, inserted, deleted, the header length rewritten, numbers in the JSON
//! header swapped for huge or odd ones, the file cut short), must give `Ok` or an `Err`
//! naming the file, never a panic. The case count is set by `DPCN_FUZZ_CASES` (default
//! 20,000, under a second; `bench/fuzz_readers.py` runs 100,000).

use dpcn_core::nets::{Pnse, Weights, MEMBER_FEATURES};
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, TestRunner};

const NUMBERS: [&str; 8] = [
    "0",
    "-1",
    "4294967295",
    "18446744073709551615",
    "18446744073709551616",
    "1e308",
    "nan",
    "",
];

/// A valid PNSE file (hidden_dim 2, width 2) as `dpcn export-weights` lays it out.
fn seed_file() -> Vec<u8> {
    let (h, w) = (2usize, 2usize);
    let tensors: Vec<(&str, Vec<usize>)> = vec![
        ("encode.0.bias", vec![w]),
        ("encode.0.weight", vec![w, h + MEMBER_FEATURES]),
        ("encode.2.bias", vec![w]),
        ("encode.2.weight", vec![w, w]),
        ("v.weight", vec![1, w]),
        ("w_glimpse.bias", vec![w]),
        ("w_glimpse.weight", vec![w, w]),
        ("w_member.weight", vec![w, w]),
    ];
    let mut header = String::from(
        r#"{"__metadata__":{"kind":"pnse","config":"{\"hidden_dim\": 2, \"width\": 2}"}"#,
    );
    let mut data = Vec::new();
    for (name, shape) in &tensors {
        let n: usize = shape.iter().product();
        let start = data.len();
        for k in 0..n {
            data.extend_from_slice(&(0.01 * k as f32).to_le_bytes());
        }
        header += &format!(
            r#","{name}":{{"dtype":"F32","shape":{shape:?},"data_offsets":[{start},{}]}}"#,
            data.len()
        );
    }
    header.push('}');
    while header.len() % 8 != 0 {
        header.push(' ');
    }
    let mut out = (header.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(&data);
    out
}

#[derive(Debug, Clone)]
enum Edit {
    Replace(usize, u8),
    Insert(usize, u8),
    Delete(usize),
    Truncate(usize),
    HeaderLen(u64),
    Number(usize, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    let byte = prop_oneof![
        Just(b'"'),
        Just(b'{'),
        Just(b'['),
        Just(b','),
        Just(b'0'),
        Just(0xff),
        any::<u8>()
    ];
    prop_oneof![
        (any::<usize>(), byte.clone()).prop_map(|(i, b)| Edit::Replace(i, b)),
        (any::<usize>(), byte).prop_map(|(i, b)| Edit::Insert(i, b)),
        any::<usize>().prop_map(Edit::Delete),
        any::<usize>().prop_map(Edit::Truncate),
        prop_oneof![Just(0u64), Just(u64::MAX), Just(1 << 40), 0u64..400].prop_map(Edit::HeaderLen),
        (any::<usize>(), 0..NUMBERS.len()).prop_map(|(i, k)| Edit::Number(i, k)),
    ]
}

fn apply(seed: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for e in edits {
        let n = b.len().max(1);
        match *e {
            Edit::Replace(i, c) if !b.is_empty() => b[i % n] = c,
            Edit::Insert(i, c) => b.insert(i % (b.len() + 1), c),
            Edit::Delete(i) if !b.is_empty() => {
                b.remove(i % n);
            }
            Edit::Truncate(i) => b.truncate(i % n),
            Edit::HeaderLen(v) if b.len() >= 8 => b[..8].copy_from_slice(&v.to_le_bytes()),
            Edit::Number(i, k) => {
                // Swap the first run of digits at or after i (past the length field)
                // for one of NUMBERS: offsets, shapes and config sizes.
                let from = 8 + i % n;
                let start = (from.min(b.len())..b.len()).find(|&j| b[j].is_ascii_digit());
                if let Some(s) = start {
                    let end = (s..b.len())
                        .find(|&j| !b[j].is_ascii_digit())
                        .unwrap_or(b.len());
                    b.splice(s..end, NUMBERS[k].bytes());
                }
            }
            _ => {}
        }
    }
    b
}

#[test]
fn the_seed_file_reads_as_a_pnse() {
    let w = Weights::from_bytes(&seed_file(), "seed.safetensors").unwrap();
    Pnse::from_weights(&w).unwrap();
    // A NaN weight is refused at reading, naming the file and the tensor.
    let mut nan = seed_file();
    let at = nan.len() - 4;
    nan[at..].copy_from_slice(&f32::NAN.to_le_bytes());
    let err = Weights::from_bytes(&nan, "nan.safetensors")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("nan.safetensors")
            && err.contains("w_member.weight")
            && err.contains("finite"),
        "{err}"
    );
}

#[test]
fn mutated_weight_files_never_panic() {
    let cases: u32 = std::env::var("DPCN_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20_000);
    let config = Config {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..Config::default()
    };
    let mut runner = TestRunner::new(config);
    let seed = seed_file();
    let t0 = std::time::Instant::now();
    let (parsed, built) = (std::cell::Cell::new(0u64), std::cell::Cell::new(0u64));
    runner
        .run(&proptest::collection::vec(edit(), 1..5), |edits| {
            let bytes = apply(&seed, &edits);
            match Weights::from_bytes(&bytes, "fuzz.safetensors") {
                Ok(w) => {
                    parsed.set(parsed.get() + 1);
                    if Pnse::from_weights(&w).is_ok() {
                        built.set(built.get() + 1);
                    }
                }
                Err(e) => prop_assert!(e.to_string().contains("fuzz.safetensors"), "{e}"),
            }
            Ok(())
        })
        .unwrap();
    println!(
        "fuzz: {cases} mutated weight files ({} still parsed, {} still a PNSE) in {:.1} s",
        parsed.get(),
        built.get(),
        t0.elapsed().as_secs_f64()
    );
}
