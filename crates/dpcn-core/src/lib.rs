//! dpcn-core: the pure-Rust engine of DPCN (decentralized planning, centralized
//! negotiation) for multi-agent path finding. No Python here; `dpcn-py` binds it.
//!
//! Table of contents (one module per concept):

// Index loops over agents mirror the paper's notation (agent i, its cell, its goal)
// better than zipped iterators over four arrays.
#![allow(clippy::needless_range_loop)]

pub mod dist; // BFS distance fields and heuristic bits
pub mod error; // the one Error type, with file/line/field context
pub mod grid; // Grid, Cell, Action (docs/design.md, conventions)
pub mod guide; // congestion-aware guide paths for PIBT in lifelong MAPF
pub mod instance; // instances, random agents, instance sources
pub mod interrupt; // the process-wide request that running searches stop (Ctrl-C)
pub mod lacam; // LaCAM: complete search over configurations, PIBT as generator; LaCAM*,
               // iterative refinement and the scatter inside it
pub mod lazy_field; // distance fields searched on demand (resumable reverse A*), for huge instances
pub mod lifelong; // lifelong MAPF: goal sequences, the next goal on every arrival
pub mod limits; // upper bounds on every buffer-sizing value (fov, envs, agents, cells)
pub mod lorr; // League of Robot Runners problems (map, agents, tasks) in dpcn's model
pub mod mapgen; // random and training maps, connected free space
pub mod metrics; // per-episode records and the feasibility checker
pub mod movingai; // .map/.scen parsing and writing: the only coordinate conversion
pub mod negotiate; // conflict sets, winner rules, the round state machine (appendix B)
pub mod nets; // native inference of the intention network and PNSE (safetensors weights)
pub mod obs; // 8 x F x F observations and the vector v_i (appendix A)
pub mod paged; // growable arrays and a min-heap in fixed-size pages (the lazy fields' storage)
pub mod pibt; // PIBT (priority inheritance with backtracking): the generator, the expert
pub mod planner; // the planner's specification, parsed and checked once
pub mod pogema; // POGEMA benchmark files: maps.yaml, -mapf.yaml (restricted YAML)
pub mod policy; // built-in greedy policy and intention sampling
pub mod reward; // Table A1 rewards, blocking included
pub mod rng; // seeded streams keyed by (seed, episode, purpose)
pub mod rollout; // headless rollouts (used by the dpcn-rollout binary)
pub mod shield; // the shield choices and the PIBT shield (CS-PIBT)
pub mod state; // one env's state, and the borrowed View the rules read
pub mod structured; // structured training maps: rooms, mazes, warehouse shelving, chokepoints
pub mod teacher; // teachers: a PIBT step or a cached LaCAM plan per timestep
pub mod world; // the batched world: one env's episode, the parallel scheduler, the batch API

pub use error::{Error, Result};
pub use grid::{Action, Cell, Grid};
