//! The named parameters of a model file (`[[parameter]]`, docs/model.md
//! "Named parameters") and its entries, each a number or an expression of
//! them: what lets one model file be the paper's object at any masses and
//! stiffnesses, and a box of them be certified.

use crate::expression::Expression;
use crate::model_error::{ModelError, error, identifier, label};
use serde::Deserialize;

/// A parameter as a model file declares it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Parameter {
    pub name: String,
    pub unit: String,
    pub value: f64,
    /// Which values it may take, in the file and in a box.
    #[serde(default)]
    pub domain: Domain,
}

/// The values a parameter may take: a mass is positive, a damping or a
/// stiffness nonnegative.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Domain {
    Positive,
    Nonnegative,
    #[default]
    Real,
}

impl Domain {
    /// Whether `value` is one of the domain's, or what it must be.
    pub fn admits(self, value: f64) -> Result<(), &'static str> {
        match self {
            Domain::Positive if value <= 0.0 => Err("must be > 0 (its domain is positive)"),
            Domain::Nonnegative if value < 0.0 => Err("must be >= 0 (its domain is nonnegative)"),
            _ => Ok(()),
        }
    }
}

/// An entry of B, A_q, b_q or a cell as written: a number, or an
/// expression of the parameters in a string.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Entry {
    Number(f64),
    Written(String),
}

impl Entry {
    /// Its value at the parameters' values; the error names `entry`.
    pub fn value(&self, entry: &str, parameters: &[Parameter]) -> Result<f64, ModelError> {
        match self {
            Entry::Number(v) => Ok(*v),
            Entry::Written(text) => {
                let expression = Expression::parse(text).map_err(|e| error(entry, e))?;
                expression
                    .value(&|name| value_of(parameters, name))
                    .map_err(|e| {
                        error(
                            entry,
                            format!("{text:?}: {e} (declare it as a [[parameter]])"),
                        )
                    })
            }
        }
    }

    /// The parameter names it reads (none for a number; none for a
    /// malformed expression, which [`Entry::value`] names).
    pub fn names(&self) -> Vec<String> {
        match self {
            Entry::Number(_) => Vec::new(),
            Entry::Written(text) => Expression::parse(text)
                .map(|e| e.names().into_iter().map(String::from).collect())
                .unwrap_or_default(),
        }
    }
}

pub fn value_of(parameters: &[Parameter], name: &str) -> Option<f64> {
    parameters.iter().find(|p| p.name == name).map(|p| p.value)
}

/// Every parameter has a name, a unit and a finite value in its domain,
/// and no name is declared twice.
pub fn check(parameters: &[Parameter]) -> Result<(), ModelError> {
    for (i, p) in parameters.iter().enumerate() {
        let at = |what: &str| format!("parameter[{i}].{what}");
        identifier(&at("name"), &p.name)?;
        label(&at("unit"), &p.unit)?;
        if parameters[..i].iter().any(|other| other.name == p.name) {
            return Err(error(at("name"), format!("{:?} is declared twice", p.name)));
        }
        if !p.value.is_finite() {
            return Err(error(
                at("value"),
                format!("{} is not a finite number", p.value),
            ));
        }
        p.domain
            .admits(p.value)
            .map_err(|why| error(at("value"), format!("{} = {}: {why}", p.name, p.value)))?;
    }
    Ok(())
}

/// The parameters set to `values` (name, value), each checked against its
/// domain; a name the model does not declare is an error naming it.
pub fn with_values(
    parameters: &[Parameter],
    values: &[(String, f64)],
) -> Result<Vec<Parameter>, ModelError> {
    let mut out = parameters.to_vec();
    for (name, value) in values {
        let Some(p) = out.iter_mut().find(|p| &p.name == name) else {
            let declared: Vec<&str> = parameters.iter().map(|p| p.name.as_str()).collect();
            return Err(error(
                format!("parameter {name}"),
                format!(
                    "the model has no such parameter (it declares {})",
                    list(&declared)
                ),
            ));
        };
        if !value.is_finite() {
            return Err(error(
                format!("parameter {name}"),
                format!("{value} is not a finite number"),
            ));
        }
        p.domain
            .admits(*value)
            .map_err(|why| error(format!("parameter {name}"), format!("{value}: {why}")))?;
        p.value = *value;
    }
    Ok(out)
}

/// `a, b, c`, or "none".
pub fn list(names: &[&str]) -> String {
    if names.is_empty() {
        "none".into()
    } else {
        names.join(", ")
    }
}
