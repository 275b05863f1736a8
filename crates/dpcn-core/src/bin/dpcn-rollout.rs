//! dpcn-rollout: headless rollouts of the core with a built-in policy (or the exported
//! DPCN) and a fixed winner rule. Prints a short table, and with --json one final JSON line.
//!
//! This file is argument parsing and printing only; the rollout itself is `rollout.rs`.

use std::path::Path;
use std::process::ExitCode;

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::Parser;
use serde::{Serialize, Serializer};

use dpcn_core::instance::build_source;
use dpcn_core::lacam::{Budget, Options, Status};
use dpcn_core::metrics::Summary;
use dpcn_core::movingai::{read_map, read_scen, scen_map_mismatch};
use dpcn_core::negotiate::{Mode, WinnerRule, DEFAULT_MAX_ROUNDS};
use dpcn_core::nets::{IntentionNet, NativePlanner, Pnse};
use dpcn_core::planner::{
    default_winner, Engine, PlannerSpec, PolicyKind, Value, CHECKPOINT_PREFIX,
};
use dpcn_core::policy::DEFAULT_GREEDY_EPS;
use dpcn_core::rollout::{peak_rss_mb, run, run_native, RolloutOptions};
use dpcn_core::shield::{Shield, ShieldTies};
use dpcn_core::teacher::PlanLog;
use dpcn_core::world::{default_max_steps, BuiltinPolicy, World, WorldConfig};
use dpcn_core::{Error, Result};

/// Run DPCN's engine headless (built-in policy, fixed winner rule)
#[derive(Parser, Debug)]
// Negative numbers are values, so `--threads -1` is refused as a bad value of --threads
// rather than as an unknown flag `-1`.
#[command(name = "dpcn-rollout", allow_negative_numbers = true)]
struct Args {
    /// random:HxW:DENSITY (exact obstacle count, then connected),
    /// random-independent:HxW:DENSITY, training, or FILE.map
    #[arg(
        long,
        verbatim_doc_comment,
        value_name = "SPEC",
        default_value = "random:40x40:0.3"
    )]
    map: String,
    /// Agents' starts and goals (needs --map FILE.map); the first --agents rows are used
    #[arg(long, value_name = "FILE.scen")]
    scen: Option<String>,
    /// Agents per env
    #[arg(long, value_name = "N", default_value_t = 8)]
    agents: usize,
    /// Envs in the batch
    #[arg(long, value_name = "E", default_value_t = 16)]
    envs: usize,
    /// Episodes over all envs together [default: 2 x envs]
    #[arg(long, value_name = "K")]
    episodes: Option<u64>,
    /// Step limit [default: 256, 512 from 100x100, 1024 above 150 cells a side]
    #[arg(long, value_name = "T")]
    max_steps: Option<u32>,
    /// Field of view, odd
    #[arg(long, value_name = "F", default_value_t = 3)]
    fov: usize,
    /// Worker threads, 0 = one per core
    #[arg(long, value_name = "J", default_value_t = 0)]
    threads: usize,
    /// greedy | expert (PIBT, the imitation teacher) | random (uniform over the five
    /// actions) | lacam (complete, LaCAM plans through the negotiation)
    /// | checkpoint:FILE.safetensors (the whole DPCN in Rust: intention network from
    /// `dpcn export-weights`, --winner pnse with --pnse FILE)
    #[arg(long, verbatim_doc_comment, value_name = "P", default_value = "greedy")]
    policy: String,
    /// PNSE weights (.safetensors) for --winner pnse or --shield-ties pnse with a checkpoint
    #[arg(long, value_name = "FILE")]
    pnse: Option<String>,
    /// Between the intention network's p_i and the intentions (needs --policy
    /// checkpoint:FILE). The LaCAM shield's budget is --lacam-nodes/--lacam-seconds
    #[arg(long, value_name = "SHIELD", default_value = "none", value_parser = shields())]
    shield: Shield,
    /// How --shield pibt / pibt-sample break ties of equal PIBT priority (pnse needs --pnse)
    #[arg(long, value_name = "TIES", default_value = "distance", value_parser = shield_ties())]
    shield_ties: ShieldTies,
    /// LaCAM node budget, 0 = none (--policy lacam: of the whole episode, re-plans included)
    #[arg(long, value_name = "N", default_value_t = Budget::default().max_nodes)]
    lacam_nodes: usize,
    /// LaCAM time budget, 0 = none (--policy lacam: of the whole episode, re-plans included)
    #[arg(long, value_name = "S", default_value_t = Budget::default().max_seconds,
          value_parser = non_negative)]
    lacam_seconds: f64,
    /// --policy lacam: refine the sum of costs, LaCAM* with iterative refinement beside
    /// it after the first solution for the whole budget, following the plan of lowest
    /// sum of costs found (use --lacam-seconds 0 and a node budget for runs that depend
    /// on the seed only)
    #[arg(long)]
    lacam_refine: bool,
    /// --policy lacam: PIBT without the swap operation as LaCAM's generator (the
    /// classic LaCAM, for comparisons)
    #[arg(long)]
    lacam_no_swap: bool,
    /// --policy lacam: no space-utilization scatter before the search (PIBT's distance
    /// order alone, for comparisons)
    #[arg(long)]
    lacam_no_scatter: bool,
    /// --policy lacam: PIBT runs per successor, keeping the lowest-cost configuration
    #[arg(long, value_name = "K", default_value_t = Options::DEFAULT.pibt_runs)]
    lacam_pibt_runs: u32,
    /// --policy lacam --lacam-refine: LaCAM* alone, without iterative refinement beside
    /// it (for comparisons)
    #[arg(long)]
    lacam_no_iterative_refinement: bool,
    /// --policy lacam --lacam-refine: independent refiners, the best plan kept (0: one
    /// per thread with one env, else 1)
    #[arg(long, value_name = "K", default_value_t = Options::DEFAULT.refiners)]
    lacam_refiners: u32,
    /// Greedy's share of random actions
    #[arg(long, value_name = "X", default_value_t = DEFAULT_GREEDY_EPS)]
    eps: f32,
    /// Winner rule of a conflict set [default: pnse for a network, else max-id]
    #[arg(long, value_name = "RULE", value_parser = winner_rules())]
    winner: Option<WinnerRule>,
    /// Negotiation mode
    #[arg(long, value_name = "MODE", default_value = "test", value_parser = modes())]
    mode: Mode,
    /// Negotiation rounds per timestep before the fallback
    #[arg(long, value_name = "R", default_value_t = DEFAULT_MAX_ROUNDS)]
    max_rounds: u32,
    /// Seed
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// Skip building observations
    #[arg(long)]
    no_observe: bool,
    /// Take argmax intentions instead of sampling
    #[arg(long)]
    argmax: bool,
    /// Print one final line of JSON
    #[arg(long)]
    json: bool,
    /// Lifelong MAPF: an agent on its goal takes a new one (drawn from the seed), every
    /// episode runs --max-steps timesteps, and the throughput (goals per timestep) is
    /// reported. Not with --policy lacam or --shield lacam (LaCAM plans one-shot).
    #[arg(long)]
    lifelong: bool,
}

/// A flag whose values are one of the core's lists (`WinnerRule::ALL`, `Mode::ALL`): the
/// names and help lines in `--help` and in errors come from there.
fn core_list<T: Clone + Send + Sync + 'static>(
    all: &[T],
    name: fn(&T) -> &'static str,
    help: fn(&T) -> &'static str,
    parse: fn(&str) -> Result<T>,
) -> impl TypedValueParser<Value = T> {
    let values: Vec<PossibleValue> = all
        .iter()
        .map(|v| PossibleValue::new(name(v)).help(help(v)))
        .collect();
    PossibleValuesParser::new(values).try_map(move |s| parse(&s))
}

/// A finite number >= 0: NaN would compare false against every elapsed time and so
/// mean "no limit", and a negative budget means nothing.
fn non_negative(text: &str) -> std::result::Result<f64, String> {
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("expected a number, got '{text}'"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("expected a finite number >= 0, got {text}"))
    }
}

fn winner_rules() -> impl TypedValueParser<Value = WinnerRule> {
    core_list(
        &WinnerRule::ALL,
        |r| r.name(),
        |r| r.help(),
        WinnerRule::parse,
    )
}

fn shields() -> impl TypedValueParser<Value = Shield> {
    core_list(&Shield::ALL, |s| s.name(), |s| s.help(), Shield::parse)
}

fn shield_ties() -> impl TypedValueParser<Value = ShieldTies> {
    core_list(
        &ShieldTies::ALL,
        |s| s.name(),
        |s| s.help(),
        ShieldTies::parse,
    )
}

fn modes() -> impl TypedValueParser<Value = Mode> {
    core_list(&Mode::ALL, |m| m.name(), |m| m.help(), Mode::parse)
}

impl Args {
    /// The planner these flags name, checked by the core's one compatibility check.
    fn spec(&self) -> Result<PlannerSpec> {
        let spec = PlannerSpec {
            policy: self.policy.clone(),
            pnse: self.pnse.clone(),
            winner: self.winner.unwrap_or_else(|| default_winner(&self.policy)),
            shield: self.shield,
            shield_ties: self.shield_ties,
            lacam: Budget {
                max_nodes: self.lacam_nodes,
                max_seconds: self.lacam_seconds,
            },
            lacam_options: Options {
                swap: !self.lacam_no_swap,
                refine: self.lacam_refine,
                scatter: !self.lacam_no_scatter,
                pibt_runs: self.lacam_pibt_runs,
                iterative_refinement: !self.lacam_no_iterative_refinement,
                refiners: self.lacam_refiners,
            },
            sample: !self.argmax,
            engine: if self.policy.starts_with(CHECKPOINT_PREFIX) {
                Engine::Native
            } else {
                Engine::Auto
            },
        };
        spec.check()?;
        // What this binary alone cannot run: the shipped network's path is the Python
        // package's, and its built-in rollouts have no shield.
        let native = self.policy.starts_with(CHECKPOINT_PREFIX);
        if spec.policy_kind()? == PolicyKind::Network && !native {
            return Err(Error::config(
                "policy",
                &self.policy,
                "dpcn-rollout takes checkpoint:FILE.safetensors for a network (`dpcn rollout` runs the shipped one)",
            ));
        }
        if !native && spec.shield != Shield::None {
            return Err(Error::config(
                "shield",
                spec.shield.name(),
                "a shield orders the intention network's p_i here: use --policy checkpoint:FILE.safetensors (or `dpcn rollout --shield pibt` around a built-in policy)",
            ));
        }
        if self.envs == 0 {
            return Err(Error::config("envs", 0, "must be at least 1"));
        }
        Ok(spec)
    }
}

/// A finite f64 as a JSON number (whole numbers without a fraction, as counts are),
/// anything else as null.
fn num<S: Serializer>(x: &f64, s: S) -> std::result::Result<S::Ok, S::Error> {
    if !x.is_finite() {
        s.serialize_none()
    } else if x.fract() == 0.0 && x.abs() < 9.0e15 {
        s.serialize_i64(*x as i64)
    } else {
        s.serialize_f64(*x)
    }
}

/// The summary's (key, value) pairs in the core's order: the eval names, as
/// `dpcn rollout --json` and `dpcn eval` write them.
struct SummaryJson<'a>(&'a Summary);

impl Serialize for SummaryJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        struct Num(Option<f64>);
        impl Serialize for Num {
            fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
                match self.0 {
                    Some(x) => num(&x, s),
                    None => s.serialize_none(),
                }
            }
        }
        let fields = self.0.fields();
        let mut m = s.serialize_map(Some(fields.len()))?;
        for (k, v) in fields {
            m.serialize_entry(&k, &Num(v))?;
        }
        m.end()
    }
}

/// The final --json line: the speed, the summary, then the run's settings.
#[derive(Serialize)]
struct Report<'a> {
    #[serde(serialize_with = "num")]
    agent_steps_per_s: f64,
    #[serde(serialize_with = "num")]
    env_steps_per_s: f64,
    #[serde(flatten)]
    summary: SummaryJson<'a>,
    threads: usize,
    #[serde(serialize_with = "num")]
    peak_rss_mb: f64,
    #[serde(serialize_with = "num")]
    reset_ms_mean: f64,
    #[serde(serialize_with = "num")]
    step_seconds: f64,
    agents: usize,
    envs: usize,
    map: &'a str,
    mode: &'static str,
    winner: &'static str,
    policy: &'a str,
    shield: &'static str,
    shield_ties: &'static str,
    max_steps: u32,
    fov: usize,
    seed: u64,
    observe: bool,
    lifelong: bool,
    /// Every field of the planner's spec, and its name.
    planner: serde_json::Value,
    #[serde(skip_serializing_if = "Option::is_none")]
    lacam: Option<LacamReport>,
}

/// The spec as the JSON object every entry point writes (`planner`).
fn planner_json(spec: &PlannerSpec) -> serde_json::Value {
    use serde_json::Value as J;
    let mut m = serde_json::Map::new();
    for (k, v) in spec.fields() {
        let v = match v {
            Value::Text(s) => J::from(s),
            Value::Bool(b) => J::from(b),
            Value::Float(x) => J::from(x),
            Value::Int(n) => J::from(n),
            Value::Null => J::Null,
        };
        m.insert(k.into(), v);
    }
    m.insert("name".into(), J::from(spec.name()));
    J::Object(m)
}

/// Time to a first solution per episode (the plan from the starts; where the search
/// found none, the time it searched; with --lacam-refine the refinement after it does
/// not count) and the plan quality against the makespan lower bound (`--policy lacam`).
#[derive(Serialize)]
struct LacamReport {
    plans: usize,
    first_solved: usize,
    first_plans: usize,
    #[serde(serialize_with = "num")]
    first_solution_s_median: f64,
    #[serde(serialize_with = "num")]
    first_solution_s_max: f64,
    #[serde(serialize_with = "nums")]
    first_solution_s: Vec<f64>,
    #[serde(serialize_with = "num")]
    first_makespan_over_lb: f64,
}

fn nums<S: Serializer>(xs: &[f64], s: S) -> std::result::Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    struct N(f64);
    impl Serialize for N {
        fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
            num(&self.0, s)
        }
    }
    let mut q = s.serialize_seq(Some(xs.len()))?;
    for &x in xs {
        q.serialize_element(&N(x))?;
    }
    q.end()
}

/// One line with ", " and ": " between items, as Python's `json.dumps` writes it (the
/// line `dpcn rollout --json` prints for the same run).
struct SpacedJson;

impl serde_json::ser::Formatter for SpacedJson {
    fn begin_object_key<W: ?Sized + std::io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> std::io::Result<()> {
        if first {
            Ok(())
        } else {
            w.write_all(b", ")
        }
    }
    fn begin_object_value<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        w.write_all(b": ")
    }
    fn begin_array_value<W: ?Sized + std::io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> std::io::Result<()> {
        if first {
            Ok(())
        } else {
            w.write_all(b", ")
        }
    }
}

fn lacam_report(world: &mut World) -> LacamReport {
    let log = world.take_teacher_log();
    let first: Vec<_> = log.iter().filter(|p| p.t == 0).collect();
    let to_first = |p: &&PlanLog| match p.outcome.status {
        Status::Solved => p.outcome.first_solution_s,
        _ => p.outcome.seconds,
    };
    let mut secs: Vec<f64> = first.iter().map(to_first).collect();
    secs.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        secs.get(((secs.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    let solved: Vec<_> = first
        .iter()
        .filter(|p| p.outcome.status == Status::Solved)
        .collect();
    let ratio = solved
        .iter()
        .map(|p| p.makespan as f64 / p.lb.max(1) as f64)
        .sum::<f64>()
        / solved.len().max(1) as f64;
    LacamReport {
        plans: log.len(),
        first_solved: solved.len(),
        first_plans: first.len(),
        first_solution_s_median: pick(0.5),
        first_solution_s_max: pick(1.0),
        first_solution_s: first.iter().map(to_first).collect(),
        first_makespan_over_lb: ratio,
    }
}

fn main_inner(a: &Args) -> Result<()> {
    let spec = a.spec()?;
    // Bound every size before anything is allocated from it.
    dpcn_core::limits::check_envs(a.envs)?;
    dpcn_core::limits::check_fov(a.fov)?;
    dpcn_core::limits::check_agents(a.agents, a.envs, dpcn_core::obs::obs_len(a.fov))?;
    let (winner, mode, observe, sample) = (spec.winner, a.mode, !a.no_observe, spec.sample);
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
        mode,
        max_rounds: a.max_rounds,
        greedy_eps: a.eps,
        blocking: false,
        lifelong: a.lifelong,
        ..Default::default()
    };
    spec.check_episode(cfg.lifelong)?;
    let mut world = World::new(cfg.clone(), vec![source; a.envs], a.threads)?;
    let (res, lacam) = if let Some(file) = a.policy.strip_prefix("checkpoint:") {
        // the whole DPCN in Rust from exported weights (docs/native.md)
        let net = IntentionNet::read(file)?;
        let pnse = match &a.pnse {
            Some(p) if spec.needs_pnse() => Some(Pnse::read(p)?),
            _ => None,
        };
        let mut planner = NativePlanner::new(net, pnse, spec.clone())?;
        (
            run_native(&mut world, &mut planner, a.seed, episodes)?,
            None,
        )
    } else {
        let opt = RolloutOptions {
            seed: a.seed,
            episodes,
            policy: BuiltinPolicy::parse(&a.policy)?,
            winner,
            sample,
            observe,
        };
        // --policy lacam: one budget for the episode, re-plans included.
        world.set_teacher_budget_scope(spec.lacam, opt.policy == BuiltinPolicy::Lacam);
        world.set_teacher_options(spec.lacam_options);
        let res = run(&mut world, &opt)?;
        let lacam = (opt.policy == BuiltinPolicy::Lacam).then(|| lacam_report(&mut world));
        (res, lacam)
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
        "  mode {}  winner {}  policy {}  shield {}  shield_ties {}  max_steps {}  fov {}  observe {}  lifelong {}",
        mode.name(),
        winner.name(),
        a.policy,
        a.shield.name(),
        a.shield_ties.name(),
        cfg.max_steps,
        cfg.fov,
        observe,
        cfg.lifelong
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
    if cfg.lifelong {
        println!(
            "  throughput {}   goals_per_agent {}",
            f(s.throughput, 4),
            f(s.goals_per_agent, 2)
        );
    }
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
    if let Some(l) = &lacam {
        println!(
            "  lacam: plans {}  first plans solved {}/{}  first_solution_s median {:.4} max {:.4}  makespan/lb {:.3}",
            l.plans,
            l.first_solved,
            l.first_plans,
            l.first_solution_s_median,
            l.first_solution_s_max,
            l.first_makespan_over_lb
        );
    }
    if a.json {
        let report = Report {
            agent_steps_per_s: res.agent_steps_per_s,
            env_steps_per_s: res.env_steps_per_s,
            summary: SummaryJson(s),
            threads: world.threads(),
            peak_rss_mb: rss,
            reset_ms_mean: res.reset_ms_mean,
            step_seconds: res.step_seconds,
            agents: a.agents,
            envs: a.envs,
            map: &a.map,
            mode: mode.name(),
            winner: winner.name(),
            policy: &a.policy,
            shield: a.shield.name(),
            shield_ties: a.shield_ties.name(),
            max_steps: cfg.max_steps,
            fov: cfg.fov,
            seed: a.seed,
            observe,
            lifelong: cfg.lifelong,
            planner: planner_json(&spec),
            lacam,
        };
        let mut line = Vec::new();
        let mut ser = serde_json::Serializer::with_formatter(&mut line, SpacedJson);
        report
            .serialize(&mut ser)
            .map_err(|e| Error::config("--json", "", e.to_string()))?;
        println!("{}", String::from_utf8_lossy(&line));
    }
    Ok(())
}

fn main() -> ExitCode {
    // clap prints its own usage errors (naming the flag and the value) and exits with 2
    let args = Args::parse();
    match main_inner(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dpcn-rollout: error: {e}");
            ExitCode::from(2)
        }
    }
}
