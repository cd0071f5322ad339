//! A box of a model's named parameters (docs/synthesis.md, "A box on any
//! model"): `NAME=LO:HI,...`, its corners as models, and whether the box's
//! corners speak for its inside. They do where every entry of B and A_q is
//! multi-affine in the box's coordinates (each a parameter or its inverse):
//! then for a fixed P the Lyapunov LMI's largest eigenvalue is convex in
//! each coordinate and its maximum over the box is at a corner. An entry
//! that is not (k*k, sin(k)) refuses the box, naming it.

use crate::expression::Expression;
use crate::model_error::{ModelError, error};
use crate::model_parameters::{Entry, list, value_of};
use crate::pwa::PwaModel;

/// The most parameters a box may leave uncertain: 2^8 = 256 corners, each
/// with every mode's LMI in one SDP.
pub const MAX_BOX_PARAMETERS: usize = 8;

/// One uncertain parameter and its interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Interval {
    pub name: String,
    pub lo: f64,
    pub hi: f64,
}

/// The parameters a box leaves uncertain, in the model's order; the others
/// keep their values.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelBox {
    pub intervals: Vec<Interval>,
}

/// What a sound box is, beyond its intervals.
#[derive(Debug, Clone, PartialEq)]
pub struct Soundness {
    /// Box parameters that enter only b_q or the cells: the continuity the
    /// incremental certificate needs is checked at each corner.
    pub affine_only: Vec<String>,
}

impl ModelBox {
    /// `NAME=LO:HI[,...]` over `model`'s parameters; the error names the
    /// entry at fault.
    pub fn parse(text: &str, model: &PwaModel) -> Result<Self, String> {
        let mut intervals: Vec<Interval> = Vec::new();
        for entry in text.split(',').map(str::trim) {
            let interval = parse_interval(entry, model)?;
            if intervals.iter().any(|i| i.name == interval.name) {
                return Err(format!("`{entry}`: {} is given twice", interval.name));
            }
            intervals.push(interval);
        }
        if intervals.len() > MAX_BOX_PARAMETERS {
            return Err(format!(
                "{} parameters; a box has at most {MAX_BOX_PARAMETERS} (2^{MAX_BOX_PARAMETERS} corners)",
                intervals.len()
            ));
        }
        let order = |i: &Interval| model.parameters.iter().position(|p| p.name == i.name);
        intervals.sort_by_key(order);
        Ok(Self { intervals })
    }

    /// Every corner as (name, value) pairs: 2^p for p intervals that are
    /// not a single point.
    pub fn corners(&self) -> Vec<Vec<(String, f64)>> {
        let spans: Vec<&Interval> = self.intervals.iter().filter(|i| i.lo < i.hi).collect();
        (0..1usize << spans.len())
            .map(|corner| {
                self.intervals
                    .iter()
                    .map(|i| {
                        let bit = spans.iter().position(|s| s.name == i.name);
                        let high = bit.is_some_and(|b| corner >> b & 1 == 1);
                        (i.name.clone(), if high { i.hi } else { i.lo })
                    })
                    .collect()
            })
            .collect()
    }

    /// The model at every corner.
    pub fn vertices(&self, model: &PwaModel) -> Result<Vec<PwaModel>, ModelError> {
        self.corners().iter().map(|c| model.at(c)).collect()
    }

    /// The first of `values` outside the box, said for people.
    pub fn outside(&self, values: &[(String, f64)]) -> Option<String> {
        self.intervals.iter().find_map(|i| {
            let value = values.iter().find(|(n, _)| *n == i.name)?.1;
            (value < i.lo || value > i.hi)
                .then(|| format!("{} = {value} is outside {}..{}", i.name, i.lo, i.hi))
        })
    }

    /// `k=5:10,c=2:2`, the form `parse` reads.
    pub fn describe(&self) -> String {
        let entries: Vec<String> = self
            .intervals
            .iter()
            .map(|i| format!("{}={}:{}", i.name, i.lo, i.hi))
            .collect();
        entries.join(",")
    }

    /// Whether the corners speak for the box on `model` (module doc), or
    /// the entry that keeps them from it.
    pub fn soundness(&self, model: &PwaModel) -> Result<Soundness, ModelError> {
        let names: Vec<&str> = self.intervals.iter().map(|i| i.name.as_str()).collect();
        let (dynamics, affine) = model.written_entries();
        let mut powers: Vec<(usize, i8, String)> = Vec::new();
        for (entry, written) in &dynamics {
            for (symbol, power) in self.powers_of(entry, written, &names, model)? {
                powers.push((symbol, power, entry.clone()));
            }
        }
        for (symbol, name) in names.iter().enumerate() {
            let seen: Vec<&(usize, i8, String)> =
                powers.iter().filter(|(s, _, _)| *s == symbol).collect();
            let direct = seen.iter().find(|(_, p, _)| *p == 1);
            let inverse = seen.iter().find(|(_, p, _)| *p == -1);
            if let (Some(d), Some(i)) = (direct, inverse) {
                return Err(error(
                    &i.2,
                    format!(
                        "{name} enters {} as {name} and {} as 1/{name}: the entries are not \
                         multi-affine in either, so the box's corners do not bound its inside",
                        d.2, i.2
                    ),
                ));
            }
            let interval = &self.intervals[symbol];
            if let Some(i) = inverse.filter(|_| interval.lo <= 0.0 && interval.hi >= 0.0) {
                return Err(error(
                    &i.2,
                    format!("divides by {name}, and the box's {name} range holds 0"),
                ));
            }
        }
        let reads = |name: &str, entries: &[(String, Entry)]| {
            entries
                .iter()
                .any(|(_, e)| e.names().iter().any(|n| n == name))
        };
        let affine_only = names
            .iter()
            .filter(|n| !reads(n, &dynamics) && reads(n, &affine))
            .map(|n| n.to_string())
            .collect();
        Ok(Soundness { affine_only })
    }

    fn powers_of(
        &self,
        entry: &str,
        written: &Entry,
        names: &[&str],
        model: &PwaModel,
    ) -> Result<Vec<(usize, i8)>, ModelError> {
        let Entry::Written(text) = written else {
            return Ok(Vec::new());
        };
        let expression = Expression::parse(text).map_err(|e| error(entry, e))?;
        let at = |name: &str| value_of(&model.parameters, name);
        let form = expression.multi_affine(names, &at).map_err(|why| {
            error(
                entry,
                format!(
                    "{text:?} is not multi-affine in the box's parameters ({why}): a certificate \
                     at the box's corners would not hold inside it"
                ),
            )
        })?;
        Ok(form.powers())
    }
}

/// `LO:HI` of the entry `NAME=LO:HI`, both finite numbers.
pub fn bounds_of(entry: &str, bounds: &str) -> Result<(f64, f64), String> {
    let (lo, hi) = bounds
        .split_once(':')
        .ok_or_else(|| format!("`{entry}`: expected NAME=LO:HI"))?;
    let number = |text: &str| {
        text.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("`{entry}`: {text:?} is not a finite number"))
    };
    Ok((number(lo)?, number(hi)?))
}

fn parse_interval(entry: &str, model: &PwaModel) -> Result<Interval, String> {
    let (name, bounds) = entry
        .split_once('=')
        .ok_or_else(|| format!("`{entry}`: expected NAME=LO:HI"))?;
    let name = name.trim();
    let Some(parameter) = model.parameters.iter().find(|p| p.name == name) else {
        let declared: Vec<&str> = model.parameters.iter().map(|p| p.name.as_str()).collect();
        return Err(format!(
            "`{entry}`: {} has no parameter {name:?} (it declares {})",
            model.name,
            list(&declared)
        ));
    };
    let (lo, hi) = bounds_of(entry, bounds)?;
    if lo > hi {
        return Err(format!("`{entry}`: LO {lo} is above HI {hi}"));
    }
    for bound in [lo, hi] {
        parameter
            .domain
            .admits(bound)
            .map_err(|why| format!("`{entry}`: {name} {why}, got {bound}"))?;
    }
    Ok(Interval {
        name: name.to_string(),
        lo,
        hi,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chua() -> PwaModel {
        PwaModel::parse(include_str!("../../models/chua.toml")).unwrap()
    }

    fn paper() -> PwaModel {
        PwaModel::parse(include_str!("../../models/paper.toml")).unwrap()
    }

    #[test]
    fn a_box_s_corners_are_the_model_at_every_combination() {
        let model = chua();
        let region = ModelBox::parse("beta=12:16, alpha=8:10", &model).unwrap();
        assert_eq!(region.describe(), "alpha=8:10,beta=12:16");
        let vertices = region.vertices(&model).unwrap();
        assert_eq!(vertices.len(), 4);
        let corner: Vec<(f64, f64)> = vertices
            .iter()
            .map(|v| (v.modes[0].a[(0, 1)], -v.modes[0].a[(2, 1)]))
            .collect();
        assert_eq!(
            corner,
            [(8.0, 12.0), (10.0, 12.0), (8.0, 16.0), (10.0, 16.0)]
        );
        let point = ModelBox::parse("alpha=9:9", &model).unwrap();
        assert_eq!(
            point.vertices(&model).unwrap(),
            std::slice::from_ref(&model)
        );
        assert_eq!(
            region.outside(&[("alpha".into(), 11.0)]).unwrap(),
            "alpha = 11 is outside 8..10"
        );
        assert!(region.soundness(&model).unwrap().affine_only.is_empty());
    }

    #[test]
    fn the_paper_s_masses_enter_as_inverses_and_d2_only_in_b_and_the_cells() {
        let model = paper();
        let region = ModelBox::parse("m1=50:200,m2=0.5:2,k=2.5:10,d2=0.005:0.02", &model).unwrap();
        assert_eq!(region.soundness(&model).unwrap().affine_only, ["d2"]);
        assert_eq!(region.vertices(&model).unwrap().len(), 16);
    }

    #[test]
    fn bad_boxes_are_refused_naming_the_entry() {
        let model = paper();
        for (text, needle) in [
            ("k=20:5", "`k=20:5`: LO 20 is above HI 5"),
            ("m1=0:100", "`m1=0:100`: m1 must be > 0"),
            ("c=-1:2", "`c=-1:2`: c must be >= 0"),
            (
                "q=1:2",
                "`q=1:2`: paper has no parameter \"q\" (it declares m1, m2, c",
            ),
            ("k=1:2,k=3:4", "`k=3:4`: k is given twice"),
            ("k=1", "`k=1`: expected NAME=LO:HI"),
            ("k=1:inf", "`k=1:inf`: \"inf\" is not a finite number"),
        ] {
            let error = ModelBox::parse(text, &model).unwrap_err();
            assert!(error.starts_with(needle), "{text}: {error}");
        }
    }

    #[test]
    fn an_entry_that_is_not_multi_affine_in_the_box_refuses_it() {
        let text = include_str!("../../models/chua.toml");
        let squared = text.replacen("\"-beta\"", "\"-beta*beta/14\"", 1);
        let model = PwaModel::parse(&squared).unwrap();
        let region = ModelBox::parse("beta=12:16", &model).unwrap();
        let refused = region.soundness(&model).unwrap_err();
        assert_eq!(refused.entry, "mode[0].A[2][1]", "{refused}");
        assert!(
            refused.message.contains("beta appears squared"),
            "{refused}"
        );
        let other = ModelBox::parse("alpha=8:10", &model).unwrap();
        assert!(other.soundness(&model).is_ok(), "beta is not in this box");
        let sine = text.replacen("\"-beta\"", "\"-sin(beta)\"", 1);
        let model = PwaModel::parse(&sine).unwrap();
        let refused = ModelBox::parse("beta=12:16", &model)
            .unwrap()
            .soundness(&model)
            .unwrap_err();
        assert!(refused.message.contains("sin of beta"), "{refused}");
        let both = text.replacen("\"alpha\", 0]", "\"1/alpha\", 0]", 1);
        let model = PwaModel::parse(&both).unwrap();
        let refused = ModelBox::parse("alpha=8:10", &model)
            .unwrap()
            .soundness(&model)
            .unwrap_err();
        assert!(
            refused
                .message
                .contains("as alpha and mode[0].A[0][1] as 1/alpha"),
            "{refused}"
        );
    }
}
