//! LaCAM*'s refinement of the sum of costs (Okumura, "LaCAM*", IJCAI 2023, and
//! "Engineering LaCAM*", AAMAS 2024; `lacam::Options::refine`): each node's cost from
//! the start `g` and sum-of-costs lower bound `h`, the graph of transitions between
//! explored configurations, the rewriting of parents when a cheaper way to a
//! configuration appears, and the best plan found so far.
//!
//! The cost of a transition counts the agents that pay at that step: all but those
//! resting on their goals before and after it (lacam3's edge cost; its sum over a plan is
//! the plan's "sum of loss", never above its sum of costs). The search prunes nodes
//! whose `g + h` cannot beat the goal's `g`; the plan kept is the one of lowest sum of
//! costs among the plans to the goal that rewriting produced.

use std::time::Instant;

use crate::dist::DistTable;
use crate::grid::{Cell, NONE};
use crate::rng::Rng;

use super::Lacam;

/// An undirected transition of the explored graph, stored once per direction: moves
/// are reversible, so a step from `a` to `b` is also one from `b` to `a`, at the same
/// cost.
#[derive(Debug, Clone, Copy)]
pub(super) struct Edge {
    to: u32,
    cost: u32,
    /// Next transition out of the same node (NONE: the last).
    next: u32,
}

/// After the first solution, the chance per iteration that the search continues from a
/// random node on the stack rather than its top, and the chance that a transition to a
/// known configuration sends the search back to the start rather than there (lacam3's
/// random insertions, 0.01 and 0.1): both keep the depth-first search from spending the
/// budget around one branch.
const RANDOM_NODE: f32 = 0.01;
const RANDOM_RESTART: f32 = 0.1;

/// The first and the best plan of a refined search: sum of costs and seconds since the
/// search began.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct Found {
    pub first_soc: u32,
    pub first_s: f64,
    pub best_soc: u32,
    pub best_s: f64,
}

impl Lacam {
    /// Node `node`'s sum-of-costs lower bound (its agents' distances to their goals),
    /// its cost from the start through `parent` (the root: 0), and an empty transition
    /// list, linked to the parent's when it has one.
    pub(super) fn push_refine_data(
        &mut self,
        dist: &DistTable,
        goals: &[Cell],
        node: u32,
        parent: u32,
    ) {
        let n = self.n;
        let q = &self.configs[node as usize * n..(node as usize + 1) * n];
        let h = (0..n).map(|i| dist.dist(i, q[i])).sum();
        self.h.push(h);
        self.adj_head.push(NONE);
        if parent == NONE {
            self.g.push(0);
        } else {
            let cost = self.edge_cost(goals, parent, node);
            self.g.push(self.g[parent as usize] + cost);
            self.link(parent, node, cost);
        }
    }

    /// Agents that pay for the step between the configurations of `a` and `b`.
    fn edge_cost(&self, goals: &[Cell], a: u32, b: u32) -> u32 {
        let n = self.n;
        let qa = &self.configs[a as usize * n..(a as usize + 1) * n];
        let qb = &self.configs[b as usize * n..(b as usize + 1) * n];
        (0..n)
            .filter(|&i| qa[i] != goals[i] || qb[i] != goals[i])
            .count() as u32
    }

    /// Whether a plan through `node` could cost less than the one to `goal`.
    pub(super) fn may_improve(&self, node: u32, goal: u32) -> bool {
        (self.g[node as usize] as u64 + self.h[node as usize] as u64) < self.g[goal as usize] as u64
    }

    fn link(&mut self, a: u32, b: u32, cost: u32) {
        for (from, to) in [(a, b), (b, a)] {
            let e = self.edges.len() as u32;
            self.edges.push(Edge {
                to,
                cost,
                next: self.adj_head[from as usize],
            });
            self.adj_head[from as usize] = e;
        }
    }

    /// LaCAM*'s parent rewriting after the search stepped from `from` to the known
    /// node `to`: record the transition (once), then lower every cost it makes lower
    /// over the explored graph (a label-correcting pass from both ends). Nodes that
    /// became promising again go back on the stack. True when the goal's cost fell.
    pub(super) fn rewire(&mut self, goals: &[Cell], from: u32, to: u32, goal: u32) -> bool {
        let mut e = self.adj_head[from as usize];
        while e != NONE && self.edges[e as usize].to != to {
            e = self.edges[e as usize].next;
        }
        if e == NONE {
            let cost = self.edge_cost(goals, from, to);
            self.link(from, to, cost);
        }
        let mut improved = false;
        self.rewire_queue.clear();
        self.rewire_queue.push_back(from);
        self.rewire_queue.push_back(to);
        while let Some(u) = self.rewire_queue.pop_front() {
            let mut e = self.adj_head[u as usize];
            while e != NONE {
                let Edge { to: v, cost, next } = self.edges[e as usize];
                let g = self.g[u as usize] + cost;
                if g < self.g[v as usize] {
                    self.g[v as usize] = g;
                    self.parent[v as usize] = u;
                    self.rewire_queue.push_back(v);
                    if v == goal {
                        improved = true;
                    } else if goal != NONE && self.may_improve(v, goal) {
                        self.open.push(v);
                    }
                }
                e = next;
            }
        }
        improved
    }

    /// After the first solution: the node to continue from, usually the top of the
    /// stack, now and then a random one on it (lacam3's random insertion).
    pub(super) fn pick_open(&self, goal: u32, rng: &mut Rng) -> Option<usize> {
        let len = self.open.len();
        if len == 0 {
            return None;
        }
        if goal != NONE && self.options.refine && rng.next_f32() < RANDOM_NODE {
            return Some(rng.below(len as u64) as usize);
        }
        Some(len - 1)
    }

    /// The node to go back to after a transition to the known node `old`: `old`, or
    /// after the first solution now and then the start (lacam3's random restart).
    pub(super) fn back_to(&self, old: u32, goal: u32, rng: &mut Rng) -> u32 {
        if goal != NONE && self.options.refine && rng.next_f32() < RANDOM_RESTART {
            0
        } else {
            old
        }
    }

    /// The goal node's current plan: keep it when it beats the best plan so far (or it
    /// is the first; [`Lacam::plan_key`]), with the time since `t0`.
    pub(super) fn offer_plan(&mut self, goal: u32, goals: &[Cell], t0: Instant) {
        let soc = self.chain_soc(goal, goals);
        let s = t0.elapsed().as_secs_f64();
        let better = self.plan_key(self.chain.len(), soc as u64)
            < self.plan_key(self.plan_steps(), self.found.best_soc as u64);
        if self.plan.is_empty() {
            self.found = Found {
                first_soc: soc,
                first_s: s,
                best_soc: soc,
                best_s: s,
            };
        } else if better {
            self.found.best_soc = soc;
            self.found.best_s = s;
        } else {
            return;
        }
        self.write_plan(goal);
        self.reload_refiner = true;
        if self.first_steps == 0 {
            self.first_steps = self.plan_steps();
        }
    }

    /// Sum of costs of the plan from the root to `node` (each agent's first timestep
    /// from which it stays on its goal), as lacam3 counts it.
    fn chain_soc(&mut self, node: u32, goals: &[Cell]) -> u32 {
        let n = self.n;
        self.chain.clear();
        let mut k = node;
        while k != NONE {
            self.chain.push(k);
            k = self.parent[k as usize];
        }
        // chain[0] is the last configuration; chain[j] the one at timestep len-1-j.
        let len = self.chain.len();
        self.agent_done.clear();
        self.agent_done.resize(n, false);
        let (mut soc, mut left) = (0u32, n);
        for (j, &k) in self.chain.iter().enumerate() {
            let q = &self.configs[k as usize * n..(k as usize + 1) * n];
            for i in 0..n {
                if !self.agent_done[i] && q[i] != goals[i] {
                    self.agent_done[i] = true;
                    soc += (len - j) as u32;
                    left -= 1;
                }
            }
            if left == 0 {
                break;
            }
        }
        soc
    }
}
