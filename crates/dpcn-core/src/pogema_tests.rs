//! Tests of the POGEMA benchmark reader (`pogema.rs`).

use super::*;

fn assert_err<T: std::fmt::Debug>(r: Result<T>, needles: &[&str]) {
    let e = r.expect_err("expected an error").to_string();
    for n in needles {
        assert!(e.contains(n), "{e:?} should contain {n:?}");
    }
}

const SPEC: &str = "algorithms:\n  LaCAM:\n    name: LaCAM\n  #DCC: # off\nenvironment:\n  \
    collision_system: soft\n  map_name:\n    grid_search: [m-000, m-001,\n      m-002]\n  \
    max_episode_steps: 128\n  num_agents:\n    grid_search: [2, 3]\n  on_target: nothing\n  \
    seed: 0\n  #obs_radius: 4 # for DCC\nresults_views:\n  v:\n    name: Mazes $20\\times20$\n    \
    ticks: [8, 16]\nscenarios:\n  Scenario-1:\n    agents_xy: [[0, 1], [\n        2, 0], [1, 1]]\n    \
    map_name: m-001\n    seed: 0\n    targets_xy: [[2, 2], [0, 0], [1, 2]]\n";

#[test]
fn spec_fields_and_scenarios() {
    let s = parse_spec(SPEC, "x-mapf.yaml").unwrap();
    assert_eq!(s.map_names, ["m-000", "m-001", "m-002"]);
    assert_eq!(s.agents, [2, 3]);
    assert_eq!((s.horizon, s.seeds.as_slice()), (128, &[0u64][..]));
    assert_eq!(s.collision_system, "soft");
    assert_eq!(s.scenarios.len(), 1);
    let sc = &s.scenarios[0];
    assert_eq!(
        (sc.name.as_str(), sc.map_name.as_str(), sc.line),
        ("Scenario-1", "m-001", 21)
    );
    assert_eq!(sc.starts, [(0, 1), (2, 0), (1, 1)]);
    assert_eq!(sc.goals, [(2, 2), (0, 0), (1, 2)]);
}

#[test]
fn lifelong_spec_reads_every_agents_goal_sequence() {
    let text = SPEC
        .replace("on_target: nothing", "on_target: restart")
        .replace(
            "    targets_xy: [[2, 2], [0, 0], [1, 2]]\n",
            "    targets_xy: [[[2, 2], [0, 1]], [[0, 0]], [[1, 2], [2,\n      2], [1, 2]]]\n",
        );
    let s = parse_spec(&text, "x-lmapf.yaml").unwrap();
    assert_eq!(s.on_target, "restart");
    let sc = &s.scenarios[0];
    assert_eq!(sc.goals, [(2, 2), (0, 0), (1, 2)]);
    assert_eq!(
        sc.sequences,
        vec![
            vec![(2, 2), (0, 1)],
            vec![(0, 0)],
            vec![(1, 2), (2, 2), (1, 2)]
        ]
    );
    let bad = text.replace("[[0, 0]]", "[]");
    assert_err(
        parse_spec(&bad, "f.yaml"),
        &["scenarios.Scenario-1.targets_xy[1]", "empty goal sequence"],
    );
    // MAPF files keep no sequences
    assert!(parse_spec(SPEC, "x").unwrap().scenarios[0]
        .sequences
        .is_empty());
}

#[test]
fn spec_errors_name_line_and_field() {
    let bad = SPEC.replace("max_episode_steps: 128", "max_episode_steps: many");
    assert_err(
        parse_spec(&bad, "f.yaml"),
        &["f.yaml:10", "environment.max_episode_steps", "\"many\""],
    );
    let bad = SPEC.replace("on_target: nothing", "on_target: finish");
    assert_err(
        parse_spec(&bad, "f.yaml"),
        &["f.yaml:13", "on_target", "finish"],
    );
    // a lifelong file needs a goal sequence per agent, not single goals
    let bad = SPEC.replace("on_target: nothing", "on_target: restart");
    assert_err(
        parse_spec(&bad, "f.yaml"),
        &["scenarios.Scenario-1.targets_xy[0][0]", "pair"],
    );
    let bad = SPEC.replace("[1, 1]]", "[1, 1, 3]]");
    assert_err(
        parse_spec(&bad, "f.yaml"),
        &["f.yaml:22", "scenarios.Scenario-1.agents_xy[2]", "pair"],
    );
    let bad = SPEC.replace(
        "    targets_xy: [[2, 2], [0, 0], [1, 2]]\n",
        "    targets_xy: [[2, 2]]\n",
    );
    assert_err(
        parse_spec(&bad, "f.yaml"),
        &["scenarios.Scenario-1", "3 agents_xy but 1 targets_xy"],
    );
    let bad = SPEC.replace("  seed: 0\n  #obs", "  #obs");
    assert_err(
        parse_spec(&bad, "f.yaml"),
        &["f.yaml:5", "environment.seed: missing field"],
    );
    let bad = SPEC.replace("      m-002]", "      m-002");
    assert_err(
        parse_spec(&bad, "f.yaml"),
        &["f.yaml:8", "environment.map_name.grid_search", "unclosed"],
    );
    let bad = SPEC.replace("  num_agents:", "   num_agents:");
    assert_err(
        parse_spec(&bad, "f.yaml"),
        &["f.yaml:11", "unexpected indentation"],
    );
    let bad = SPEC.replace("    name: LaCAM", "    - LaCAM");
    assert_err(parse_spec(&bad, "f.yaml"), &["f.yaml:3", "block sequences"]);
    let bad = SPEC.replace("  collision_system: soft", "  seed: 1");
    assert_err(
        parse_spec(&bad, "f.yaml"),
        &["environment.seed: duplicate key"],
    );
    assert_err(parse_spec("", "e.yaml"), &["e.yaml:1", "empty file"]);
}

#[test]
fn maps_markers_and_errors() {
    let text = "\"a\": |-\n  .#.\n  ...\n\"w\": |-\n  !@$\n  #.!\n";
    let maps = parse_maps(text, "maps.yaml").unwrap();
    assert_eq!(maps.len(), 2);
    let (a, w) = (&maps[0], &maps[1]);
    assert_eq!((a.name.as_str(), a.grid.height, a.grid.width), ("a", 2, 3));
    assert_eq!(a.grid.blocked, [false, true, false, false, false, false]);
    assert!(!a.has_markers);
    assert_eq!(a.start_cells, [0, 2, 3, 4, 5]);
    assert!(w.has_markers);
    assert_eq!(w.grid.blocked, [false, false, false, true, false, false]);
    assert_eq!(
        (w.start_cells.as_slice(), w.goal_cells.as_slice()),
        (&[1, 4][..], &[2, 4][..])
    );
    assert_err(
        parse_maps("\"a\": |-\n  ..\n  ...\n", "m.yaml"),
        &["m.yaml:3", "row 2 has 3"],
    );
    assert_err(
        parse_maps("\"a\": |-\n  ..\n  .x\n", "m.yaml"),
        &["m.yaml:3", "'x' at column 2"],
    );
    assert_err(
        parse_maps("\"a\": \"5\"\n", "m.yaml"),
        &["m.yaml:1", "unsupported map character '5'"],
    );
    // a plain 5 is a number to YAML, not a map's text
    assert_err(
        parse_maps("\"a\": 5\n", "m.yaml"),
        &["m.yaml:1", "a: expected a map"],
    );
    assert_err(
        parse_maps("\"a\":\n  b: 1\n", "m.yaml"),
        &["m.yaml:1", "a: expected a map"],
    );
    assert_err(
        parse_maps("\"a\": |-\n\"b\": |-\n  .\n", "m.yaml"),
        &["m.yaml:1", "empty literal"],
    );
}

/// Nesting past `MAX_DEPTH` is a clear error naming the file and line, never a stack
/// overflow (a flow list 100,000 deep used to crash the process with SIGSEGV).
#[test]
fn deep_nesting_is_refused_with_the_line() {
    let deep = format!(
        "{}deep: {}{}\n",
        SPEC,
        "[".repeat(100_000),
        "]".repeat(100_000)
    );
    assert_err(
        parse_spec(&deep, "f.yaml"),
        &["f.yaml:27", "deep: nested more than 64 deep"],
    );
    let ok = format!("{}deep: {}{}\n", SPEC, "[".repeat(60), "]".repeat(60));
    assert!(parse_spec(&ok, "f.yaml").is_ok());
    // mappings nested by indentation count too
    let mut nested = String::new();
    for d in 0..70 {
        nested += &format!("{}k{d}:\n", " ".repeat(d));
    }
    assert_err(
        parse_maps(&nested, "m.yaml"),
        &["m.yaml:", "nested more than 64 deep"],
    );
}

/// Integers are read as YAML reads them: decimal below 2^63 (2^63 used to come back as
/// row -9223372036854775808), never octal (`012`), never a quoted string.
#[test]
fn integers_are_decimal_below_two_to_the_63() {
    for (bad, needle) in [
        (
            "[9223372036854775808, 1]",
            "out of range (at most 9223372036854775807)",
        ),
        ("[99999999999999999999999, 1]", "out of range"),
        ("[012, 1]", "expected a non-negative integer, got \"012\""),
        ("[\"0\", 1]", "expected a non-negative integer"),
        ("[-1, 1]", "unsupported YAML value -1"),
    ] {
        let text = SPEC.replacen("[[0, 1], [", &format!("[{bad}, ["), 1);
        assert_err(
            parse_spec(&text, "f.yaml"),
            &["f.yaml:22", "scenarios.Scenario-1.agents_xy", needle],
        );
    }
    let max = SPEC.replacen("[[0, 1], [", "[[9223372036854775807, 1], [", 1);
    let s = parse_spec(&max, "f.yaml").unwrap();
    assert_eq!(s.scenarios[0].starts[0], (9223372036854775807, 1));
}

/// Plain scalars that YAML reads as something other than a string are not taken as
/// names, and plain scalars YAML would not read as one scalar are refused.
#[test]
fn plain_scalars_are_read_as_yaml_types_them() {
    for (from, to, needle) in [
        (
            "map_name: m-001",
            "map_name: null",
            "\"null\" is null to YAML",
        ),
        ("map_name: m-001", "map_name: yes", "a boolean to YAML"),
        ("map_name: m-001", "map_name: 1e3", "a number to YAML"),
        ("map_name: m-001", "map_name: 2024-01-01", "a date to YAML"),
        (
            "map_name: m-001",
            "map_name: &a m",
            "unsupported YAML value &a m",
        ),
        (
            "map_name: m-001",
            "map_name: a: b",
            "unsupported YAML value a: b",
        ),
        (
            "on_target: nothing",
            "on_target: >",
            "unsupported YAML value >",
        ),
        ("  Scenario-1:", "  1:", "key \"1\" is not a string to YAML"),
    ] {
        let text = SPEC.replace(from, to);
        assert_err(parse_spec(&text, "f.yaml"), &["f.yaml:", needle]);
    }
    // characters YAML refuses, or reads as line breaks where this reader would not
    for ch in ['\u{7}', '\u{85}', '\u{2028}', '\r'] {
        let text = SPEC.replace("soft", &format!("so{ch}ft"));
        assert_err(
            parse_spec(&text, "f.yaml"),
            &["f.yaml:6", "is not allowed in a YAML file"],
        );
    }
    let quoted = SPEC.replace("map_name: m-001", "map_name: \"m-001\"");
    assert_eq!(
        parse_spec(&quoted, "f.yaml").unwrap().scenarios[0].map_name,
        "m-001"
    );
    assert_err(
        parse_maps("1: |-\n  ..\n", "m.yaml"),
        &["m.yaml:1", "key \"1\" is not a string"],
    );
}
