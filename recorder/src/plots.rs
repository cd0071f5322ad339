//! PNG figures after the paper: Fig. 4 (positions and velocities, master vs
//! slave), Fig. 5 (the control law v) and Fig. 6 (synchronization error of
//! every run on one log-scale plot).

use crate::read::Recording;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Where Debian's fonts-dejavu-core puts its sans font.
pub const FONT_PATHS: [&str; 2] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("no font for plot labels: install fonts-dejavu-core (looked in {0:?})")]
    NoFont(Vec<&'static str>),
    #[error("drawing {path}: {message}")]
    Draw { path: PathBuf, message: String },
}

fn register_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        FONT_PATHS.iter().any(|path| {
            std::fs::read(path).is_ok_and(|bytes| {
                // Plotters keeps fonts for the life of the process.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
            })
        })
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::NoFont(FONT_PATHS.to_vec()))
    }
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
];

fn draw_error(path: &Path) -> impl Fn(Box<dyn std::error::Error + '_>) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

type Series<'a> = (&'a str, Vec<(f64, f64)>, RGBColor, bool);

fn bounds(series: &[Series]) -> (f64, f64, f64, f64) {
    let mut b = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (_, points, _, _) in series {
        for &(x, y) in points {
            b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
        }
    }
    if !b.0.is_finite() {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let pad = ((b.3 - b.2) * 0.05).max(1e-9);
    (b.0, b.1.max(b.0 + 1e-9), b.2 - pad, b.3 + pad)
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let (x0, x1, y0, y1) = bounds(series);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_label)
        .label_style(("sans-serif", 14))
        .draw()?;
    for (name, points, color, dashed) in series {
        let color = *color;
        let style = ShapeStyle::from(&color).stroke_width(if *dashed { 1 } else { 2 });
        chart
            .draw_series(LineSeries::new(points.iter().copied(), style))?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;
    Ok(())
}

/// Fig. 4: (a) positions, (b) velocities of m1 and m2, master vs slave.
pub fn fig4(run: &Recording, path: &Path) -> Result<(), PlotError> {
    register_font()?;
    let root = BitMapBackend::new(path, (1200, 900)).into_drawing_area();
    let fail = draw_error(path);
    root.fill(&WHITE).map_err(|e| fail(Box::new(e)))?;
    let (top, bottom) = root.split_vertically(450);
    let m = |f: fn(&crate::schema::MasterState) -> f64| {
        run.master.iter().map(|s| (s.t, f(s))).collect()
    };
    let s =
        |f: fn(&crate::schema::SlaveState) -> f64| run.slave.iter().map(|s| (s.t, f(s))).collect();
    let positions = [
        ("x1 master p1", m(|s| s.p1), COLORS[0], false),
        ("y1 slave p1", s(|s| s.p1), COLORS[1], true),
        ("x2 master p2", m(|s| s.p2), COLORS[2], false),
        ("y2 slave p2", s(|s| s.p2), COLORS[3], true),
    ];
    let velocities = [
        ("x3 master v1", m(|s| s.v1), COLORS[0], false),
        ("y3 slave v1", s(|s| s.v1), COLORS[1], true),
        ("x4 master v2", m(|s| s.v2), COLORS[2], false),
        ("y4 slave v2", s(|s| s.v2), COLORS[3], true),
    ];
    let title = format!(
        "Fig. 4 ({}): (a) position synchronization of m1 and m2",
        run.label
    );
    panel(&top, &title, "position (m)", &positions).map_err(&fail)?;
    panel(
        &bottom,
        "(b) velocity synchronization of m1 and m2",
        "velocity (m/s)",
        &velocities,
    )
    .map_err(&fail)?;
    root.present().map_err(|e| fail(Box::new(e)))
}

/// Fig. 5: the control law v(t).
pub fn fig5(run: &Recording, path: &Path) -> Result<(), PlotError> {
    register_font()?;
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    let fail = draw_error(path);
    root.fill(&WHITE).map_err(|e| fail(Box::new(e)))?;
    let v = [(
        "v slave control",
        run.control.iter().map(|c| (c.t, c.v)).collect(),
        COLORS[0],
        false,
    )];
    let title = format!("Fig. 5 ({}): compliant control law v", run.label);
    panel(&root, &title, "v (N)", &v).map_err(&fail)?;
    root.present().map_err(|e| fail(Box::new(e)))
}

/// Fig. 6: |e(t)| of every run, log scale.
pub fn fig6(runs: &[Recording], path: &Path) -> Result<(), PlotError> {
    register_font()?;
    let root = BitMapBackend::new(path, (1200, 600)).into_drawing_area();
    let fail = draw_error(path);
    root.fill(&WHITE).map_err(|e| fail(Box::new(e)))?;
    let floor = 1e-16;
    let t_max = runs
        .iter()
        .flat_map(|r| r.error.last().map(|e| e.t))
        .fold(1e-9, f64::max);
    let y_max = runs
        .iter()
        .flat_map(|r| r.error.iter().map(|e| e.norm))
        .fold(1e-12, f64::max)
        * 2.0;
    let y_min = runs
        .iter()
        .flat_map(|r| r.error.iter().map(|e| e.norm))
        .filter(|v| *v > 0.0)
        .fold(y_max, f64::min)
        .max(floor)
        / 2.0;
    let mut chart = ChartBuilder::on(&root)
        .caption("Fig. 6: synchronization error |y - x|", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t_max, (y_min..y_max).log_scale())
        .map_err(|e| fail(Box::new(e)))?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("|e| (log)")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| fail(Box::new(e)))?;
    for (i, run) in runs.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(
                run.error.iter().map(|e| (e.t, e.norm.max(floor))),
                color.stroke_width(2),
            ))
            .map_err(|e| fail(Box::new(e)))?
            .label(run.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| fail(Box::new(e)))?;
    root.present().map_err(|e| fail(Box::new(e)))
}
