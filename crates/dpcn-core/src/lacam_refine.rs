//! LaCAM*'s refinement (Okumura, IJCAI 2023; `lacam::Options::refine`): each node's
//! makespan lower bound, the graph of transitions between explored configurations, and
//! the rewriting of parents when a shorter way to a configuration appears.

use crate::dist::DistTable;
use crate::grid::NONE;

use super::Lacam;

impl Lacam {
    /// Node `node`'s makespan lower bound and an empty transition list (refinement).
    pub(super) fn push_refine_data(&mut self, dist: &DistTable, node: u32) {
        let n = self.n;
        let q = &self.configs[node as usize * n..(node as usize + 1) * n];
        let h = (0..n).map(|i| dist.dist(i, q[i])).max().unwrap_or(0);
        self.h.push(h);
        self.adj_head.push(NONE);
    }

    /// Whether a plan through `node` could be shorter than the one to `goal`.
    pub(super) fn may_improve(&self, node: u32, goal: u32) -> bool {
        (self.depth[node as usize] as u64 + self.h[node as usize] as u64)
            < self.depth[goal as usize] as u64
    }

    pub(super) fn add_edge(&mut self, from: u32, to: u32) {
        let e = self.edges.len() as u32;
        self.edges.push((to, self.adj_head[from as usize]));
        self.adj_head[from as usize] = e;
    }

    /// LaCAM*'s parent rewriting after a transition out of `from` was added: shortest
    /// timesteps from the start over the explored transitions (unit costs, so a FIFO
    /// queue is Dijkstra). Nodes that became promising again go back on the stack.
    pub(super) fn rewire(&mut self, from: u32, goal: u32) {
        self.rewire_queue.clear();
        self.rewire_queue.push_back(from);
        while let Some(u) = self.rewire_queue.pop_front() {
            let g = self.depth[u as usize] + 1;
            let mut e = self.adj_head[u as usize];
            while e != NONE {
                let (v, next) = self.edges[e as usize];
                if g < self.depth[v as usize] {
                    self.depth[v as usize] = g;
                    self.parent[v as usize] = u;
                    self.rewire_queue.push_back(v);
                    if goal != NONE && v != goal && self.may_improve(v, goal) {
                        self.open.push(v);
                    }
                }
                e = next;
            }
        }
    }
}
