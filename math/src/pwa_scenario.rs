//! What a model file says about a run beside its dynamics: the master's
//! drive per input and the initial states of master and slave
//! (docs/model.md, "Any PWA pair"). A gain does not depend on them, so
//! they are not part of the model's fingerprint.

use crate::model_error::ModelError;
use crate::signal::Signal;
use nalgebra::DVector;
use serde::Deserialize;
use std::collections::BTreeMap;

/// One input's drive of the master.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum InputDrive {
    Zero,
    Constant {
        value: f64,
    },
    /// `amplitude * sin(omega t)`, omega in rad/s.
    Sine {
        amplitude: f64,
        omega: f64,
    },
}

impl InputDrive {
    pub fn at(&self, t: f64) -> f64 {
        match *self {
            InputDrive::Zero => 0.0,
            InputDrive::Constant { value } => value,
            InputDrive::Sine { amplitude, omega } => amplitude * (omega * t).sin(),
        }
    }

    pub(crate) fn numbers(&self) -> Vec<(&'static str, f64)> {
        match *self {
            InputDrive::Zero => vec![],
            InputDrive::Constant { value } => vec![("value", value)],
            InputDrive::Sine { amplitude, omega } => {
                vec![("amplitude", amplitude), ("omega", omega)]
            }
        }
    }
}

/// The drive of every input and the two initial states.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// One per input, in the model's input order.
    pub drive: Vec<InputDrive>,
    pub master_initial: DVector<f64>,
    pub slave_initial: DVector<f64>,
}

impl Scenario {
    /// A `[plant]` config's: its sinusoidal drive and initial states.
    pub fn of_config(config: &crate::config::Config) -> Self {
        Self {
            drive: vec![InputDrive::Sine {
                amplitude: config.drive.amplitude,
                omega: config.drive.omega,
            }],
            master_initial: DVector::from_column_slice(config.master_initial().as_slice()),
            slave_initial: DVector::from_column_slice(config.slave_initial().as_slice()),
        }
    }

    /// u(t), the master's input at time `t`.
    pub fn drive_at(&self, t: f64) -> DVector<f64> {
        DVector::from_iterator(self.drive.len(), self.drive.iter().map(|d| d.at(t)))
    }
}

/// `[initial]` as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct InitialFile {
    master: Vec<f64>,
    slave: Vec<f64>,
}

/// `[drive]` as written: a table per input name; an input not named is
/// not driven.
pub(crate) type DriveFile = BTreeMap<String, InputDrive>;

fn error(entry: String, message: String) -> ModelError {
    ModelError { entry, message }
}

fn state(entry: &str, values: &[f64], n: usize) -> Result<DVector<f64>, ModelError> {
    if values.len() != n {
        let message = format!("{} entries; the model has {n} states", values.len());
        return Err(error(entry.into(), message));
    }
    if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        let message = format!("{v} is not a finite number");
        return Err(error(format!("{entry}[{i}]"), message));
    }
    Ok(DVector::from_column_slice(values))
}

/// Checks the drive against the inputs and the initial states against the
/// states, naming the entry of every mistake.
pub(crate) fn checked(
    inputs: &[Signal],
    n: usize,
    drive: DriveFile,
    initial: Option<InitialFile>,
) -> Result<Scenario, ModelError> {
    if let Some(name) = drive.keys().find(|k| !inputs.iter().any(|i| &i.name == *k)) {
        let names: Vec<&str> = inputs.iter().map(|i| i.name.as_str()).collect();
        let message = format!("the model has no input {name:?} (its inputs: {names:?})");
        let entry = format!("drive.{}", crate::printable::text(name));
        return Err(error(entry, message));
    }
    for (name, d) in &drive {
        if let Some((field, v)) = d.numbers().into_iter().find(|(_, v)| !v.is_finite()) {
            let message = format!("{v} is not a finite number");
            return Err(error(format!("drive.{name}.{field}"), message));
        }
    }
    let initial = initial.ok_or_else(|| {
        error(
            "initial".into(),
            "missing: give [initial] master = [...] and slave = [...], one entry per state".into(),
        )
    })?;
    Ok(Scenario {
        drive: inputs
            .iter()
            .map(|i| drive.get(&i.name).copied().unwrap_or(InputDrive::Zero))
            .collect(),
        master_initial: state("initial.master", &initial.master, n)?,
        slave_initial: state("initial.slave", &initial.slave, n)?,
    })
}
