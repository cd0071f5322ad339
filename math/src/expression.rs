//! An entry of a model file written as arithmetic of its named parameters
//! (docs/model.md, "Named parameters"): `-(c + c1) / m1`. evalexpr parses
//! it; its tree is evaluated here, because evalexpr's own evaluation
//! divides integers as integers (`1/7` would be 0). Arithmetic is exact
//! (num-rational) and rounded once, so an entry's value does not depend on
//! how it is written: `alpha*(m0 - m1)` and `alpha*m0 - alpha*m1` are the
//! same double. The same tree says whether the entry is multi-affine in a
//! box's parameters, which is what lets a certificate at a box's corners
//! hold inside it.

use evalexpr::{DefaultNumericTypes, Node, Operator, Value};
use num_rational::BigRational;
use num_traits::{ToPrimitive, Zero};
use std::collections::BTreeMap;

/// A parsed expression and the text it was written as.
#[derive(Debug, Clone, PartialEq)]
pub struct Expression {
    text: String,
    tree: Node<DefaultNumericTypes>,
}

/// A product of box coordinates, each a parameter (power 1) or its
/// inverse (power -1), sorted by parameter index.
type Monomial = Vec<(usize, i8)>;

/// An expression as a sum of monomials in the box's parameters, each at
/// most once (the multi-affine form), with their coefficients.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MultiAffine {
    terms: BTreeMap<Monomial, f64>,
}

const FUNCTIONS: [&str; 7] = ["sqrt", "sin", "cos", "tan", "exp", "ln", "abs"];

impl Expression {
    /// Parses arithmetic: numbers, names, + - * / ^, parentheses and
    /// sqrt, sin, cos, tan, exp, ln, abs (also as `math::sqrt`).
    pub fn parse(text: &str) -> Result<Self, String> {
        let tree = evalexpr::build_operator_tree::<DefaultNumericTypes>(text)
            .map_err(|e| format!("{text:?} is not an expression: {e}"))?;
        let expression = Self {
            text: text.to_string(),
            tree,
        };
        expression.check_arithmetic(&expression.tree)?;
        Ok(expression)
    }

    pub fn text(&self) -> &str {
        &self.text
    }

    /// The parameter names the expression reads.
    pub fn names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = self.tree.iter_read_variable_identifiers().collect();
        names.sort_unstable();
        names.dedup();
        names
    }

    fn check_arithmetic(&self, node: &Node) -> Result<(), String> {
        let arity = node.children().len();
        let (ok, what) = match node.operator() {
            Operator::RootNode => (arity <= 1, "a group"),
            Operator::Add | Operator::Sub | Operator::Mul | Operator::Div | Operator::Exp => {
                (arity == 2, "an operator")
            }
            Operator::Neg => (arity == 1, "a sign"),
            Operator::Const {
                value: Value::Int(_) | Value::Float(_),
            } => (true, "a number"),
            Operator::VariableIdentifierRead { .. } => (arity == 0, "a name"),
            Operator::FunctionIdentifier { identifier } => {
                let known = FUNCTIONS.contains(&function_name(identifier));
                if !known {
                    return Err(format!(
                        "{:?}: no function {identifier:?} (one of {})",
                        self.text,
                        FUNCTIONS.join(", ")
                    ));
                }
                (arity == 1, "a function")
            }
            other => {
                return Err(format!(
                    "{:?}: {other} is not arithmetic (numbers, names, + - * / ^, parentheses \
                     and {})",
                    self.text,
                    FUNCTIONS.join(", ")
                ));
            }
        };
        if !ok {
            return Err(format!("{:?}: {what} is missing an operand", self.text));
        }
        node.children()
            .iter()
            .try_for_each(|c| self.check_arithmetic(c))
    }

    /// The value with each name read from `value_of`; an unknown name is
    /// an error naming it.
    pub fn value(&self, value_of: &dyn Fn(&str) -> Option<f64>) -> Result<f64, String> {
        evaluate(&self.tree, value_of)
    }

    /// The expression as a multi-affine polynomial in `symbols` (the other
    /// names at their values from `value_of`), or why it is not one.
    pub fn multi_affine(
        &self,
        symbols: &[&str],
        value_of: &dyn Fn(&str) -> Option<f64>,
    ) -> Result<MultiAffine, String> {
        expand(&self.tree, symbols, value_of)
    }
}

fn function_name(identifier: &str) -> &str {
    identifier.strip_prefix("math::").unwrap_or(identifier)
}

fn number(value: &Value) -> f64 {
    match value {
        Value::Int(i) => *i as f64,
        Value::Float(f) => *f,
        _ => f64::NAN,
    }
}

fn apply(function: &str, x: f64) -> f64 {
    match function {
        "sqrt" => x.sqrt(),
        "sin" => x.sin(),
        "cos" => x.cos(),
        "tan" => x.tan(),
        "exp" => x.exp(),
        "ln" => x.ln(),
        "abs" => x.abs(),
        _ => f64::NAN,
    }
}

/// A value while an expression is evaluated: exact until a function, a
/// fractional power or a division by zero makes it a float.
#[derive(Debug, Clone)]
enum Exact {
    Rational(BigRational),
    Float(f64),
}

/// The largest integer power taken exactly.
const MAX_EXACT_POWER: i32 = 64;

impl Exact {
    fn of(value: f64) -> Self {
        BigRational::from_float(value).map_or(Exact::Float(value), Exact::Rational)
    }

    fn float(&self) -> f64 {
        match self {
            Exact::Rational(r) => r.to_f64().unwrap_or(f64::NAN),
            Exact::Float(f) => *f,
        }
    }

    fn combine(
        self,
        other: Self,
        exact: impl Fn(&BigRational, &BigRational) -> Option<BigRational>,
        float: impl Fn(f64, f64) -> f64,
    ) -> Self {
        if let (Exact::Rational(a), Exact::Rational(b)) = (&self, &other)
            && let Some(r) = exact(a, b)
        {
            return Exact::Rational(r);
        }
        Exact::Float(float(self.float(), other.float()))
    }
}

fn evaluate(node: &Node, value_of: &dyn Fn(&str) -> Option<f64>) -> Result<f64, String> {
    Ok(exact(node, value_of)?.float())
}

fn exact(node: &Node, value_of: &dyn Fn(&str) -> Option<f64>) -> Result<Exact, String> {
    let child = |i: usize| exact(&node.children()[i], value_of);
    Ok(match node.operator() {
        Operator::RootNode if node.children().is_empty() => Exact::Float(f64::NAN),
        Operator::RootNode => child(0)?,
        Operator::Add => child(0)?.combine(child(1)?, |a, b| Some(a + b), |a, b| a + b),
        Operator::Sub => child(0)?.combine(child(1)?, |a, b| Some(a - b), |a, b| a - b),
        Operator::Mul => child(0)?.combine(child(1)?, |a, b| Some(a * b), |a, b| a * b),
        Operator::Div => child(0)?.combine(
            child(1)?,
            |a, b| (!b.is_zero()).then(|| a / b),
            |a, b| a / b,
        ),
        Operator::Exp => child(0)?.combine(child(1)?, exact_power, f64::powf),
        Operator::Neg => {
            Exact::Rational(BigRational::zero()).combine(child(0)?, |a, b| Some(a - b), |_, b| -b)
        }
        Operator::Const { value } => Exact::of(number(value)),
        Operator::VariableIdentifierRead { identifier } => {
            Exact::of(value_of(identifier).ok_or_else(|| format!("no parameter {identifier:?}"))?)
        }
        Operator::FunctionIdentifier { identifier } => {
            Exact::Float(apply(function_name(identifier), child(0)?.float()))
        }
        _ => Exact::Float(f64::NAN),
    })
}

/// `base^exponent` exactly when the exponent is a small integer.
fn exact_power(base: &BigRational, exponent: &BigRational) -> Option<BigRational> {
    let e = exponent
        .is_integer()
        .then(|| exponent.to_integer().to_i32())??;
    if e.abs() > MAX_EXACT_POWER || (e < 0 && base.is_zero()) {
        return None;
    }
    let power = num_traits::pow(base.clone(), e.unsigned_abs() as usize);
    Some(if e < 0 { power.recip() } else { power })
}

fn expand(
    node: &Node,
    symbols: &[&str],
    value_of: &dyn Fn(&str) -> Option<f64>,
) -> Result<MultiAffine, String> {
    let child = |i: usize| expand(&node.children()[i], symbols, value_of);
    let squared = |symbol: usize| format!("{} appears squared", symbols[symbol]);
    match node.operator() {
        Operator::RootNode if !node.children().is_empty() => child(0),
        Operator::Add => Ok(child(0)?.plus(&child(1)?, 1.0)),
        Operator::Sub => Ok(child(0)?.plus(&child(1)?, -1.0)),
        Operator::Neg => Ok(MultiAffine::default().plus(&child(0)?, -1.0)),
        Operator::Mul => child(0)?.times(&child(1)?).map_err(squared),
        Operator::Div => child(0)?.times(&child(1)?.inverse()?).map_err(squared),
        Operator::Exp => child(0)?.power(&child(1)?, symbols),
        Operator::VariableIdentifierRead { identifier } => {
            match symbols.iter().position(|s| s == identifier) {
                Some(index) => Ok(MultiAffine::monomial(vec![(index, 1)], 1.0)),
                None => Ok(MultiAffine::constant(evaluate(node, value_of)?)),
            }
        }
        Operator::FunctionIdentifier { identifier } => {
            let argument = child(0)?;
            match argument.as_constant() {
                Some(x) => Ok(MultiAffine::constant(apply(function_name(identifier), x))),
                None => Err(format!(
                    "{} of {} is not multi-affine",
                    function_name(identifier),
                    argument.describe(symbols)
                )),
            }
        }
        _ => Ok(MultiAffine::constant(evaluate(node, value_of)?)),
    }
}

impl MultiAffine {
    fn constant(value: f64) -> Self {
        Self::monomial(Vec::new(), value)
    }

    fn monomial(monomial: Monomial, coefficient: f64) -> Self {
        let mut terms = BTreeMap::new();
        if coefficient != 0.0 {
            terms.insert(monomial, coefficient);
        }
        Self { terms }
    }

    /// Its value when it depends on no symbol.
    pub fn as_constant(&self) -> Option<f64> {
        match self.terms.len() {
            0 => Some(0.0),
            1 => self.terms.get(&Vec::new()).copied(),
            _ => None,
        }
    }

    /// Each symbol it depends on, with its power: 1 (the parameter) or -1
    /// (its inverse); a symbol with both is listed twice.
    pub fn powers(&self) -> Vec<(usize, i8)> {
        let mut seen: Vec<(usize, i8)> = self.terms.keys().flatten().copied().collect();
        seen.sort_unstable();
        seen.dedup();
        seen
    }

    fn plus(mut self, other: &Self, scale: f64) -> Self {
        for (monomial, c) in &other.terms {
            let sum = self.terms.get(monomial).copied().unwrap_or(0.0) + scale * c;
            if sum == 0.0 {
                self.terms.remove(monomial);
            } else {
                self.terms.insert(monomial.clone(), sum);
            }
        }
        self
    }

    /// The product, or the symbol that would appear squared in it.
    fn times(&self, other: &Self) -> Result<Self, usize> {
        let mut out = Self::default();
        for (a, ca) in &self.terms {
            for (b, cb) in &other.terms {
                let monomial = multiply(a, b)?;
                out = out.plus(&Self::monomial(monomial, ca * cb), 1.0);
            }
        }
        Ok(out)
    }

    fn inverse(&self) -> Result<Self, String> {
        match self.terms.iter().collect::<Vec<_>>()[..] {
            [(monomial, c)] => {
                let flipped = monomial.iter().map(|&(s, p)| (s, -p)).collect();
                Ok(Self::monomial(flipped, 1.0 / c))
            }
            [] => Ok(Self::constant(f64::INFINITY)),
            _ => Err("divides by a sum that depends on a parameter of the box".to_string()),
        }
    }

    fn power(&self, exponent: &Self, symbols: &[&str]) -> Result<Self, String> {
        let Some(e) = exponent.as_constant() else {
            return Err("raises to a power that depends on a parameter of the box".to_string());
        };
        if let Some(base) = self.as_constant() {
            return Ok(Self::constant(base.powf(e)));
        }
        match e {
            0.0 => Ok(Self::constant(1.0)),
            1.0 => Ok(self.clone()),
            -1.0 => self.inverse(),
            _ if e.fract() == 0.0 && e > 0.0 => (1..e as usize)
                .try_fold(self.clone(), |acc, _| acc.times(self))
                .map_err(|s| format!("{} appears squared", symbols[s])),
            _ => Err(format!("raises a parameter of the box to the power {e}")),
        }
    }

    fn describe(&self, symbols: &[&str]) -> String {
        let names: Vec<&str> = self.powers().iter().map(|&(s, _)| symbols[s]).collect();
        names.join(", ")
    }
}

/// The product of two monomials, or the symbol that repeats: a parameter
/// times its inverse cancels, any other repeat is a square.
fn multiply(a: &Monomial, b: &Monomial) -> Result<Monomial, usize> {
    let mut out = a.clone();
    for &(symbol, power) in b {
        match out.iter().position(|&(s, _)| s == symbol) {
            Some(i) if out[i].1 == -power => {
                out.remove(i);
            }
            Some(_) => return Err(symbol),
            None => out.push((symbol, power)),
        }
    }
    out.sort_unstable();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(name: &str) -> Option<f64> {
        match name {
            "k" => Some(10.0),
            "m1" => Some(100.0),
            "c" | "c1" => Some(2.0),
            _ => None,
        }
    }

    fn value(text: &str) -> Result<f64, String> {
        Expression::parse(text)?.value(&at)
    }

    fn shape(text: &str, symbols: &[&str]) -> Result<Vec<(usize, i8)>, String> {
        Ok(Expression::parse(text)?
            .multi_affine(symbols, &at)?
            .powers())
    }

    #[test]
    fn arithmetic_is_exact_and_rounded_once() {
        let at = |name: &str| match name {
            "alpha" => Some(9.0),
            "m0" => Some(-1.0 / 7.0),
            "m1" => Some(2.0 / 7.0),
            _ => None,
        };
        let one = Expression::parse("alpha*(m0 - m1)").unwrap();
        let other = Expression::parse("alpha*m0 - alpha*m1").unwrap();
        assert_eq!(one.value(&at).unwrap(), other.value(&at).unwrap());
        assert_eq!(value("0.1 + 0.2").unwrap(), 0.30000000000000004);
        assert_eq!(value("2^-2").unwrap(), 0.25);
    }

    #[test]
    fn arithmetic_is_evaluated_in_floating_point() {
        assert_eq!(value("1/7").unwrap(), 1.0 / 7.0);
        assert_eq!(value("-(c + c1)/m1").unwrap(), -0.04);
        assert_eq!(value("k/m1").unwrap(), 0.1);
        assert_eq!(value("2^3").unwrap(), 8.0);
        assert_eq!(value("math::sqrt(k*k)").unwrap(), 10.0);
        assert_eq!(value("sqrt(4)").unwrap(), 2.0);
        assert_eq!(value("1e-3 * k").unwrap(), 0.01);
    }

    #[test]
    fn what_is_not_arithmetic_or_not_known_is_named() {
        for (text, needle) in [
            ("k +", "is missing an operand"),
            ("k == 1", "is not arithmetic"),
            ("x = 3", "is not arithmetic"),
            ("\"s\"", "is not arithmetic"),
            ("foo(k)", "no function \"foo\""),
            ("(", "is not an expression"),
        ] {
            let error = Expression::parse(text).unwrap_err();
            assert!(error.contains(needle), "{text}: {error}");
        }
        assert_eq!(value("q * 2").unwrap_err(), "no parameter \"q\"");
        assert!(value("1/0").unwrap().is_infinite());
    }

    #[test]
    fn the_multi_affine_form_follows_each_parameter_and_its_inverse() {
        let box_of = ["k", "m1"];
        assert_eq!(shape("-k/m1", &box_of).unwrap(), [(0, 1), (1, -1)]);
        assert_eq!(shape("(k + c)/m1", &box_of).unwrap(), [(0, 1), (1, -1)]);
        assert_eq!(shape("k * m1 / m1", &box_of).unwrap(), [(0, 1)]);
        assert_eq!(shape("k - k + 3", &box_of).unwrap(), []);
        assert_eq!(shape("1/(2*m1)", &box_of).unwrap(), [(1, -1)]);
        assert_eq!(shape("m1^-1", &box_of).unwrap(), [(1, -1)]);
        assert_eq!(shape("sin(c) * k", &box_of).unwrap(), [(0, 1)]);
        assert_eq!(shape("k + 1/k", &box_of).unwrap(), [(0, -1), (0, 1)]);
    }

    #[test]
    fn what_is_not_multi_affine_says_why() {
        let box_of = ["k", "m1"];
        for (text, needle) in [
            ("k*k", "appears squared"),
            ("k^2", "appears squared"),
            ("k^0.5", "to the power 0.5"),
            ("sin(k)", "sin of k is not multi-affine"),
            ("1/(k + m1)", "divides by a sum"),
            ("2^k", "a power that depends"),
        ] {
            let error = shape(text, &box_of).unwrap_err();
            assert!(error.contains(needle), "{text}: {error}");
        }
    }
}
