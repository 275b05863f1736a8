//! Fuzz test of the MovingAI parsers: mutated `.map` and `.scen` texts (bytes replaced,
//! inserted, deleted, lines duplicated, numbers swapped for huge or odd ones) must give
//! `Ok` or an `Err`, never a panic or an abort. The case count is set by
//! `DPCN_FUZZ_CASES` (default 100,000; CI runs the default).

use dpcn_core::grid::parse_ascii;
use dpcn_core::movingai::{parse_map, parse_scen};
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, TestRunner};

const MAP: &str = "type octile\nheight 4\nwidth 5\nmap\n..@..\n.T...\n...@.\nG....\n";
const SCEN: &str = "version 1\n0\tm.map\t5\t4\t0\t0\t4\t3\t7\n0\tm.map\t5\t4\t1\t0\t0\t3\t4\n";
const NUMBERS: [&str; 8] = [
    "0",
    "-1",
    "4294967295",
    "18446744073709551616",
    "1000000",
    "1e308",
    "nan",
    "",
];

#[derive(Debug, Clone)]
enum Edit {
    Replace(usize, u8),
    Insert(usize, u8),
    Delete(usize),
    DupLine(usize),
    Number(usize, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    let byte = prop_oneof![
        Just(b'\n'),
        Just(b'\t'),
        Just(b'\r'),
        Just(b' '),
        Just(b'.'),
        Just(b'@'),
        Just(0xff),
        Just(0xef),
        any::<u8>()
    ];
    prop_oneof![
        (any::<usize>(), byte.clone()).prop_map(|(i, b)| Edit::Replace(i, b)),
        (any::<usize>(), byte).prop_map(|(i, b)| Edit::Insert(i, b)),
        any::<usize>().prop_map(Edit::Delete),
        any::<usize>().prop_map(Edit::DupLine),
        (any::<usize>(), 0..NUMBERS.len()).prop_map(|(i, k)| Edit::Number(i, k)),
    ]
}

fn apply(text: &str, edits: &[Edit]) -> Vec<u8> {
    let mut b = text.as_bytes().to_vec();
    for e in edits {
        let n = b.len().max(1);
        match *e {
            Edit::Replace(i, c) if !b.is_empty() => b[i % n] = c,
            Edit::Insert(i, c) => b.insert(i % (b.len() + 1), c),
            Edit::Delete(i) if !b.is_empty() => {
                b.remove(i % n);
            }
            Edit::DupLine(i) => {
                let lines: Vec<&[u8]> = b.split(|&c| c == b'\n').collect();
                let k = i % lines.len();
                let mut out = Vec::new();
                for (j, l) in lines.iter().enumerate() {
                    out.extend_from_slice(l);
                    out.push(b'\n');
                    if j == k {
                        out.extend_from_slice(l);
                        out.push(b'\n');
                    }
                }
                b = out;
            }
            Edit::Number(i, k) => {
                // Swap the first run of digits at or after i for one of NUMBERS.
                let start = (i % n..b.len()).find(|&j| b[j].is_ascii_digit());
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
fn mutated_map_and_scen_files_never_panic() {
    let cases: u32 = std::env::var("DPCN_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let config = Config {
        cases,
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..Config::default()
    };
    let mut runner = TestRunner::new(config);
    let grid = parse_map(MAP, "seed.map").unwrap();
    let strategy = (
        proptest::collection::vec(edit(), 1..6),
        proptest::collection::vec(edit(), 0..6),
    );
    let t0 = std::time::Instant::now();
    let parsed = std::cell::Cell::new(0u64);
    runner
        .run(&strategy, |(map_edits, scen_edits)| {
            let map = String::from_utf8_lossy(&apply(MAP, &map_edits)).into_owned();
            let scen = String::from_utf8_lossy(&apply(SCEN, &scen_edits)).into_owned();
            if let Ok(g) = parse_map(&map, "fuzz.map") {
                parsed.set(parsed.get() + 1);
                let _ = parse_scen(&scen, "fuzz.scen", &g, None);
                let _ = parse_scen(&scen, "fuzz.scen", &g, Some(2));
            }
            let _ = parse_ascii(&map, "fuzz.txt");
            let _ = parse_scen(&scen, "fuzz.scen", &grid, Some(1));
            Ok(())
        })
        .unwrap();
    println!(
        "fuzz: {cases} mutated inputs ({} maps still parsed) in {:.1} s",
        parsed.get(),
        t0.elapsed().as_secs_f64()
    );
}
