//! The world's negotiation calls: intentions, conflict sets, winners, resolution, one
//! call per round from Python or all rounds in the core (appendix B).

use std::sync::atomic::{AtomicUsize, Ordering};

use super::par::{for_each as for_each_env, SharedMut};
use super::*;

impl World {
    /// Choose intentions from p_i (sampled or argmax) and begin negotiation.
    pub fn intend(&mut self, probs: &[f32], sample: bool) -> Result<()> {
        self.check_agent_buf("probs", probs.len(), NUM_ACTIONS)?;
        let (cfg, offsets, work) = (&self.cfg, &self.offsets, self.work(WORK_INTEND_NS));
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            if !env.active {
                return Ok(());
            }
            let (a, n) = (offsets[env.index], env.agents);
            env.intend(
                cfg,
                &probs[a * NUM_ACTIONS..(a + n) * NUM_ACTIONS],
                sample,
                a,
            )
        })
    }

    /// Advance every env's negotiation to its next decision round and write the
    /// decision sets, flattened over envs: `env[k]`, `members[k*5..k*5+5]` (global agent
    /// ids ascending, -1 padding), `kind[k]` (0 vertex, 1 edge), `cell[k]` (flat cell).
    /// Buffers hold at least `num_agents()` sets. Returns the number of sets; 0 means
    /// negotiation is over in every env.
    pub fn conflict_sets(
        &mut self,
        env_out: &mut [i32],
        members_out: &mut [i32],
        kind_out: &mut [i32],
        cell_out: &mut [i32],
    ) -> Result<usize> {
        let cap = self.num_agents();
        ensure_len("set_env", env_out.len(), cap)?;
        ensure_len("set_members", members_out.len(), cap * MAX_SET)?;
        ensure_len("set_kind", kind_out.len(), cap)?;
        ensure_len("set_cell", cell_out.len(), cap)?;
        for env in &self.envs {
            env.check_intended("conflict_sets")?;
        }
        let (cfg, work) = (&self.cfg, self.work(WORK_NEGOTIATE_NS));
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            if env.active && env.neg.phase == Phase::Idle {
                env.next_decisions(cfg);
            }
            Ok(())
        })?;
        self.set_offsets[0] = 0;
        for (e, env) in self.envs.iter().enumerate() {
            let k = if env.active && env.neg.phase == Phase::Pending {
                env.neg.decisions.len()
            } else {
                0
            };
            self.set_offsets[e + 1] = self.set_offsets[e] + k;
        }
        let total = *self.set_offsets.last().unwrap();
        if total > cap {
            // Each agent sits in at most one vertex and one edge set, and every set has
            // two or more members, so this cannot happen; fail loudly if it does.
            return Err(Error::Shape {
                name: "set_env".into(),
                expected: total,
                actual: cap,
            });
        }
        for env in &self.envs {
            let base = self.set_offsets[env.index];
            if self.set_offsets[env.index + 1] == base {
                continue;
            }
            let off = self.offsets[env.index];
            for (k, &d) in env.neg.decisions.iter().enumerate() {
                let s = &env.neg.sets[d as usize];
                let row = base + k;
                env_out[row] = env.index as i32;
                kind_out[row] = s.kind as i32;
                cell_out[row] = s.cell as i32;
                for m in 0..MAX_SET {
                    members_out[row * MAX_SET + m] = if m < s.len as usize {
                        (off + s.members[m] as usize) as i32
                    } else {
                        -1
                    };
                }
            }
        }
        Ok(total)
    }

    /// Winners of the pending decision sets by a fixed rule, as member indices.
    pub fn builtin_winners(&mut self, rule: WinnerRule, out: &mut [i32]) -> Result<()> {
        fixed_rule_only(
            rule,
            "PNSE winners come from the network; use a fixed rule here",
        )?;
        let total = *self.set_offsets.last().unwrap();
        ensure_len("winners", out.len(), total)?;
        let w = SharedMut::new(out);
        let (cfg, so, work) = (&self.cfg, &self.set_offsets, total * WORK_WINNER_NS);
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            let (a, n) = (so[env.index], so[env.index + 1] - so[env.index]);
            if n == 0 {
                return Ok(());
            }
            let mut tmp = [0u8; 64];
            let mut big = Vec::new();
            let buf: &mut [u8] = if n <= tmp.len() {
                &mut tmp[..n]
            } else {
                big.resize(n, 0);
                &mut big
            };
            env.builtin_winners(cfg, rule, buf);
            // SAFETY: disjoint per-env ranges of the winners buffer.
            let ws = unsafe { w.range(a, n) };
            for (o, &b) in ws.iter_mut().zip(buf.iter()) {
                *o = b as i32;
            }
            Ok(())
        })
    }

    /// Apply winners (member indices, one per set handed out by `conflict_sets`).
    pub fn resolve(&mut self, winners: &[i32]) -> Result<()> {
        let total = *self.set_offsets.last().unwrap();
        ensure_len("winners", winners.len(), total)?;
        for (k, &w) in winners.iter().enumerate() {
            if !(0..MAX_SET as i32).contains(&w) {
                return Err(Error::value(
                    "winners",
                    k,
                    format!("winner index {w} is not a member index (0..5)"),
                ));
            }
        }
        // Check member counts up front so an error leaves no env half-resolved.
        for env in &self.envs {
            let (a, b) = (self.set_offsets[env.index], self.set_offsets[env.index + 1]);
            for (k, &d) in env.neg.decisions.iter().enumerate().take(b - a) {
                let len = env.neg.sets[d as usize].len as i32;
                if winners[a + k] >= len {
                    return Err(Error::value(
                        "winners",
                        a + k,
                        format!(
                            "winner index {} but conflict set {} has {len} members",
                            winners[a + k],
                            a + k
                        ),
                    ));
                }
            }
        }
        let (cfg, so, work) = (&self.cfg, &self.set_offsets, total * WORK_WINNER_NS);
        let r = for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            let (a, b) = (so[env.index], so[env.index + 1]);
            if a == b {
                return Ok(());
            }
            let mut tmp = [0u8; 64];
            let mut big = Vec::new();
            let buf: &mut [u8] = if b - a <= tmp.len() {
                &mut tmp[..b - a]
            } else {
                big.resize(b - a, 0);
                &mut big
            };
            for (o, &w) in buf.iter_mut().zip(&winners[a..b]) {
                *o = w as u8;
            }
            env.apply_winners(cfg, buf)
        });
        self.set_offsets.fill(0);
        r
    }

    /// Run the whole negotiation with a fixed rule in every env. Returns the decision
    /// rounds of the env that needed most: what driving it round by round
    /// (`conflict_sets` -> `builtin_winners` -> `resolve`) takes, with the same result.
    pub fn negotiate(&mut self, rule: WinnerRule) -> Result<usize> {
        fixed_rule_only(
            rule,
            "PNSE winners come from the network; drive negotiation round by round",
        )?;
        for env in &self.envs {
            env.check_intended("negotiate")?;
        }
        let (cfg, work) = (&self.cfg, self.work(WORK_NEGOTIATE_NS));
        let most = AtomicUsize::new(0);
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            if env.active {
                most.fetch_max(env.negotiate(cfg, rule), Ordering::Relaxed);
            }
            Ok(())
        })?;
        Ok(most.into_inner())
    }
}
