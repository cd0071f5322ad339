//! The in-process reference loop for any run ([`RunConfig`]), at the
//! loop's capacity, and the CSV a slave's `--trace` writes of it: the
//! ground truth a multi-process run of any model reproduces bit for bit.

use crate::loop_side::{Master, Slave};
use crate::pwa_integrate::{InputVector, StateVector};
use crate::run_config::RunConfig;
use nalgebra::DMatrix;

/// One tick of the loop, as the trace prints it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopTick {
    pub k: u64,
    pub t: f64,
    pub x: StateVector,
    pub y: StateVector,
    pub u: InputVector,
    pub v: InputVector,
    pub mode_x: u32,
    pub mode_y: u32,
}

/// How many of the capacity's entries a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dimensions {
    pub states: usize,
    pub inputs: usize,
}

impl Dimensions {
    pub fn of(run: &RunConfig) -> Self {
        let model = run.model();
        Self {
            states: model.n_states(),
            inputs: model.n_inputs(),
        }
    }

    /// `t,x1..xn,y1..yn,u,v,mode_x,mode_y` (u1..um, v1..vm past one
    /// input): the paper's trace header for its 4 states and 1 input.
    pub fn csv_header(&self) -> String {
        let numbered = |name: &str, count: usize| -> Vec<String> {
            if count == 1 && (name == "u" || name == "v") {
                return vec![name.to_string()];
            }
            (1..=count).map(|i| format!("{name}{i}")).collect()
        };
        let mut columns = vec!["t".to_string()];
        columns.extend(numbered("x", self.states));
        columns.extend(numbered("y", self.states));
        columns.extend(numbered("u", self.inputs));
        columns.extend(numbered("v", self.inputs));
        columns.extend(["mode_x".to_string(), "mode_y".to_string()]);
        columns.join(",")
    }

    /// A CSV row; shortest round-trip formatting keeps every bit.
    pub fn csv_row(&self, tick: &LoopTick) -> String {
        let mut row = format!("{}", tick.t);
        let (n, m) = (self.states, self.inputs);
        let values = (tick.x.iter().take(n))
            .chain(tick.y.iter().take(n))
            .chain(tick.u.iter().take(m))
            .chain(tick.v.iter().take(m));
        for value in values {
            row.push_str(&format!(",{value}"));
        }
        row.push_str(&format!(",{},{}", tick.mode_x, tick.mode_y));
        row
    }
}

/// The reference loop; iterate it for ticks 0..=last_tick.
#[derive(Debug, Clone)]
pub struct LoopSimulation {
    master: Master,
    slave: Slave,
    last_tick: u64,
    done: bool,
    /// Ticks on which the slave's plant keeps the input it has (a replay of
    /// `tandem-slave --late-input hold`), ascending.
    held: Vec<u64>,
    next_held: usize,
    /// The input the slave's plant got last.
    applied: InputVector,
}

impl LoopSimulation {
    pub fn new(run: &RunConfig, k: &DMatrix<f64>) -> Self {
        Self {
            master: Master::new(run),
            slave: Slave::new(run, k),
            last_tick: run.timing().last_tick(),
            done: false,
            held: Vec::new(),
            next_held: 0,
            applied: InputVector::zeros(),
        }
    }

    /// The loop as a `--late-input hold` run went: on each tick of `held`
    /// (a recording's held answers) the slave's plant keeps the input it
    /// already has instead of that tick's v.
    pub fn replaying_held(
        run: &RunConfig,
        k: &DMatrix<f64>,
        held: impl IntoIterator<Item = u64>,
    ) -> Self {
        let mut held: Vec<u64> = held.into_iter().collect();
        held.sort_unstable();
        held.dedup();
        Self {
            held,
            ..Self::new(run, k)
        }
    }

    /// Whether tick `k` is held; ticks come in order.
    fn is_held(&mut self, k: u64) -> bool {
        while self.held.get(self.next_held).is_some_and(|&h| h < k) {
            self.next_held += 1;
        }
        self.held.get(self.next_held) == Some(&k)
    }
}

impl LoopTick {
    /// e_k = y_k - x_k.
    pub fn error(&self) -> StateVector {
        self.y - self.x
    }
}

impl Iterator for LoopSimulation {
    type Item = LoopTick;

    // Inlined into the caller's loop, the tick is built where it is used
    // instead of copied out (a memmove was 12 % of the reference loop).
    #[inline]
    fn next(&mut self) -> Option<LoopTick> {
        if self.done {
            return None;
        }
        let (x, u) = (self.master.state(), self.master.input());
        let v = self.slave.control(&x, &u);
        let tick = LoopTick {
            k: self.master.tick(),
            t: self.master.time(),
            x,
            y: self.slave.state(),
            u,
            v,
            mode_x: self.master.mode(),
            mode_y: self.slave.mode(),
        };
        if tick.k >= self.last_tick {
            self.done = true;
        } else {
            let applied = if self.is_held(tick.k) {
                self.applied
            } else {
                v
            };
            self.master.advance();
            self.slave.advance(&applied);
            self.applied = applied;
        }
        Some(tick)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model_config::ModelConfig;
    use std::path::Path;

    fn model_run(config: &str) -> RunConfig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../config")
            .join(config);
        RunConfig::of_model(ModelConfig::load(&path).unwrap())
    }

    #[test]
    fn the_paper_s_trace_has_the_family_s_columns() {
        let run = RunConfig::paper();
        assert_eq!(
            Dimensions::of(&run).csv_header(),
            "t,x1,x2,x3,x4,y1,y2,y3,y4,u,v,mode_x,mode_y"
        );
    }

    #[test]
    fn chua_s_slave_synchronizes_and_the_padding_stays_zero() {
        let run = model_run("chua.toml");
        // Cancels the x2 coupling and damps e1 at 18.7/s; (e2, e3) then
        // decays at 0.5/s: e^-10 over the 20 s run.
        let k = DMatrix::from_row_slice(1, 3, &[-20.0, -9.0, 0.0]);
        let ticks: Vec<LoopTick> = LoopSimulation::new(&run, &k).collect();
        assert_eq!(ticks.len(), 20_001);
        let first = (ticks[0].y - ticks[0].x).norm();
        let last = ticks.last().unwrap();
        assert!(
            (last.y - last.x).norm() < 1e-4 * first,
            "{}",
            (last.y - last.x).norm()
        );
        let modes: std::collections::BTreeSet<u32> = ticks.iter().map(|t| t.mode_x).collect();
        assert_eq!(modes.into_iter().collect::<Vec<_>>(), [1, 2, 3]);
        for tick in &ticks {
            assert!(
                tick.x
                    .iter()
                    .skip(3)
                    .chain(tick.y.iter().skip(3))
                    .all(|&v| v == 0.0)
            );
            assert!(
                tick.u
                    .iter()
                    .skip(1)
                    .chain(tick.v.iter().skip(1))
                    .all(|&v| v == 0.0)
            );
        }
        assert_eq!(
            Dimensions::of(&run).csv_header(),
            "t,x1,x2,x3,y1,y2,y3,u,v,mode_x,mode_y"
        );
    }
}
