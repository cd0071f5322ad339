//! Master and slave of either kind of object at the loop's fixed capacity
//! ([`StateVector`], [`InputVector`]: what the samples carry). The family
//! runs its own [`MasterSide`] and [`SlaveSide`] unchanged, so the paper's
//! loop stays bit for bit what it was; a model file runs on [`FixedPwa`],
//! which allocates nothing per step.

use crate::model::{Gain, State};
use crate::model_config::ModelConfig;
use crate::pwa::{MAX_INPUTS, MAX_STATES};
use crate::pwa_integrate::{FixedPwa, InputVector, StateVector, state_vector};
use crate::pwa_scenario::InputDrive;
use crate::run_config::RunConfig;
use crate::sim::{MasterSide, SlaveSide};
use nalgebra::{DMatrix, SMatrix};

/// K at capacity: a model's m x n gain, zeros around it.
pub type GainMatrix = SMatrix<f64, MAX_INPUTS, MAX_STATES>;

fn family_state(x: &StateVector) -> State {
    State::new(x[0], x[1], x[2], x[3])
}

fn padded_state(x: &State) -> StateVector {
    StateVector::from_fn(|i, _| if i < 4 { x[i] } else { 0.0 })
}

fn padded_input(u: f64) -> InputVector {
    InputVector::from_fn(|i, _| if i == 0 { u } else { 0.0 })
}

/// A model's master: its dynamics, its drive per input, tick `k`.
#[derive(Debug, Clone)]
pub struct ModelMaster {
    dynamics: FixedPwa,
    drive: Vec<InputDrive>,
    rate_hz: f64,
    state: StateVector,
    /// The mode the last step ended in: the next lookup's first guess.
    mode_guess: usize,
    tick: u64,
}

impl ModelMaster {
    pub fn new(config: &ModelConfig) -> Self {
        Self {
            dynamics: FixedPwa::new(&config.model, config.timing.period()),
            drive: config.model.scenario.drive.clone(),
            rate_hz: config.timing.rate_hz,
            state: state_vector(&config.model.scenario.master_initial),
            mode_guess: 0,
            tick: 0,
        }
    }

    fn time(&self) -> f64 {
        self.tick as f64 / self.rate_hz
    }

    fn input(&self) -> InputVector {
        let t = self.time();
        InputVector::from_fn(|i, _| self.drive.get(i).map_or(0.0, |d| d.at(t)))
    }
}

/// A model's slave: its dynamics and gain.
#[derive(Debug, Clone)]
pub struct ModelSlave {
    dynamics: FixedPwa,
    gain: GainMatrix,
    state: StateVector,
    mode_guess: usize,
}

/// The master of a run (one per process, made once: the family's
/// precomputed maps are larger than a model's handle to its own).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Master {
    Family(MasterSide),
    Model(ModelMaster),
}

impl Master {
    pub fn new(run: &RunConfig) -> Self {
        match run {
            RunConfig::Family(config) => Self::Family(MasterSide::new(config)),
            RunConfig::Model(config) => Self::Model(ModelMaster::new(config)),
        }
    }

    /// The master at tick `tick` in state `state` (a replay resuming).
    pub fn resumed(run: &RunConfig, tick: u64, state: &StateVector) -> Self {
        match (Self::new(run), run) {
            (Self::Family(_), RunConfig::Family(config)) => {
                Self::Family(MasterSide::resumed(config, tick, family_state(state)))
            }
            (Self::Model(master), _) => Self::Model(ModelMaster {
                state: *state,
                tick,
                ..master
            }),
            (master, _) => master,
        }
    }

    pub fn tick(&self) -> u64 {
        match self {
            Self::Family(m) => m.tick(),
            Self::Model(m) => m.tick,
        }
    }

    pub fn time(&self) -> f64 {
        match self {
            Self::Family(m) => m.time(),
            Self::Model(m) => m.time(),
        }
    }

    pub fn state(&self) -> StateVector {
        match self {
            Self::Family(m) => padded_state(m.state()),
            Self::Model(m) => m.state,
        }
    }

    /// u_k, the drive held over this tick.
    pub fn input(&self) -> InputVector {
        match self {
            Self::Family(m) => padded_input(m.input()),
            Self::Model(m) => m.input(),
        }
    }

    /// The mode's number (1-based), as samples carry it.
    pub fn mode(&self) -> u32 {
        match self {
            Self::Family(m) => m.mode().number(),
            Self::Model(m) => mode_number(&m.dynamics, &m.state, m.mode_guess),
        }
    }

    /// Integrates to t_{k+1} with u_k held; the crossings on the way.
    pub fn advance(&mut self) -> u32 {
        match self {
            Self::Family(m) => m.advance().crossings,
            Self::Model(m) => {
                let input = m.input();
                m.tick += 1;
                let step = m.dynamics.step(&mut m.state, &input, m.mode_guess);
                m.mode_guess = step.mode;
                step.crossings
            }
        }
    }
}

/// The cell that holds `x`, numbered from 1; on a boundary, the one the
/// undriven field enters (master and slave alike, so a replay agrees).
fn mode_number(dynamics: &FixedPwa, x: &StateVector, guess: usize) -> u32 {
    dynamics.entering_mode(x, &InputVector::zeros(), guess) as u32 + 1
}

/// The slave of a run (one per process, made once).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Slave {
    Family(SlaveSide),
    Model(ModelSlave),
}

impl Slave {
    /// The slave with gain `k` (m x n of the run's model).
    pub fn new(run: &RunConfig, k: &DMatrix<f64>) -> Self {
        match run {
            RunConfig::Family(config) => {
                Self::Family(SlaveSide::new(config, Gain::from_fn(|_, j| k[(0, j)])))
            }
            RunConfig::Model(config) => Self::Model(ModelSlave {
                dynamics: FixedPwa::new(&config.model, config.timing.period()),
                gain: GainMatrix::from_fn(|i, j| k.get((i, j)).copied().unwrap_or(0.0)),
                state: state_vector(&config.model.scenario.slave_initial),
                mode_guess: 0,
            }),
        }
    }

    /// The slave with gain `k` in state `state` (a replay resuming).
    pub fn resumed(run: &RunConfig, k: &DMatrix<f64>, state: &StateVector) -> Self {
        match Self::new(run, k) {
            Self::Family(s) => {
                let config = run.family().expect("a family slave runs a family config");
                Self::Family(SlaveSide::resumed(config, *s.gain(), family_state(state)))
            }
            Self::Model(s) => Self::Model(ModelSlave { state: *state, ..s }),
        }
    }

    pub fn state(&self) -> StateVector {
        match self {
            Self::Family(s) => padded_state(s.state()),
            Self::Model(s) => s.state,
        }
    }

    /// The mode's number (1-based), as samples carry it.
    pub fn mode(&self) -> u32 {
        match self {
            Self::Family(s) => s.mode().number(),
            Self::Model(s) => mode_number(&s.dynamics, &s.state, s.mode_guess),
        }
    }

    /// e_k = y_k - x_k.
    pub fn error(&self, master_state: &StateVector) -> StateVector {
        match self {
            Self::Family(s) => padded_state(&s.error(&family_state(master_state))),
            Self::Model(s) => s.state - master_state,
        }
    }

    /// v_k = u_k + K (y_k - x_k).
    pub fn control(&self, master_state: &StateVector, master_input: &InputVector) -> InputVector {
        match self {
            Self::Family(s) => {
                padded_input(s.control(&family_state(master_state), master_input[0]))
            }
            Self::Model(s) => master_input + s.gain * (s.state - master_state),
        }
    }

    /// Integrates to t_{k+1} with `input` held; the crossings on the way.
    pub fn advance(&mut self, input: &InputVector) -> u32 {
        match self {
            Self::Family(s) => s.advance(input[0]).crossings,
            Self::Model(s) => {
                let step = s.dynamics.step(&mut s.state, input, s.mode_guess);
                s.mode_guess = step.mode;
                step.crossings
            }
        }
    }
}
