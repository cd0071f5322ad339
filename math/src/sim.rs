//! The whole digital loop of docs/model.md in one process: the ground truth that
//! the multi-process loop reproduces bit for bit. Master and slave processes
//! use the same [`MasterSide`] and [`SlaveSide`], so equality is by
//! construction of the arithmetic, and the tests check it sample for sample.

use crate::config::{Config, Timing};
use crate::integrate::{Integrator, StepReport};
use crate::model::{Drive, Gain, Mode, Plant, State};

/// The master: its plant, integrator and drive, at tick `k`.
#[derive(Debug, Clone)]
pub struct MasterSide {
    integrator: Integrator,
    drive: Drive,
    timing: Timing,
    state: State,
    tick: u64,
}

impl MasterSide {
    pub fn new(config: &Config) -> Self {
        Self {
            integrator: Integrator::new(Plant::new(config.plant), config.timing.period()),
            drive: config.drive,
            timing: config.timing,
            state: config.master_initial(),
            tick: 0,
        }
    }

    /// The master as it stood at tick `tick` in state `state` (a replay
    /// resuming from a recorded sample).
    pub fn resumed(config: &Config, tick: u64, state: State) -> Self {
        Self {
            state,
            tick,
            ..Self::new(config)
        }
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    pub fn time(&self) -> f64 {
        self.timing.tick_time(self.tick)
    }

    pub fn state(&self) -> &State {
        &self.state
    }

    /// u_k, the drive held over this tick.
    pub fn input(&self) -> f64 {
        self.drive.at(self.time())
    }

    pub fn mode(&self) -> Mode {
        self.integrator.plant().mode_of(&self.state)
    }

    /// Integrates to t_{k+1} with u_k held.
    pub fn advance(&mut self) -> StepReport {
        let input = self.input();
        let report = self.integrator.step(&mut self.state, input);
        self.tick += 1;
        report
    }
}

/// The slave: its plant, integrator and gain.
#[derive(Debug, Clone)]
pub struct SlaveSide {
    integrator: Integrator,
    gain: Gain,
    state: State,
}

impl SlaveSide {
    pub fn new(config: &Config, gain: Gain) -> Self {
        Self {
            integrator: Integrator::new(Plant::new(config.plant), config.timing.period()),
            gain,
            state: config.slave_initial(),
        }
    }

    /// The slave in state `state` (a replay resuming from a recorded sample).
    pub fn resumed(config: &Config, gain: Gain, state: State) -> Self {
        Self {
            state,
            ..Self::new(config, gain)
        }
    }

    pub fn state(&self) -> &State {
        &self.state
    }

    pub fn mode(&self) -> Mode {
        self.integrator.plant().mode_of(&self.state)
    }

    pub fn gain(&self) -> &Gain {
        &self.gain
    }

    /// e_k = y_k - x_k.
    pub fn error(&self, master_state: &State) -> State {
        self.state - master_state
    }

    /// v_k = u_k + K (y_k - x_k).
    pub fn control(&self, master_state: &State, master_input: f64) -> f64 {
        master_input + (self.gain * self.error(master_state))[0]
    }

    /// Integrates to t_{k+1} with `input` held.
    pub fn advance(&mut self, input: f64) -> StepReport {
        self.integrator.step(&mut self.state, input)
    }
}

/// One tick of the loop, as the CSV prints it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    pub k: u64,
    pub t: f64,
    pub x: State,
    pub y: State,
    pub u: f64,
    pub v: f64,
    pub mode_x: Mode,
    pub mode_y: Mode,
}

impl Tick {
    pub fn error(&self) -> State {
        self.y - self.x
    }

    pub const CSV_HEADER: &'static str = "t,x1,x2,x3,x4,y1,y2,y3,y4,u,v,mode_x,mode_y";

    /// A CSV row; `{:e}`-free shortest round-trip formatting keeps every bit.
    pub fn csv_row(&self) -> String {
        let mut row = format!("{}", self.t);
        for value in self.x.iter().chain(self.y.iter()) {
            row.push_str(&format!(",{value}"));
        }
        row.push_str(&format!(
            ",{},{},{},{}",
            self.u,
            self.v,
            self.mode_x.number(),
            self.mode_y.number()
        ));
        row
    }
}

/// The in-process reference loop; iterate it for ticks 0..=last_tick.
#[derive(Debug, Clone)]
pub struct Simulation {
    master: MasterSide,
    slave: SlaveSide,
    last_tick: u64,
    done: bool,
    /// Ticks on which the slave's plant keeps the input it has (a replay of
    /// `tandem-slave --late-input hold`), ascending.
    held: Vec<u64>,
    next_held: usize,
    /// The input the slave's plant got last.
    applied: f64,
}

impl Simulation {
    pub fn new(config: &Config, gain: Gain) -> Self {
        Self {
            master: MasterSide::new(config),
            slave: SlaveSide::new(config, gain),
            last_tick: config.timing.last_tick(),
            done: false,
            held: Vec::new(),
            next_held: 0,
            applied: 0.0,
        }
    }

    /// The loop as a `--late-input hold` run went: on each tick of `held`
    /// (a recording's held answers) the slave's plant keeps the input
    /// it already has instead of that tick's v.
    pub fn replaying_held(
        config: &Config,
        gain: Gain,
        held: impl IntoIterator<Item = u64>,
    ) -> Self {
        let mut held: Vec<u64> = held.into_iter().collect();
        held.sort_unstable();
        held.dedup();
        Self {
            held,
            ..Self::new(config, gain)
        }
    }

    /// Whether tick `k` is held; ticks come in order.
    fn is_held(&mut self, k: u64) -> bool {
        while self.held.get(self.next_held).is_some_and(|&h| h < k) {
            self.next_held += 1;
        }
        self.held.get(self.next_held) == Some(&k)
    }

    /// The whole run at once.
    pub fn run(config: &Config, gain: Gain) -> Vec<Tick> {
        Self::new(config, gain).collect()
    }

    /// The error norm at the tick nearest to each time in `times`.
    pub fn error_norms_at(config: &Config, gain: Gain, times: &[f64]) -> Vec<f64> {
        let ticks = Self::run(config, gain);
        times
            .iter()
            .map(|t| {
                let k = ((t * config.timing.rate_hz).round() as usize).min(ticks.len() - 1);
                ticks[k].error().norm()
            })
            .collect()
    }
}

impl Iterator for Simulation {
    type Item = Tick;

    fn next(&mut self) -> Option<Tick> {
        if self.done {
            return None;
        }
        let x = *self.master.state();
        let u = self.master.input();
        let v = self.slave.control(&x, u);
        let tick = Tick {
            k: self.master.tick(),
            t: self.master.time(),
            x,
            y: *self.slave.state(),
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
            self.slave.advance(applied);
            self.applied = applied;
        }
        Some(tick)
    }
}
