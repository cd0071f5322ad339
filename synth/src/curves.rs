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

/// The curves as a PNG, one line per gain; points without a certificate
/// are left out.
pub fn draw(
    path: &Path,
    title: &str,
    axis: &Axis,
    curves: &[Curve],
) -> Result<(), tandem_plot::PlotError> {
    use tandem_plot::plotters::prelude::*;
    tandem_plot::register_font()?;
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    let fail = tandem_plot::draw_error(path);
    root.fill(&WHITE).map_err(|e| fail(Box::new(e)))?;
    let series: Vec<tandem_plot::Series> = curves
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let points = axis
                .values
                .iter()
                .zip(&c.rates)
                .filter_map(|(&x, r)| r.map(|r| (x, r)))
                .collect();
            let color = tandem_plot::COLORS[i % tandem_plot::COLORS.len()];
            (c.name.as_str(), points, color, false)
        })
        .collect();
    tandem_plot::panel(&root, title, &axis.label, "certified rate (1/s)", &series)
        .map_err(&fail)?;
    root.present().map_err(|e| fail(Box::new(e)))
}
