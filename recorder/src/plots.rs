//! PNG figures after the paper: Fig. 4 (positions and velocities, master vs
//! slave), Fig. 5 (the control law v) and Fig. 6 (synchronization error of
//! every run on one log-scale plot).

use crate::read::Recording;
use std::path::Path;
use tandem_plot::plotters::prelude::*;
pub use tandem_plot::{COLORS, FONT_PATHS, PlotError};
use tandem_plot::{draw_error, panel, register_font};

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
    panel(&top, &title, "t (s)", "position (m)", &positions).map_err(&fail)?;
    panel(
        &bottom,
        "(b) velocity synchronization of m1 and m2",
        "t (s)",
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
    panel(&root, &title, "t (s)", "v (N)", &v).map_err(&fail)?;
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
    tandem_plot::legend(&mut chart).map_err(|e| fail(Box::new(e)))?;
    root.present().map_err(|e| fail(Box::new(e)))
}
