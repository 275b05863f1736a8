//! dpcn-rollout: headless rollouts of the core with the built-in greedy policy and a
//! fixed winner rule. Prints a short table, and with --json one final JSON line.

use std::path::Path;
use std::process::ExitCode;

use dpcn_core::instance::build_source;
use dpcn_core::movingai::{read_map, read_scen, scen_map_mismatch};
use dpcn_core::negotiate::{Mode, WinnerRule};
use dpcn_core::nets::{IntentionNet, NativePlanner, Pnse};
use dpcn_core::rollout::{peak_rss_mb, run, run_native, RolloutOptions};
use dpcn_core::world::{default_max_steps, BuiltinPolicy, World, WorldConfig};
use dpcn_core::{Error, Result};

/// The help text; the winner rules and modes come from the core's lists.
fn help() -> String {
    let rules: Vec<String> = WinnerRule::ALL
        .iter()
        .filter(|r| r.is_fixed())
        .map(|r| format!("                     {:<8} {}\n", r.name(), r.help()))
        .collect();
    let modes: Vec<String> = Mode::ALL
        .iter()
        .map(|m| format!("                     {:<8} {}\n", m.name(), m.help()))
        .collect();
    format!(
        "\
dpcn-rollout: run DPCN's engine headless (built-in policy, fixed winner rule)

USAGE: dpcn-rollout [OPTIONS]

  --map SPEC         random:HxW:DENSITY (exact obstacle count, then connected),
                     random-independent:HxW:DENSITY, training, or FILE.map
                     [default: random:40x40:0.3]
  --scen FILE.scen   agents' starts and goals (needs --map FILE.map); the first
                     --agents rows are used
  --agents N         agents per env [default: 8]
  --envs E           envs in the batch [default: 16]
  --episodes K       episodes over all envs together [default: 2 x envs]
  --max-steps T      step limit [default: 256, 512 from 100x100, 1024 above 150 cells a side]
  --fov F            field of view, odd [default: 3]
  --threads J        worker threads, 0 = one per core [default: 0]
  --policy P         greedy | expert (PIBT, the imitation teacher) | random (uniform
                     over the five actions) | lacam (complete, LaCAM plans through the
                     negotiation) [default: greedy]
                     | checkpoint:FILE.safetensors (the whole DPCN in Rust: intention
                     network from `dpcn export-weights`, --winner pnse with --pnse FILE)
  --pnse FILE        PNSE weights (.safetensors) for --winner pnse with a checkpoint
  --lacam-nodes N    LaCAM node budget per plan, 0 = none [default: 1000000]
  --lacam-seconds S  LaCAM time budget per plan, 0 = none [default: 30]
  --eps X            greedy's share of random actions [default: 0.05]
  --winner RULE      winner rule of a conflict set [default: max-id]
{}  --mode MODE        [default: test]
{}  --max-rounds R     negotiation rounds per timestep before the fallback [default: 16]
  --seed S           seed [default: 0]
  --no-observe       skip building observations
  --argmax           take argmax intentions instead of sampling
  --json             print one final line of JSON
  -h, --help         this help
",
        rules.concat(),
        modes.concat()
    )
}

struct Args {
    map: String,
    scen: Option<String>,
    agents: usize,
    envs: usize,
    episodes: Option<u64>,
    max_steps: Option<u32>,
    fov: usize,
    threads: usize,
    policy: String,
    eps: f32,
    winner: WinnerRule,
    mode: Mode,
    max_rounds: u32,
    seed: u64,
    observe: bool,
    sample: bool,
    json: bool,
    lacam: dpcn_core::lacam::Budget,
    pnse: Option<String>,
}

fn parse_num<T: std::str::FromStr>(flag: &str, v: &str) -> Result<T> {
    v.parse()
        .map_err(|_| Error::config(flag, v, "not a valid number"))
}

fn parse_args(argv: &[String]) -> Result<Option<Args>> {
    let mut a = Args {
        map: "random:40x40:0.3".into(),
        scen: None,
        agents: 8,
        envs: 16,
        episodes: None,
        max_steps: None,
        fov: 3,
        threads: 0,
        policy: "greedy".into(),
        eps: dpcn_core::policy::DEFAULT_GREEDY_EPS,
        winner: WinnerRule::MaxId,
        mode: Mode::Test,
        max_rounds: dpcn_core::negotiate::DEFAULT_MAX_ROUNDS,
        seed: 0,
        observe: true,
        sample: true,
        json: false,
        lacam: dpcn_core::lacam::Budget::default(),
        pnse: None,
    };
    let mut it = argv.iter();
    while let Some(flag) = it.next() {
        let mut val = || {
            it.next()
                .cloned()
                .ok_or_else(|| Error::config(flag, "", "missing value"))
        };
        match flag.as_str() {
            "-h" | "--help" => return Ok(None),
            "--map" => a.map = val()?,
            "--scen" => a.scen = Some(val()?),
            "--agents" => a.agents = parse_num(flag, &val()?)?,
            "--envs" => a.envs = parse_num(flag, &val()?)?,
            "--episodes" => a.episodes = Some(parse_num(flag, &val()?)?),
            "--max-steps" => a.max_steps = Some(parse_num(flag, &val()?)?),
            "--fov" => a.fov = parse_num(flag, &val()?)?,
            "--threads" => a.threads = parse_num(flag, &val()?)?,
            "--policy" => a.policy = val()?,
            "--pnse" => a.pnse = Some(val()?),
            "--eps" => a.eps = parse_num(flag, &val()?)?,
            "--winner" => a.winner = WinnerRule::parse(&val()?)?,
            "--mode" => a.mode = Mode::parse(&val()?)?,
            "--max-rounds" => a.max_rounds = parse_num(flag, &val()?)?,
            "--seed" => a.seed = parse_num(flag, &val()?)?,
            "--no-observe" => a.observe = false,
            "--argmax" => a.sample = false,
            "--json" => a.json = true,
            "--lacam-nodes" => a.lacam.max_nodes = parse_num(flag, &val()?)?,
            "--lacam-seconds" => a.lacam.max_seconds = parse_num(flag, &val()?)?,
            other => {
                return Err(Error::config(
                    "argument",
                    other,
                    "unknown flag (see --help)",
                ))
            }
        }
    }
    let native = a.policy.starts_with("checkpoint:");
    if !native && BuiltinPolicy::parse(&a.policy).is_err() {
        return Err(Error::config(
            "--policy",
            &a.policy,
            "headless runs take greedy, expert (PIBT), random, lacam or checkpoint:FILE.safetensors",
        ));
    }
    if !native && !a.winner.is_fixed() {
        return Err(Error::config(
            "--winner",
            "pnse",
            "PNSE reads the intention network's hidden states: use --policy checkpoint:FILE.safetensors --pnse FILE, or max-id, hr or random",
        ));
    }
    if a.envs == 0 {
        return Err(Error::config("--envs", 0, "must be at least 1"));
    }
    Ok(Some(a))
}

fn json_num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        "null".into()
    }
}

fn main_inner(argv: &[String]) -> Result<()> {
    let Some(a) = parse_args(argv)? else {
        print!("{}", help());
        return Ok(());
    };
    // Bound every size before anything is allocated from it.
    dpcn_core::limits::check_envs(a.envs)?;
    dpcn_core::limits::check_fov(a.fov)?;
    dpcn_core::limits::check_agents(a.agents, a.envs, a.fov)?;
    let episodes = a.episodes.unwrap_or(2 * a.envs as u64);
    let source = build_source(&a.map, a.scen.as_deref(), a.agents, episodes, a.seed)?;
    if let (Some(scen), true) = (&a.scen, a.map.ends_with(".map")) {
        // a warning, not an error: scens are often moved or renamed beside their maps
        let grid = read_map(Path::new(&a.map))?;
        let entries = read_scen(Path::new(scen), &grid, Some(a.agents))?;
        if let Some(msg) = scen_map_mismatch(&entries, Path::new(&a.map)) {
            eprintln!("dpcn-rollout: warning: {scen}: {msg}");
        }
    }
    let (h, w) = source.map_shape().unwrap_or((40, 40));
    let cfg = WorldConfig {
        fov: a.fov,
        max_steps: a.max_steps.unwrap_or_else(|| default_max_steps(h, w)),
        mode: a.mode,
        max_rounds: a.max_rounds,
        greedy_eps: a.eps,
        blocking: false,
    };
    let mut world = World::new(cfg.clone(), vec![source; a.envs], a.threads)?;
    let (res, lacam_json) = if let Some(file) = a.policy.strip_prefix("checkpoint:") {
        // the whole DPCN in Rust from exported weights (docs/native.md)
        let net = IntentionNet::read(file)?;
        let pnse = match (&a.pnse, a.winner) {
            (Some(p), WinnerRule::Pnse) => Some(Pnse::read(p)?),
            (None, WinnerRule::Pnse) => {
                return Err(Error::config(
                    "--pnse",
                    "",
                    "--winner pnse needs --pnse FILE.safetensors",
                ))
            }
            _ => None,
        };
        let mut planner = NativePlanner::new(net, pnse, a.winner, a.sample)?;
        (
            run_native(&mut world, &mut planner, a.seed, episodes)?,
            String::new(),
        )
    } else {
        let opt = RolloutOptions {
            seed: a.seed,
            episodes,
            policy: BuiltinPolicy::parse(&a.policy)?,
            rule: a.winner,
            sample: a.sample,
            observe: a.observe,
        };
        world.set_teacher_budget(a.lacam);
        let res = run(&mut world, &opt)?;
        let lacam_json = lacam_report(&mut world, opt.policy);
        (res, lacam_json)
    };
    let s = &res.summary;
    let rss = peak_rss_mb();
    println!(
        "dpcn-rollout  map {}  agents {}  envs {}  episodes {}  threads {}",
        a.map,
        a.agents,
        a.envs,
        episodes,
        world.threads()
    );
    println!(
        "  mode {}  winner {}  policy {}  max_steps {}  fov {}  observe {}",
        a.mode.name(),
        a.winner.name(),
        a.policy,
        cfg.max_steps,
        cfg.fov,
        a.observe
    );
    println!(
        "  agent_steps_per_s {:>14.0}   env_steps_per_s {:>12.0}",
        res.agent_steps_per_s, res.env_steps_per_s
    );
    let f = |x: Option<f64>, p: usize| x.map_or("-".into(), |x| format!("{x:.p$}"));
    println!(
        "  sr {:.3}   el {}   tm {}   collisions {}",
        s.sr,
        f(s.el, 2),
        f(s.tm, 1),
        s.collisions
    );
    println!(
        "  rounds_per_step {:.4}   conflict_sets_per_step {:.4}   fallbacks_per_step {:.5}",
        s.rounds_per_step(),
        s.conflict_sets_per_step(),
        s.fallbacks_per_step()
    );
    println!(
        "  reset_ms_mean {:.3}   step_seconds {:.3}   peak_rss_mb {:.1}",
        res.reset_ms_mean, res.step_seconds, rss
    );
    if a.json {
        // Summary keys first (the eval names, as `dpcn rollout --json`), then the run's.
        let mut out: Vec<(String, String)> = vec![
            ("agent_steps_per_s".into(), json_num(res.agent_steps_per_s)),
            ("env_steps_per_s".into(), json_num(res.env_steps_per_s)),
        ];
        for (k, v) in s.fields() {
            out.push((k, v.map_or("null".into(), json_num)));
        }
        let text = |v: &str| format!("\"{}\"", v.replace('\\', "\\\\").replace('"', "\\\""));
        out.extend([
            ("threads".into(), world.threads().to_string()),
            ("peak_rss_mb".into(), json_num(rss)),
            ("reset_ms_mean".into(), json_num(res.reset_ms_mean)),
            ("step_seconds".into(), json_num(res.step_seconds)),
            ("agents".into(), a.agents.to_string()),
            ("envs".into(), a.envs.to_string()),
            ("map".into(), text(&a.map)),
            ("mode".into(), text(a.mode.name())),
            ("winner".into(), text(a.winner.name())),
            ("policy".into(), text(&a.policy)),
            ("max_steps".into(), cfg.max_steps.to_string()),
            ("fov".into(), cfg.fov.to_string()),
            ("seed".into(), a.seed.to_string()),
            ("observe".into(), a.observe.to_string()),
        ]);
        let body: Vec<String> = out.iter().map(|(k, v)| format!("\"{k}\": {v}")).collect();
        println!("{{{}{}}}", body.join(", "), lacam_json);
    }
    Ok(())
}

/// Time to a first solution per episode (the plan from the starts) and the plan
/// quality against the makespan lower bound; printed, and returned as a JSON member.
fn lacam_report(world: &mut World, policy: BuiltinPolicy) -> String {
    if policy != BuiltinPolicy::Lacam {
        return String::new();
    }
    let log = world.take_teacher_log();
    let first: Vec<_> = log.iter().filter(|p| p.t == 0).collect();
    let mut secs: Vec<f64> = first.iter().map(|p| p.outcome.seconds).collect();
    secs.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        secs.get(((secs.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let solved: Vec<_> = first
        .iter()
        .filter(|p| p.outcome.status == dpcn_core::lacam::Status::Solved)
        .collect();
    let ratio = solved
        .iter()
        .map(|p| p.makespan as f64 / p.lb.max(1) as f64)
        .sum::<f64>()
        / solved.len().max(1) as f64;
    println!(
        "  lacam: plans {}  first plans solved {}/{}  first_solution_s median {:.4} max {:.4}  makespan/lb {:.3}",
        log.len(),
        solved.len(),
        first.len(),
        pick(0.5),
        pick(1.0),
        ratio
    );
    format!(
        ", \"lacam\": {{\"plans\": {}, \"first_solved\": {}, \"first_plans\": {}, \"first_solution_s_median\": {}, \"first_solution_s_max\": {}, \"first_solution_s\": [{}], \"first_makespan_over_lb\": {}}}",
        log.len(),
        solved.len(),
        first.len(),
        json_num(pick(0.5)),
        json_num(pick(1.0)),
        first
            .iter()
            .map(|p| json_num(p.outcome.seconds))
            .collect::<Vec<_>>()
            .join(", "),
        json_num(ratio)
    )
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    match main_inner(&argv) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dpcn-rollout: error: {e}");
            ExitCode::from(2)
        }
    }
}
