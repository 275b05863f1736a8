//! The planner's specification: which policy proposes p_i, who wins a conflict set,
//! which shield stands between p_i and the env, LaCAM's budget and options, sampling
//! and the engine. Parsed, defaulted and checked here once (as envpool's spec is);
//! every layer above (the binding, `dpcn-rollout`, the Python CLI) forwards it.

use crate::error::{Error, Result};
use crate::lacam::{Budget, Options};
use crate::negotiate::WinnerRule;
use crate::shield::{Shield, ShieldTies};
use crate::world::BuiltinPolicy;

/// `--policy checkpoint:PATH`: an intention network you trained.
pub const CHECKPOINT_PREFIX: &str = "checkpoint:";
/// `--policy learned`: the intention network shipped with the package.
pub const LEARNED: &str = "learned";

/// What proposes each agent's p_i.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PolicyKind {
    /// A policy the core computes itself (greedy, the PIBT expert, random, LaCAM).
    Builtin(BuiltinPolicy),
    /// The intention network (shipped, or a checkpoint): it has hidden states for PNSE.
    Network,
}

impl PolicyKind {
    pub fn of(policy: &str) -> Result<PolicyKind> {
        if policy == LEARNED || policy.starts_with(CHECKPOINT_PREFIX) {
            return Ok(PolicyKind::Network);
        }
        BuiltinPolicy::parse(policy)
            .map(PolicyKind::Builtin)
            .map_err(|_| {
                Error::config(
                    "policy",
                    policy,
                    "expected greedy, expert, random, lacam, learned or checkpoint:PATH",
                )
            })
    }
}

/// Who runs a learned policy: the whole timestep in Rust, PyTorch from Python, or the
/// native engine wherever its weights exist.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Engine {
    #[default]
    Auto,
    Torch,
    Native,
}

impl Engine {
    pub const ALL: [Engine; 3] = [Engine::Auto, Engine::Torch, Engine::Native];

    pub fn name(self) -> &'static str {
        match self {
            Engine::Auto => "auto",
            Engine::Torch => "torch",
            Engine::Native => "native",
        }
    }

    /// One line for help texts: when to pick it.
    pub fn help(self) -> &'static str {
        match self {
            Engine::Auto => {
                "native where the .safetensors weights match the checkpoint, else torch"
            }
            Engine::Torch => "PyTorch from Python (for checkpoints without exported weights)",
            Engine::Native => "the whole timestep in Rust, PNSE included (fastest)",
        }
    }

    pub fn parse(s: &str) -> Result<Engine> {
        Engine::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| Error::config("engine", s, "expected auto, torch or native"))
    }
}

/// A field's value, typed for JSON; [`Value::text`] is what [`PlannerSpec::set`] reads.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Text(String),
    Bool(bool),
    Float(f64),
    Int(usize),
    Null,
}

impl Value {
    pub fn text(&self) -> String {
        match self {
            Value::Text(s) => s.clone(),
            Value::Bool(b) => b.to_string(),
            Value::Float(x) => x.to_string(),
            Value::Int(n) => n.to_string(),
            Value::Null => String::new(),
        }
    }
}

/// The whole planner of a run. `winner: None` takes [`default_winner`] of the policy.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerSpec {
    /// greedy | expert | random | lacam | learned | checkpoint:PATH.
    pub policy: String,
    /// PNSE weights for `--winner pnse` / `--shield-ties pnse` (None: the shipped ones).
    pub pnse: Option<String>,
    pub winner: WinnerRule,
    pub shield: Shield,
    pub shield_ties: ShieldTies,
    /// LaCAM's budget per solve (`--policy lacam`, the LaCAM shield).
    pub lacam: Budget,
    pub lacam_options: Options,
    /// Sample intentions from p_i (false: argmax).
    pub sample: bool,
    pub engine: Engine,
}

/// The winner rule a policy gets when none is named: PNSE where the policy has the
/// hidden states PNSE reads (the intention network), else the paper's max-id rule.
pub fn default_winner(policy: &str) -> WinnerRule {
    match PolicyKind::of(policy) {
        Ok(PolicyKind::Network) => WinnerRule::Pnse,
        _ => WinnerRule::MaxId,
    }
}

impl Default for PlannerSpec {
    /// The full DPCN: the shipped intention network, PNSE, no shield.
    fn default() -> Self {
        PlannerSpec {
            policy: LEARNED.into(),
            pnse: None,
            winner: default_winner(LEARNED),
            shield: Shield::None,
            shield_ties: ShieldTies::Distance,
            lacam: Budget::default(),
            lacam_options: Options::default(),
            sample: true,
            engine: Engine::Auto,
        }
    }
}

impl PlannerSpec {
    /// Every field by name with its value, in the order of [`PlannerSpec::set`]: what
    /// result files record (`planner`) and what the binding's keywords are.
    pub fn fields(&self) -> Vec<(&'static str, Value)> {
        use Value::*;
        vec![
            ("policy", Text(self.policy.clone())),
            ("winner", Text(self.winner.name().into())),
            ("pnse", self.pnse.clone().map_or(Null, Text)),
            ("shield", Text(self.shield.name().into())),
            ("shield_ties", Text(self.shield_ties.name().into())),
            ("lacam_seconds", Float(self.lacam.max_seconds)),
            ("lacam_nodes", Int(self.lacam.max_nodes)),
            ("lacam_refine", Bool(self.lacam_options.refine)),
            ("lacam_swap", Bool(self.lacam_options.swap)),
            ("lacam_scatter", Bool(self.lacam_options.scatter)),
            (
                "lacam_pibt_runs",
                Int(self.lacam_options.pibt_runs as usize),
            ),
            (
                "lacam_iterative_refinement",
                Bool(self.lacam_options.iterative_refinement),
            ),
            ("lacam_refiners", Int(self.lacam_options.refiners as usize)),
            ("sample", Bool(self.sample)),
            ("engine", Text(self.engine.name().into())),
        ]
    }

    /// Set one field from text (the flag's spelling with underscores); `winner` set
    /// to an empty string takes the policy's default. Call [`PlannerSpec::check`] after.
    pub fn set(&mut self, field: &str, value: &str) -> Result<()> {
        let flag = field.replace('_', "-");
        let boolean = |v: &str| match v {
            "true" => Ok(true),
            "false" => Ok(false),
            _ => Err(Error::config(&flag, v, "expected true or false")),
        };
        match field {
            "policy" => self.policy = value.into(),
            "winner" if value.is_empty() => self.winner = default_winner(&self.policy),
            "winner" => self.winner = WinnerRule::parse(value)?,
            "pnse" => self.pnse = (!value.is_empty()).then(|| value.into()),
            "shield" => self.shield = Shield::parse(value)?,
            "shield_ties" => self.shield_ties = ShieldTies::parse(value)?,
            "lacam_seconds" => {
                self.lacam.max_seconds = value
                    .parse()
                    .map_err(|_| Error::config(&flag, value, "expected seconds, 0 for none"))?
            }
            "lacam_nodes" => {
                self.lacam.max_nodes = value.parse().map_err(|_| {
                    Error::config(&flag, value, "expected a whole number of nodes, 0 for none")
                })?
            }
            "lacam_refine" => self.lacam_options.refine = boolean(value)?,
            "lacam_swap" => self.lacam_options.swap = boolean(value)?,
            "lacam_scatter" => self.lacam_options.scatter = boolean(value)?,
            "lacam_pibt_runs" => {
                self.lacam_options.pibt_runs =
                    value.parse().ok().filter(|&k| k >= 1).ok_or_else(|| {
                        Error::config(&flag, value, "expected a whole number >= 1")
                    })?
            }
            "lacam_iterative_refinement" => {
                self.lacam_options.iterative_refinement = boolean(value)?
            }
            "lacam_refiners" => {
                self.lacam_options.refiners = value.parse().map_err(|_| {
                    Error::config(
                        &flag,
                        value,
                        "expected a whole number, 0 for one per thread",
                    )
                })?
            }
            "sample" => self.sample = boolean(value)?,
            "engine" => self.engine = Engine::parse(value)?,
            _ => {
                let known: Vec<&str> = self.fields().iter().map(|f| f.0).collect();
                return Err(Error::config(
                    "planner",
                    field,
                    format!("unknown field; expected one of {}", known.join(", ")),
                ));
            }
        }
        Ok(())
    }

    /// A checked spec from (field, value) pairs over the defaults. The policy is set
    /// first, so a winner not named is the policy's default.
    pub fn from_fields<'a>(
        pairs: impl IntoIterator<Item = (&'a str, &'a str)>,
    ) -> Result<PlannerSpec> {
        let mut spec = PlannerSpec::default();
        let mut pairs: Vec<(&str, &str)> = pairs.into_iter().collect();
        pairs.sort_by_key(|p| p.0 != "policy");
        for &(k, v) in &pairs {
            spec.set(k, v)?;
            if k == "policy" && !pairs.iter().any(|p| p.0 == "winner") {
                spec.winner = default_winner(&spec.policy);
            }
        }
        spec.check()?;
        Ok(spec)
    }

    pub fn policy_kind(&self) -> Result<PolicyKind> {
        PolicyKind::of(&self.policy)
    }

    /// Whether PNSE weights are read (the winner or the shield's tie-break).
    pub fn needs_pnse(&self) -> bool {
        self.winner == WinnerRule::Pnse || self.shield_ties == ShieldTies::Pnse
    }

    /// Whether only the native engine can run it (the LaCAM shield and PNSE ties
    /// evaluate the networks inside the core's search and shield).
    pub fn needs_native(&self) -> bool {
        self.engine == Engine::Native
            || self.shield == Shield::Lacam
            || self.shield_ties == ShieldTies::Pnse
    }

    /// The whole compatibility matrix, one error per refusal.
    pub fn check(&self) -> Result<()> {
        let network = self.policy_kind()? == PolicyKind::Network;
        let p = &self.policy;
        self.lacam.check()?;
        self.lacam_options.check()?;
        if self.winner == WinnerRule::Pnse && !network {
            return Err(Error::config(
                "winner",
                "pnse",
                format!(
                    "PNSE reads the intention network's hidden states: use --policy learned \
                     or checkpoint:PATH, not {p} (or --winner max-id, hr or random)"
                ),
            ));
        }
        if self.shield == Shield::Lacam && !network {
            return Err(Error::config(
                "shield",
                "lacam",
                format!(
                    "the LaCAM shield evaluates the intention network at every search node: \
                     use --policy learned or checkpoint:PATH, not {p} (--policy lacam is \
                     LaCAM with PIBT's distance order)"
                ),
            ));
        }
        if self.shield_ties == ShieldTies::Pnse {
            if !matches!(self.shield, Shield::Pibt | Shield::PibtSample) {
                return Err(Error::config(
                    "shield-ties",
                    "pnse",
                    format!(
                        "PNSE breaks the ties of PIBT shield priorities: use --shield pibt or \
                         pibt-sample, not {}",
                        self.shield.name()
                    ),
                ));
            }
            if !network {
                return Err(Error::config(
                    "shield-ties",
                    "pnse",
                    format!(
                        "PNSE reads the intention network's hidden states: use --policy \
                         learned or checkpoint:PATH, not {p}"
                    ),
                ));
            }
        }
        if self.needs_native() && !network {
            return Err(Error::config(
                "engine",
                "native",
                format!(
                    "the native engine runs the intention network: use --policy learned or \
                     checkpoint:PATH, not {p}"
                ),
            ));
        }
        if self.engine == Engine::Torch && self.needs_native() {
            let what = if self.shield == Shield::Lacam {
                "--shield lacam evaluates the network at every search node"
            } else {
                "--shield-ties pnse runs PNSE inside the native planner"
            };
            return Err(Error::config(
                "engine",
                "torch",
                format!("{what}, which only the native engine does: use --engine native or auto"),
            ));
        }
        Ok(())
    }

    /// Whether the planner runs in the episode mode (`lifelong`: lifelong MAPF): LaCAM,
    /// as the policy or the shield, plans one-shot only (`lifelong::check_lacam`).
    pub fn check_episode(&self, lifelong: bool) -> Result<()> {
        if self.policy == "lacam" {
            crate::lifelong::check_lacam(lifelong, "policy")?;
        }
        if self.shield == Shield::Lacam {
            crate::lifelong::check_lacam(lifelong, "shield")?;
        }
        Ok(())
    }

    /// A short name of the planner for tables and plan headers, e.g.
    /// `learned+pnse+shield-lacam`.
    pub fn name(&self) -> String {
        let mut s = format!("{}+{}", self.policy, self.winner.name());
        if !self.sample {
            // argmax intentions are another planner (in lifelong MAPF a stronger one)
            s += "+argmax";
        }
        if self.shield != Shield::None {
            s += &format!("+shield-{}", self.shield.name());
            if self.shield_ties != ShieldTies::Distance {
                s += &format!("+ties-{}", self.shield_ties.name());
            }
        }
        // the refined plan is another plan: tables and headers must tell them apart
        let ir = self.lacam_options.iterative_refinement;
        if self.lacam_options.refine && self.policy == "lacam" {
            s += if ir {
                "+refine"
            } else {
                "+refine-no-iterative"
            };
        } else if self.lacam_options.refine && ir && self.shield == Shield::Lacam {
            s += "+refine";
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(r: Result<PlannerSpec>) -> String {
        r.unwrap_err().to_string()
    }

    fn spec(
        policy: &str,
        winner: Option<&str>,
        shield: &str,
        ties: &str,
        engine: &str,
    ) -> Result<PlannerSpec> {
        PlannerSpec::from_fields([
            ("policy", policy),
            ("winner", winner.unwrap_or("")),
            ("shield", shield),
            ("shield_ties", ties),
            ("engine", engine),
        ])
    }

    #[test]
    fn the_default_is_the_full_dpcn_and_parses_back() {
        let d = PlannerSpec::default();
        assert_eq!(d.winner, WinnerRule::Pnse);
        assert_eq!(d.lacam, Budget::default());
        let text: Vec<(&str, String)> =
            d.fields().into_iter().map(|(k, v)| (k, v.text())).collect();
        let p = PlannerSpec::from_fields(text.iter().map(|(k, v)| (*k, v.as_str()))).unwrap();
        assert_eq!(p, d);
        assert_eq!(
            spec("learned", None, "none", "distance", "auto").unwrap(),
            d
        );
        assert_eq!(default_winner("greedy"), WinnerRule::MaxId);
        assert_eq!(default_winner("checkpoint:x.pt"), WinnerRule::Pnse);
    }

    #[test]
    fn every_refusal_names_its_flag() {
        assert!(msg(spec("clever", None, "none", "distance", "auto")).contains("checkpoint:PATH"));
        assert!(msg(spec("greedy", Some("pnse"), "none", "distance", "auto")).contains("winner"));
        assert!(msg(spec("greedy", None, "lacam", "distance", "auto")).contains("not greedy"));
        let e = msg(spec("learned", None, "lacam", "pnse", "auto"));
        assert!(e.contains("--shield pibt or pibt-sample, not lacam"), "{e}");
        let e = msg(spec("greedy", None, "pibt", "pnse", "auto"));
        assert!(e.contains("hidden states"), "{e}");
        assert!(msg(spec("expert", None, "none", "distance", "native")).contains("native"));
        let e = msg(spec("learned", None, "lacam", "distance", "torch"));
        assert!(e.contains("--engine native or auto"), "{e}");
        assert!(msg(spec("learned", None, "hard", "distance", "auto")).contains("shield"));
        let e = msg(PlannerSpec::from_fields([
            ("policy", "lacam"),
            ("lacam_seconds", "0"),
            ("lacam_nodes", "0"),
        ]));
        assert!(e.contains("no budget at all"), "{e}");
        let e = msg(PlannerSpec::from_fields([("lacam_pibt_runs", "1000001")]));
        assert!(
            e.contains("lacam-pibt-runs") && e.contains("at most 1000"),
            "{e}"
        );
        assert!(PlannerSpec::from_fields([("lacam_pibt_runs", "1000")]).is_ok());
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let secs = bad.to_string();
            let e = msg(PlannerSpec::from_fields([
                ("policy", "lacam"),
                ("lacam_seconds", &secs),
            ]));
            assert!(e.contains("lacam-seconds"), "{e}");
        }
        // What works: a PIBT shield around any policy, PNSE ties on the network.
        assert!(spec("greedy", None, "pibt", "distance", "torch").is_ok());
        assert!(spec("learned", None, "pibt-sample", "pnse", "native").is_ok());
    }

    #[test]
    fn fields_round_trip_and_unknown_fields_are_refused() {
        let s = spec("learned", Some("hr"), "pibt", "pnse", "native").unwrap();
        let text: Vec<(&str, String)> =
            s.fields().into_iter().map(|(k, v)| (k, v.text())).collect();
        let back = PlannerSpec::from_fields(text.iter().map(|(k, v)| (*k, v.as_str()))).unwrap();
        assert_eq!(back, s);
        let e = PlannerSpec::from_fields([("shiled", "pibt")])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("unknown field") && e.contains("shield_ties"),
            "{e}"
        );
        let e = PlannerSpec::from_fields([("lacam_nodes", "-3")])
            .unwrap_err()
            .to_string();
        assert!(e.contains("lacam-nodes"), "{e}");
        // No winner named: the policy's default, whatever the order of the pairs.
        let g = PlannerSpec::from_fields([("shield", "pibt"), ("policy", "greedy")]).unwrap();
        assert_eq!(g.winner, WinnerRule::MaxId);
    }

    #[test]
    fn names_say_the_shield() {
        let a = spec("learned", None, "none", "distance", "auto").unwrap();
        let b = spec("learned", None, "lacam", "distance", "auto").unwrap();
        let c = spec("learned", None, "pibt", "pnse", "auto").unwrap();
        assert_eq!(a.name(), "learned+pnse");
        let argmax = PlannerSpec {
            sample: false,
            ..a.clone()
        };
        assert_eq!(argmax.name(), "learned+pnse+argmax");
        assert_eq!(b.name(), "learned+pnse+shield-lacam");
        assert_eq!(c.name(), "learned+pnse+shield-pibt+ties-pnse");
    }

    #[test]
    fn names_say_the_refinement() {
        let plain = PlannerSpec::from_fields([("policy", "lacam")]).unwrap();
        let refined =
            PlannerSpec::from_fields([("policy", "lacam"), ("lacam_refine", "true")]).unwrap();
        assert_eq!(plain.name(), "lacam+max-id");
        assert_eq!(refined.name(), "lacam+max-id+refine");
        let star_only = PlannerSpec::from_fields([
            ("policy", "lacam"),
            ("lacam_refine", "true"),
            ("lacam_iterative_refinement", "false"),
        ])
        .unwrap();
        assert_eq!(star_only.name(), "lacam+max-id+refine-no-iterative");
        let shield = PlannerSpec::from_fields([("shield", "lacam"), ("lacam_refine", "true")]);
        assert_eq!(shield.unwrap().name(), "learned+pnse+shield-lacam+refine");
    }
}
