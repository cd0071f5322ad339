//! Master and slave of a run at the loop's fixed capacity ([`StateVector`],
//! [`InputVector`]: what the samples carry). Every run steps a model: a
//! model file's, or the paper's object its family config describes
//! ([`RunConfig::model`]), on [`FixedPwa`], which allocates nothing per step.

use crate::config::Timing;
use crate::pwa::{MAX_INPUTS, MAX_STATES, PwaModel};
use crate::pwa_integrate::{FixedPwa, InputVector, StateVector, state_vector};
use crate::pwa_scenario::InputDrive;
use crate::run_config::RunConfig;
use nalgebra::{DMatrix, SMatrix};

/// K at capacity: a model's m x n gain, zeros around it.
pub type GainMatrix = SMatrix<f64, MAX_INPUTS, MAX_STATES>;

/// The master: its model's dynamics, its drive per input, tick `k`.
#[derive(Debug, Clone)]
pub struct Master {
    dynamics: FixedPwa,
    drive: Vec<InputDrive>,
    timing: Timing,
    state: StateVector,
    /// u_k: the drive at this tick's time, evaluated once a tick.
    input: InputVector,
    /// The mode the last step ended in: the next lookup's first guess.
    mode_guess: usize,
    tick: u64,
}

impl Master {
    pub fn new(run: &RunConfig) -> Self {
        Self::of_model(run.model(), run.timing())
    }

    /// The master of `model`'s scenario at `timing`.
    pub fn of_model(model: &PwaModel, timing: &Timing) -> Self {
        Self::at_tick(
            model,
            timing,
            0,
            state_vector(&model.scenario.master_initial),
        )
    }

    fn at_tick(model: &PwaModel, timing: &Timing, tick: u64, state: StateVector) -> Self {
        let drive = model.scenario.drive.clone();
        Self {
            dynamics: FixedPwa::new(model, timing.period()),
            input: drive_at(&drive, timing.tick_time(tick)),
            drive,
            timing: *timing,
            state,
            mode_guess: 0,
            tick,
        }
    }

    /// The master at tick `tick` in state `state` (a replay resuming).
    pub fn resumed(run: &RunConfig, tick: u64, state: &StateVector) -> Self {
        Self::at_tick(run.model(), run.timing(), tick, *state)
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    pub fn time(&self) -> f64 {
        self.timing.tick_time(self.tick)
    }

    pub fn state(&self) -> StateVector {
        self.state
    }

    /// u_k, the drive held over this tick.
    pub fn input(&self) -> InputVector {
        self.input
    }

    /// The mode's number (1-based), as samples carry it.
    pub fn mode(&self) -> u32 {
        self.dynamics.sample_mode(&self.state, self.mode_guess) as u32 + 1
    }

    /// Integrates to t_{k+1} with u_k held; the crossings on the way.
    pub fn advance(&mut self) -> u32 {
        self.tick += 1;
        let step = self
            .dynamics
            .step(&mut self.state, &self.input, self.mode_guess);
        self.input = drive_at(&self.drive, self.time());
        self.mode_guess = step.mode;
        step.crossings
    }
}

/// Each input's drive at `t`, zeros past the model's inputs.
fn drive_at(drive: &[InputDrive], t: f64) -> InputVector {
    InputVector::from_fn(|i, _| drive.get(i).map_or(0.0, |d| d.at(t)))
}

/// The slave: its model's dynamics and the gain.
#[derive(Debug, Clone)]
pub struct Slave {
    dynamics: FixedPwa,
    gain: GainMatrix,
    state: StateVector,
    mode_guess: usize,
}

impl Slave {
    /// The slave with gain `k` (m x n of the run's model).
    pub fn new(run: &RunConfig, k: &DMatrix<f64>) -> Self {
        Self::of_model(run.model(), run.timing(), k)
    }

    /// The slave of `model`'s scenario at `timing` with gain `k`.
    pub fn of_model(model: &PwaModel, timing: &Timing, k: &DMatrix<f64>) -> Self {
        Self {
            dynamics: FixedPwa::new(model, timing.period()),
            gain: GainMatrix::from_fn(|i, j| k.get((i, j)).copied().unwrap_or(0.0)),
            state: state_vector(&model.scenario.slave_initial),
            mode_guess: 0,
        }
    }

    /// The slave with gain `k` in state `state` (a replay resuming).
    pub fn resumed(run: &RunConfig, k: &DMatrix<f64>, state: &StateVector) -> Self {
        Self {
            state: *state,
            ..Self::new(run, k)
        }
    }

    pub fn state(&self) -> StateVector {
        self.state
    }

    /// The mode's number (1-based), as samples carry it.
    pub fn mode(&self) -> u32 {
        self.dynamics.sample_mode(&self.state, self.mode_guess) as u32 + 1
    }

    /// e_k = y_k - x_k.
    pub fn error(&self, master_state: &StateVector) -> StateVector {
        self.state - master_state
    }

    /// v_k = u_k + K (y_k - x_k).
    pub fn control(&self, master_state: &StateVector, master_input: &InputVector) -> InputVector {
        master_input + self.gain * (self.state - master_state)
    }

    /// Integrates to t_{k+1} with `input` held; the crossings on the way.
    pub fn advance(&mut self, input: &InputVector) -> u32 {
        let step = self.dynamics.step(&mut self.state, input, self.mode_guess);
        self.mode_guess = step.mode;
        step.crossings
    }
}
