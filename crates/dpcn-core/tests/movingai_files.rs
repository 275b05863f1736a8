//! Reading real files: the hand-written assets (good and broken) and, when present,
//! the MovingAI MAPF benchmark maps and scenarios in `../shared/mapf-benchmark`.

use std::path::{Path, PathBuf};

use dpcn_core::movingai::{read_map, read_scen};

fn asset(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/assets")
        .join(name)
}

/// The error's text names the file and line and says what is wrong.
fn assert_err<T: std::fmt::Debug>(r: dpcn_core::Result<T>, file: &str, line: usize, what: &str) {
    let e = r.expect_err("expected an error").to_string();
    let at = format!("{file}:{line}: ");
    assert!(e.contains(&at), "{e:?} should name {at:?}");
    assert!(e.contains(what), "{e:?} should say {what:?}");
}

#[test]
fn good_assets_parse() {
    let grid = read_map(&asset("good.map")).unwrap();
    assert_eq!((grid.height, grid.width), (4, 5));
    assert_eq!(grid.free_cells(), 17);
    let entries = read_scen(&asset("good.scen"), &grid, None).unwrap();
    assert_eq!(entries.len(), 3);
    // x = column, y = row: "4 0" is row 0, column 4
    assert_eq!(entries[1].start, grid.cell(0, 4));
    assert_eq!(entries[1].goal, grid.cell(3, 0));
    assert!(entries.iter().all(|e| e.map == "good.map"));
    assert_eq!(
        read_scen(&asset("good.scen"), &grid, Some(2)).unwrap(),
        entries[..2]
    );
}

#[test]
fn broken_assets_name_file_and_line() {
    assert_err(
        read_map(&asset("bad-header.map")),
        "bad-header.map",
        2,
        "'height N'",
    );
    assert_err(
        read_map(&asset("bad-row-length.map")),
        "bad-row-length.map",
        7,
        "4 characters, expected width 5",
    );
    assert_err(
        read_map(&asset("bad-character.map")),
        "bad-character.map",
        8,
        "unknown map character '#' at column 3",
    );
    let grid = read_map(&asset("good.map")).unwrap();
    assert_err(
        read_scen(&asset("start-on-obstacle.scen"), &grid, None),
        "start-on-obstacle.scen",
        3,
        "start (x=1, y=2) is on an obstacle",
    );
    assert_err(
        read_scen(&asset("duplicate-goals.scen"), &grid, None),
        "duplicate-goals.scen",
        4,
        "duplicate goal, same as the agent on line 2",
    );
    assert_err(
        read_scen(&asset("too-many-agents.scen"), &grid, Some(3)),
        "too-many-agents.scen",
        4,
        "the file has only 2 scenario rows",
    );
    let missing = read_map(&asset("no-such.map")).unwrap_err().to_string();
    assert!(missing.contains("no-such.map"), "{missing}");
}

/// Every map and scenario of the MovingAI MAPF benchmark. Ignored by default (a clone
/// has no benchmark files): `scripts/dev.sh test` runs it with `--ignored` when they are
/// there ($DPCN_MAPS or ../shared/mapf-benchmark), and fails in CI when they are not.
#[test]
#[ignore = "needs the MovingAI benchmark: $DPCN_MAPS or ../shared/mapf-benchmark"]
fn benchmark_files_parse() {
    let dir = match std::env::var_os("DPCN_MAPS") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/mapf-benchmark"),
    };
    assert!(
        dir.is_dir(),
        "{} not found: get the MovingAI MAPF benchmark (movingai.com/benchmarks/mapf) and set DPCN_MAPS=DIR",
        dir.display()
    );
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let name = |p: &Path| p.file_name().unwrap().to_string_lossy().into_owned();
    let mut maps = 0;
    let mut scens = 0;
    for map_path in files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "map"))
    {
        let grid = read_map(map_path).unwrap_or_else(|e| panic!("{e}"));
        assert!(grid.free_cells() > 0);
        maps += 1;
        let stem = map_path.file_stem().unwrap().to_string_lossy().into_owned();
        for scen_path in files.iter().filter(|p| {
            p.extension().is_some_and(|e| e == "scen") && name(p).starts_with(&format!("{stem}-"))
        }) {
            let entries = read_scen(scen_path, &grid, None).unwrap_or_else(|e| panic!("{e}"));
            let rows = std::fs::read_to_string(scen_path)
                .unwrap()
                .lines()
                .skip(1)
                .filter(|l| !l.trim().is_empty())
                .count();
            assert_eq!(entries.len(), rows, "{}", scen_path.display());
            assert!(
                entries.iter().all(|e| e.map == name(map_path)),
                "{}",
                scen_path.display()
            );
            scens += 1;
        }
    }
    let all_scens = files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "scen"))
        .count();
    assert_eq!(
        scens, all_scens,
        "every .scen belongs to a .map in the folder"
    );
    println!(
        "parsed {maps} maps and {scens} scenario files from {}",
        dir.display()
    );
}
