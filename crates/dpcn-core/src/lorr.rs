//! League of Robot Runners problems (the LoRR Start-Kit's `example_problems/`) in dpcn's
//! model: a problem JSON names a map (MovingAI format, LoRR's characters: `E` endpoints
//! and `S` shelf-side cells are free), an agents file (a count, then one start cell per
//! line as a linear index `row * width + col`) and a tasks file (a count, then one task
//! per line: its errand cells, comma-separated linear indices, visited in order). Lines
//! starting with `#` are comments.
//!
//! LoRR simulates robots that turn, execution delays and a task scheduler; dpcn reads the
//! problem in its own four-move model. Goals come from the tasks by the Start-Kit's
//! round-robin assignment: agent i takes tasks i, i + N, i + 2N, ... and visits their
//! errands in order, so every agent's whole goal sequence is fixed by the files. Agents'
//! first goals must differ (one-shot MAPF: the goal; lifelong MAPF: the first of the
//! sequence): an agent's leading errands that an agent with a lower number already has
//! as its first goal are skipped.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::error::{Error, Result};
use crate::grid::{numbered_lines, Cell, Grid, MapChars};
use crate::instance::Instance;
use crate::lifelong::GoalSequences;
use crate::movingai::{parse_map_chars, read_text};

/// A LoRR problem as read: the map, every start of the agents file and every task.
#[derive(Debug, Clone)]
pub struct LorrProblem {
    pub grid: Arc<Grid>,
    /// The problem's team size (`teamSize`), at most the agents file's starts.
    pub team: usize,
    pub starts: Vec<Cell>,
    /// Each task's errand cells, in order.
    pub tasks: Vec<Vec<Cell>>,
    pub map_file: PathBuf,
}

/// Read a problem JSON and the files it names (relative to the JSON's folder).
pub fn read_problem(path: &Path) -> Result<LorrProblem> {
    let file = path.display().to_string();
    let text = read_text(path)?;
    let json: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::parse(&file, e.line(), format!("not a LoRR problem JSON: {e}")))?;
    let field = |key: &str| -> Result<&serde_json::Value> {
        json.get(key)
            .ok_or_else(|| Error::parse(&file, 1, format!("no field '{key}'")))
    };
    let name = |key: &str| -> Result<PathBuf> {
        let v = field(key)?
            .as_str()
            .ok_or_else(|| Error::parse(&file, 1, format!("field '{key}' is not a file name")))?;
        Ok(path.parent().unwrap_or(Path::new(".")).join(v))
    };
    let team = field("teamSize")?
        .as_u64()
        .filter(|&n| n >= 1)
        .ok_or_else(|| Error::parse(&file, 1, "field 'teamSize' is not a positive integer"))?;
    let map_file = name("mapFile")?;
    let map_name = map_file.display().to_string();
    let grid = Arc::new(parse_map_chars(
        &read_text(&map_file)?,
        MapChars::Lorr,
        &map_name,
    )?);
    let agents_file = name("agentFile")?;
    let starts: Vec<Cell> = read_cell_lists(&agents_file, &grid)?
        .into_iter()
        .map(|(line, cells)| match cells[..] {
            [c] => Ok(c),
            _ => Err(Error::parse(
                &agents_file.display().to_string(),
                line,
                "expected one start cell",
            )),
        })
        .collect::<Result<_>>()?;
    let team = team as usize;
    if team > starts.len() {
        return Err(Error::parse(
            &file,
            1,
            format!(
                "teamSize {team} but {} holds {} starts",
                agents_file.display(),
                starts.len()
            ),
        ));
    }
    let tasks_file = name("taskFile")?;
    let tasks: Vec<Vec<Cell>> = read_cell_lists(&tasks_file, &grid)?
        .into_iter()
        .map(|(_, cells)| cells)
        .collect();
    if tasks.len() < team {
        return Err(Error::parse(
            &tasks_file.display().to_string(),
            1,
            format!(
                "{} tasks for a team of {team}: round-robin assignment needs one per agent",
                tasks.len()
            ),
        ));
    }
    Ok(LorrProblem {
        grid,
        team,
        starts,
        tasks,
        map_file,
    })
}

/// The lines of an agents or tasks file after its count: (line number, cells), every
/// cell a free cell of `grid`; the count must match the lines that follow.
fn read_cell_lists(path: &Path, grid: &Grid) -> Result<Vec<(usize, Vec<Cell>)>> {
    let file = path.display().to_string();
    let text = read_text(path)?;
    let mut lines = numbered_lines(&text).filter(|(_, l)| {
        let t = l.trim();
        !t.is_empty() && !t.starts_with('#')
    });
    let Some((n_line, count)) = lines.next() else {
        return Err(Error::parse(&file, 1, "empty: expected a count"));
    };
    let count: usize = count.trim().parse().map_err(|_| {
        Error::parse(
            &file,
            n_line,
            format!("expected a count, got '{}'", count.trim()),
        )
    })?;
    let mut out = Vec::with_capacity(count.min(text.len()));
    for (line, l) in lines {
        let mut cells = Vec::new();
        for tok in l.split(',') {
            let tok = tok.trim();
            let c: usize = tok.parse().map_err(|_| {
                Error::parse(&file, line, format!("expected a cell index, got '{tok}'"))
            })?;
            if c >= grid.cells() || !grid.is_free(c as Cell) {
                let what = if c >= grid.cells() {
                    format!("outside the {}x{} map", grid.height, grid.width)
                } else {
                    let (r, col) = grid.row_col(c as Cell);
                    format!("an obstacle (row {r}, col {col})")
                };
                return Err(Error::parse(&file, line, format!("cell {c} is {what}")));
            }
            cells.push(c as Cell);
        }
        out.push((line, cells));
    }
    if out.len() != count {
        return Err(Error::parse(
            &file,
            n_line,
            format!("the count says {count} but {} lines follow", out.len()),
        ));
    }
    Ok(out)
}

impl LorrProblem {
    /// Every agent's goal sequence under round-robin assignment (the module comment),
    /// leading errands taken as a lower-numbered agent's first goal skipped.
    pub fn sequences(&self, agents: usize) -> Result<GoalSequences> {
        let n = agents;
        let mut first_of = vec![u32::MAX; self.grid.cells()];
        let mut lists = Vec::with_capacity(n);
        for i in 0..n {
            let mut seq: Vec<Cell> = (i..self.tasks.len())
                .step_by(n)
                .flat_map(|k| self.tasks[k].iter().copied())
                .collect();
            let Some(skip) = seq.iter().position(|&c| first_of[c as usize] == u32::MAX) else {
                return Err(Error::config(
                    "tasks",
                    i,
                    format!("agent {i}: every errand of its tasks is another agent's first goal"),
                ));
            };
            seq.drain(..skip);
            first_of[seq[0] as usize] = i as u32;
            lists.push(seq);
        }
        Ok(GoalSequences::from_lists(&lists))
    }

    /// The first `agents` agents (None: the team) with their first goals, and their
    /// goal sequences.
    pub fn instance(&self, agents: Option<usize>) -> Result<(Instance, GoalSequences)> {
        let n = agents.unwrap_or(self.team);
        if n == 0 || n > self.starts.len() {
            return Err(Error::config(
                "agents",
                n,
                format!("the problem has {} starts", self.starts.len()),
            ));
        }
        let seq = self.sequences(n)?;
        let inst = Instance {
            grid: self.grid.clone(),
            starts: self.starts[..n].to_vec(),
            goals: (0..n).map(|i| seq.of(i)[0]).collect(),
        };
        inst.validate()?;
        Ok((inst, seq))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) {
        std::fs::write(dir.join(name), text).unwrap();
    }

    fn problem(dir: &Path, team: usize, agents: &str, tasks: &str) -> Result<LorrProblem> {
        // 2 x 4: E . S @ / . . . E  (E and S are free in LoRR's maps)
        write(
            dir,
            "m.map",
            "type octile\nheight 2\nwidth 4\nmap\nE.S@\n...E\n",
        );
        write(dir, "a.agents", agents);
        write(dir, "t.tasks", tasks);
        let json = format!(
            r#"{{"mapFile": "m.map", "agentFile": "a.agents", "taskFile": "t.tasks", "teamSize": {team}}}"#
        );
        write(dir, "p.json", &json);
        read_problem(&dir.join("p.json"))
    }

    /// A scratch folder of one test, removed when the test ends (passed or not).
    struct Tmp(PathBuf);

    impl std::ops::Deref for Tmp {
        type Target = Path;
        fn deref(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for Tmp {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn tmp(name: &str) -> Tmp {
        let d = std::env::temp_dir().join(format!("dpcn-lorr-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        Tmp(d)
    }

    #[test]
    fn reads_a_problem_and_assigns_tasks_round_robin() {
        let d = tmp("ok");
        let p = problem(&d, 2, "# v\n3\n4\n5\n1\n", "3\n0,2\n7,0\n2,7,1\n").unwrap();
        assert_eq!(p.grid.free_cells(), 7);
        assert_eq!((p.team, p.starts.clone()), (2, vec![4, 5, 1]));
        let (inst, seq) = p.instance(None).unwrap();
        // agent 0: tasks 0 and 2 -> 0, 2, 2, 7, 1; agent 1: task 1 -> 7, 0
        assert_eq!(seq.of(0), &[0, 2, 2, 7, 1]);
        assert_eq!(seq.of(1), &[7, 0]);
        assert_eq!((inst.starts, inst.goals), (vec![4, 5], vec![0, 7]));
        // three agents: agent 2 takes task 2, whose first errand 2 is free as a goal
        let (inst, seq) = p.instance(Some(3)).unwrap();
        assert_eq!(inst.goals, vec![0, 7, 2]);
        assert_eq!(seq.of(0), &[0, 2]);
    }

    #[test]
    fn a_shared_first_errand_is_skipped_for_the_later_agent() {
        let d = tmp("shared");
        let p = problem(&d, 2, "2\n4\n5\n", "2\n0,2\n0,6\n").unwrap();
        let (inst, seq) = p.instance(None).unwrap();
        assert_eq!(inst.goals, vec![0, 6]);
        assert_eq!(seq.of(1), &[6]);
        let p = problem(&d, 2, "2\n4\n5\n", "2\n0,2\n0\n").unwrap();
        let e = p.instance(None).unwrap_err().to_string();
        assert!(e.contains("agent 1: every errand"), "{e}");
    }

    #[test]
    fn bad_files_name_the_file_line_and_value() {
        let d = tmp("bad");
        let cases = [
            (
                2,
                "2\n4\n3\n",
                "2\n0\n1\n",
                "a.agents:3",
                "cell 3 is an obstacle",
            ),
            (
                2,
                "2\n4\n99\n",
                "2\n0\n1\n",
                "a.agents:3",
                "outside the 2x4 map",
            ),
            (
                2,
                "3\n4\n5\n",
                "2\n0\n1\n",
                "a.agents:1",
                "count says 3 but 2",
            ),
            (3, "2\n4\n5\n", "3\n0\n1\n2\n", "p.json:1", "teamSize 3 but"),
            (
                2,
                "2\n4\n5\n",
                "1\n0\n",
                "t.tasks:1",
                "1 tasks for a team of 2",
            ),
            (
                2,
                "2\n4\n5\n",
                "2\n0,x\n1\n",
                "t.tasks:2",
                "expected a cell index, got 'x'",
            ),
            (2, "two\n", "2\n0\n1\n", "a.agents:1", "expected a count"),
        ];
        for (team, agents, tasks, at, what) in cases {
            let e = problem(&d, team, agents, tasks).unwrap_err().to_string();
            assert!(
                e.contains(at) && e.contains(what),
                "{e} (wanted {at}: {what})"
            );
        }
        write(&d, "m.map", "type octile\nheight 1\nwidth 2\nmap\n.X\n");
        let e = read_problem(&d.join("p.json")).unwrap_err().to_string();
        assert!(
            e.contains("m.map:5") && e.contains("expected one of . E S @ T"),
            "{e}"
        );
        write(&d, "p.json", "{\"mapFile\": 3}");
        let e = read_problem(&d.join("p.json")).unwrap_err().to_string();
        assert!(e.contains("teamSize"), "{e}");
    }
}
