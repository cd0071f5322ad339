//! Boxes of object parameters (docs/model.md, "Uncertain objects"): which
//! of m1, m2, c, c1, k, k2 are known only within a range, parsed from
//! `NAME=LO:HI,...`, their corners, and whether a plant lies in the box.
//! A gains file carries the box its gain was certified on.

use crate::paper_plant::PlantParams;

/// A parameter of the object (and of the robot holding it) that a box may
/// leave uncertain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Param {
    M1,
    M2,
    C,
    C1,
    K,
    K2,
}

impl Param {
    pub const ALL: [Param; 6] = [
        Param::M1,
        Param::M2,
        Param::C,
        Param::C1,
        Param::K,
        Param::K2,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Param::M1 => "m1",
            Param::M2 => "m2",
            Param::C => "c",
            Param::C1 => "c1",
            Param::K => "k",
            Param::K2 => "k2",
        }
    }

    pub fn of(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    fn is_mass(self) -> bool {
        matches!(self, Param::M1 | Param::M2)
    }

    pub fn get(self, params: &PlantParams) -> f64 {
        match self {
            Param::M1 => params.m1,
            Param::M2 => params.m2,
            Param::C => params.c,
            Param::C1 => params.c1,
            Param::K => params.k,
            Param::K2 => params.k2,
        }
    }

    pub fn set(self, params: &mut PlantParams, value: f64) {
        let field = match self {
            Param::M1 => &mut params.m1,
            Param::M2 => &mut params.m2,
            Param::C => &mut params.c,
            Param::C1 => &mut params.c1,
            Param::K => &mut params.k,
            Param::K2 => &mut params.k2,
        };
        *field = value;
    }
}

/// One uncertain parameter and its interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub param: Param,
    pub lo: f64,
    pub hi: f64,
}

/// The parameters a box leaves uncertain; the others keep their nominal values.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamBox {
    pub ranges: Vec<Range>,
}

impl ParamBox {
    /// `NAME=LO:HI[,NAME=LO:HI...]`; an error names the entry at fault.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut ranges: Vec<Range> = Vec::new();
        for entry in text.split(',').map(str::trim) {
            let range = parse_range(entry)?;
            if ranges.iter().any(|r| r.param == range.param) {
                return Err(format!("`{entry}`: {} is given twice", range.param.name()));
            }
            ranges.push(range);
        }
        ranges.sort_by_key(|r| r.param);
        Ok(Self { ranges })
    }

    /// Every corner of the box, the nominal values elsewhere: 2^p plants
    /// for p ranges that are not a single point.
    pub fn vertices(&self, nominal: &PlantParams) -> Vec<PlantParams> {
        let mut base = *nominal;
        let (points, spans): (Vec<&Range>, Vec<&Range>) =
            self.ranges.iter().partition(|r| r.lo == r.hi);
        for point in points {
            point.param.set(&mut base, point.lo);
        }
        (0..1usize << spans.len())
            .map(|corner| {
                let mut params = base;
                for (bit, range) in spans.iter().enumerate() {
                    let value = if corner >> bit & 1 == 0 {
                        range.lo
                    } else {
                        range.hi
                    };
                    range.param.set(&mut params, value);
                }
                params
            })
            .collect()
    }

    pub fn contains(&self, params: &PlantParams) -> bool {
        self.outside(params).is_none()
    }

    /// The first parameter of `params` outside the box, said for people:
    /// `k = 25 is outside 5..10`.
    pub fn outside(&self, params: &PlantParams) -> Option<String> {
        self.ranges.iter().find_map(|r| {
            let value = r.param.get(params);
            (value < r.lo || value > r.hi)
                .then(|| format!("{} = {value} is outside {}..{}", r.param.name(), r.lo, r.hi))
        })
    }

    /// This box over all six parameters: the ones it leaves out at their
    /// values in `nominal`. A gains file stores it so, so that whether a
    /// plant lies in it needs nothing else.
    pub fn completed(&self, nominal: &PlantParams) -> Self {
        let ranges = Param::ALL
            .into_iter()
            .map(|param| {
                self.ranges
                    .iter()
                    .find(|r| r.param == param)
                    .copied()
                    .unwrap_or_else(|| {
                        let value = param.get(nominal);
                        Range {
                            param,
                            lo: value,
                            hi: value,
                        }
                    })
            })
            .collect();
        Self { ranges }
    }

    /// Whether every parameter has its range.
    pub fn is_complete(&self) -> bool {
        Param::ALL
            .iter()
            .all(|p| self.ranges.iter().any(|r| r.param == *p))
    }

    /// `k=5:10,c=2:2`, the form `parse` reads.
    pub fn describe(&self) -> String {
        let entries: Vec<String> = self
            .ranges
            .iter()
            .map(|r| format!("{}={}:{}", r.param.name(), r.lo, r.hi))
            .collect();
        entries.join(",")
    }
}

fn parse_range(entry: &str) -> Result<Range, String> {
    let (name, bounds) = entry
        .split_once('=')
        .ok_or_else(|| format!("`{entry}`: expected NAME=LO:HI"))?;
    let param = Param::of(name.trim()).ok_or_else(|| {
        let names: Vec<&str> = Param::ALL.iter().map(|p| p.name()).collect();
        format!(
            "`{entry}`: no parameter {name:?} (one of {})",
            names.join(", ")
        )
    })?;
    let (lo, hi) = crate::model_box::bounds_of(entry, bounds)?;
    Range::new(param, lo, hi).map_err(|why| format!("`{entry}`: {why}"))
}

impl Range {
    /// A range the certificate can use: LO <= HI, masses > 0, the rest >= 0.
    pub fn new(param: Param, lo: f64, hi: f64) -> Result<Self, String> {
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(format!("bounds must be finite, got {lo}:{hi}"));
        }
        if lo > hi {
            return Err(format!("LO {lo} is above HI {hi}"));
        }
        if param.is_mass() && lo <= 0.0 {
            return Err(format!("a mass must be > 0, got {lo}"));
        }
        if !param.is_mass() && lo < 0.0 {
            return Err(format!("a damping or stiffness must be >= 0, got {lo}"));
        }
        Ok(Range { param, lo, hi })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_is_parsed_and_its_corners_are_every_combination() {
        let region = ParamBox::parse("k=5:20, m2=0.5:2").unwrap();
        assert_eq!(region.ranges.len(), 2);
        let corners = region.vertices(&PlantParams::PAPER);
        assert_eq!(corners.len(), 4);
        let mut seen: Vec<(f64, f64)> = corners.iter().map(|p| (p.m2, p.k)).collect();
        seen.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert_eq!(seen, [(0.5, 5.0), (0.5, 20.0), (2.0, 5.0), (2.0, 20.0)]);
        assert!(corners.iter().all(|p| p.c == PlantParams::PAPER.c));
        assert!(region.contains(&PlantParams::PAPER));
    }

    #[test]
    fn a_completed_box_fixes_the_other_parameters_and_says_what_lies_outside() {
        let region = ParamBox::parse("k=5:10")
            .unwrap()
            .completed(&PlantParams::PAPER);
        assert!(region.is_complete());
        assert_eq!(region.ranges.len(), 6);
        let mut soft = PlantParams::PAPER;
        soft.k = 6.0;
        assert!(region.contains(&soft));
        soft.k = 25.0;
        assert_eq!(region.outside(&soft).unwrap(), "k = 25 is outside 5..10");
        let mut heavy = PlantParams::PAPER;
        heavy.m2 = 2.0;
        assert_eq!(region.outside(&heavy).unwrap(), "m2 = 2 is outside 1..1");
        assert_eq!(ParamBox::parse(&region.describe()).unwrap(), region);
    }

    #[test]
    fn bad_boxes_are_refused_naming_the_entry() {
        for (text, needle) in [
            ("k=20:5", "`k=20:5`: LO 20 is above HI 5"),
            ("m1=0:100", "`m1=0:100`: a mass must be > 0"),
            ("c=-1:2", "`c=-1:2`: a damping or stiffness must be >= 0"),
            ("q=1:2", "`q=1:2`: no parameter \"q\""),
            ("k=1:2,k=3:4", "`k=3:4`: k is given twice"),
            ("k=1", "`k=1`: expected NAME=LO:HI"),
            ("k=1:inf", "`k=1:inf`: \"inf\" is not a finite number"),
        ] {
            let error = ParamBox::parse(text).unwrap_err();
            assert!(error.starts_with(needle), "{text}: {error}");
        }
    }
}
