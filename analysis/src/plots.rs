//! PNG figures after the paper: Fig. 4 (positions and velocities, master vs
//! slave), Fig. 5 (the control law v) and Fig. 6 (synchronization error of
//! every run on one log-scale plot).

use crate::downsample::Downsampled;
use std::path::Path;
use tandem_format::read::{Recording, Sample, Stored, Visit};
use tandem_plot::plotters::prelude::*;
pub use tandem_plot::{COLORS, FONT_PATHS, PlotError};
use tandem_plot::{draw_error, panel, register_font};

/// What the figures draw of one run, downsampled as it is read (so a plot
/// of an hour costs what a plot of a minute does).
#[derive(Debug, Clone)]
pub struct Curves {
    pub label: String,
    /// p1, v1, p2, v2 of the master.
    master: [Downsampled; 4],
    /// p1, v1, p2, v2 of the slave.
    slave: [Downsampled; 4],
    control: Downsampled,
    error: Downsampled,
    last_error_t: Option<f64>,
    error_high: f64,
    /// The smallest |e| above 0 (the log axis' floor).
    error_low_positive: f64,
}

impl Default for Curves {
    fn default() -> Self {
        Self {
            label: String::new(),
            master: Default::default(),
            slave: Default::default(),
            control: Downsampled::default(),
            error: Downsampled::default(),
            last_error_t: None,
            error_high: 1e-12,
            error_low_positive: f64::INFINITY,
        }
    }
}

impl Curves {
    pub fn new(label: &str) -> Self {
        Self {
            label: label.to_string(),
            ..Self::default()
        }
    }

    /// The curves of a recording in memory.
    pub fn of(run: &Recording) -> Self {
        let mut curves = Self::new(&run.label);
        for sample in run.samples() {
            curves.take(&sample);
        }
        curves
    }

    fn take(&mut self, sample: &Sample) {
        match sample {
            Sample::Master(s) => {
                for (curve, value) in self.master.iter_mut().zip([s.p1, s.v1, s.p2, s.v2]) {
                    curve.push(s.t, value);
                }
            }
            Sample::Slave(s) => {
                for (curve, value) in self.slave.iter_mut().zip([s.p1, s.v1, s.p2, s.v2]) {
                    curve.push(s.t, value);
                }
            }
            Sample::Control(c) => self.control.push(c.t, c.v),
            Sample::Error(e) => {
                self.error.push(e.t, e.norm);
                self.last_error_t = Some(e.t);
                self.error_high = self.error_high.max(e.norm);
                if e.norm > 0.0 {
                    self.error_low_positive = self.error_low_positive.min(e.norm);
                }
            }
            _ => {}
        }
    }
}

impl Visit for Curves {
    fn sample(&mut self, sample: &Sample, _: &Stored<'_>) {
        self.take(sample);
    }
}

/// Fig. 4: (a) positions, (b) velocities of m1 and m2, master vs slave.
pub fn fig4(run: &Curves, path: &Path) -> Result<(), PlotError> {
    register_font()?;
    let root = BitMapBackend::new(path, (1200, 900)).into_drawing_area();
    let fail = draw_error(path);
    root.fill(&WHITE).map_err(|e| fail(Box::new(e)))?;
    let (top, bottom) = root.split_vertically(450);
    let m = |i: usize| run.master[i].points();
    let s = |i: usize| run.slave[i].points();
    let positions = [
        ("x1 master p1", m(0), COLORS[0], false),
        ("y1 slave p1", s(0), COLORS[1], true),
        ("x2 master p2", m(2), COLORS[2], false),
        ("y2 slave p2", s(2), COLORS[3], true),
    ];
    let velocities = [
        ("x3 master v1", m(1), COLORS[0], false),
        ("y3 slave v1", s(1), COLORS[1], true),
        ("x4 master v2", m(3), COLORS[2], false),
        ("y4 slave v2", s(3), COLORS[3], true),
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
pub fn fig5(run: &Curves, path: &Path) -> Result<(), PlotError> {
    register_font()?;
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    let fail = draw_error(path);
    root.fill(&WHITE).map_err(|e| fail(Box::new(e)))?;
    let v = [("v slave control", run.control.points(), COLORS[0], false)];
    let title = format!("Fig. 5 ({}): compliant control law v", run.label);
    panel(&root, &title, "t (s)", "v (N)", &v).map_err(&fail)?;
    root.present().map_err(|e| fail(Box::new(e)))
}

/// Fig. 6: |e(t)| of every run, log scale.
pub fn fig6(runs: &[Curves], path: &Path) -> Result<(), PlotError> {
    register_font()?;
    let root = BitMapBackend::new(path, (1200, 600)).into_drawing_area();
    let fail = draw_error(path);
    root.fill(&WHITE).map_err(|e| fail(Box::new(e)))?;
    let floor = 1e-16;
    let t_max = runs
        .iter()
        .flat_map(|r| r.last_error_t)
        .fold(1e-9, f64::max);
    let y_max = runs.iter().map(|r| r.error_high).fold(1e-12, f64::max) * 2.0;
    let y_min = runs
        .iter()
        .map(|r| r.error_low_positive)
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
                run.error
                    .points()
                    .into_iter()
                    .map(|(t, e)| (t, e.max(floor))),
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
