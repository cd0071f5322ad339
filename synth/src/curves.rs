//! Certified rates of several gains over one axis, as a table, a CSV and a
//! PNG: `robustness` (rate against consecutive held ticks) and `map` (rate
//! against one object parameter) print the same shapes.

use std::path::Path;
use tandem_cli::Failure;

/// One gain's certified rate at each value of the axis (None: not certified).
pub struct Curve {
    pub name: String,
    /// K's entries, row by row.
    pub k: Vec<f64>,
    pub rates: Vec<Option<f64>>,
}

/// The x of the curves: its column name, its values, and its plot label.
pub struct Axis {
    pub name: String,
    pub values: Vec<f64>,
    pub label: String,
}

pub fn csv(axis: &Axis, curves: &[Curve]) -> String {
    let names: Vec<&str> = curves.iter().map(|c| c.name.as_str()).collect();
    let mut out = format!("{},{}\n", axis.name, names.join(","));
    for (i, x) in axis.values.iter().enumerate() {
        let cells: Vec<String> = curves
            .iter()
            .map(|c| c.rates[i].map_or(String::new(), |r| r.to_string()))
            .collect();
        out.push_str(&format!("{x},{}\n", cells.join(",")));
    }
    out
}

pub fn write(path: &Path, text: &str) -> Result<(), Failure> {
    std::fs::write(path, text)
        .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))
}

pub fn print_table(title: &str, axis: &Axis, curves: &[Curve]) {
    println!("{title}");
    print!("{:>10}", axis.name);
    for c in curves {
        print!("  {:>12}", c.name);
    }
    println!();
    for (i, x) in axis.values.iter().enumerate() {
        print!("{x:>10}");
        for c in curves {
            match c.rates[i] {
                Some(r) => print!("  {r:>12.6}"),
                None => print!("  {:>12}", "none"),
            }
        }
        println!();
    }
    for c in curves {
        println!("{}: K = {:?}", c.name, c.k);
    }
}

/// The curves as a PNG at `path` and an SVG beside it, one line per gain;
/// points without a certificate are left out.
pub fn draw(
    path: &Path,
    title: &str,
    axis: &Axis,
    curves: &[Curve],
) -> Result<(), tandem_plot::PlotError> {
    tandem_plot::save(
        &CurvesFigure {
            title,
            axis,
            curves,
        },
        path,
    )
    .map(|_| ())
}

struct CurvesFigure<'a> {
    title: &'a str,
    axis: &'a Axis,
    curves: &'a [Curve],
}

impl tandem_plot::Figure for CurvesFigure<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 720)
    }

    fn draw<DB: tandem_plot::plotters::prelude::DrawingBackend>(
        &self,
        root: &tandem_plot::plotters::prelude::DrawingArea<DB, tandem_plot::plotters::coord::Shift>,
    ) -> tandem_plot::DrawResult
    where
        DB::ErrorType: 'static,
    {
        let series: Vec<tandem_plot::Series> = self
            .curves
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let points = self
                    .axis
                    .values
                    .iter()
                    .zip(&c.rates)
                    .filter_map(|(&x, r)| r.map(|r| (x, r)))
                    .collect();
                let color = tandem_plot::COLORS[i % tandem_plot::COLORS.len()];
                tandem_plot::Series::solid(c.name.as_str(), points, color)
            })
            .collect();
        let entries: Vec<tandem_plot::Entry> = series.iter().map(tandem_plot::Entry::of).collect();
        let strip = tandem_plot::legend_height(entries.len(), 2);
        let (chart, legend) = root.split_vertically(self.size().1 - strip);
        let labels = (self.axis.label.as_str(), "certified rate (1/s)");
        tandem_plot::panel(&chart, self.title, labels, &series, None)?;
        tandem_plot::legend_strip(&legend, &entries, 2)
    }
}
