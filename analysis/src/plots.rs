//! The paper's figures of recorded runs, each a PNG and an SVG beside it:
//! Fig. 4 (master and slave of every state, paired by colour with the slave
//! dashed, the transient beside the whole run), Fig. 5 (the master's drive
//! u and the slave's control v, the transient beside the rest) and Fig. 6
//! (|e| of every run on a log axis with each certified run's bound).

use crate::downsample::Downsampled;
use crate::error_bound::ErrorBound;
use crate::figures::Metrics;
use std::path::{Path, PathBuf};
use tandem_format::read::{Recording, Sample, Stored, Visit};
use tandem_plot::plotters::coord::Shift;
use tandem_plot::plotters::prelude::*;
pub use tandem_plot::{COLORS, FONT_PATHS, PlotError};
use tandem_plot::{DrawResult, Entry, Figure, Series, legend_height, legend_strip, panel};

/// The first seconds, where the transient is, drawn in a panel of their
/// own beside the whole run.
pub const TRANSIENT_S: f64 = 2.0;

/// The object's states in sample order, with their units.
const STATES: [(&str, &str); 4] = [("p1", "m"), ("v1", "m/s"), ("p2", "m"), ("v2", "m/s")];

/// Fig. 6's axis: the norm and the units of what it is taken over.
pub const ERROR_AXIS: &str = "‖e‖₂ = ‖y − x‖₂ (p1, p2 in m; v1, v2 in m/s)";

/// What the figures draw of one run, downsampled as it is read (so a plot
/// of an hour costs what a plot of a minute does).
#[derive(Debug, Clone)]
pub struct Curves {
    pub label: String,
    /// Fig. 6's legend for the run ([`Metrics::legend`]).
    pub legend: String,
    /// The certified bound drawn over the error, where the run has one.
    pub bound: Option<ErrorBound>,
    /// Why it has none, said in the legend.
    pub bound_missing: Option<String>,
    /// p1, v1, p2, v2 of the master.
    master: [Downsampled; 4],
    /// p1, v1, p2, v2 of the slave.
    slave: [Downsampled; 4],
    drive: Downsampled,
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
            legend: String::new(),
            bound: None,
            bound_missing: None,
            master: Default::default(),
            slave: Default::default(),
            drive: Downsampled::default(),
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
            legend: label.to_string(),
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

    /// The label, legend and bound from the run's figures.
    pub fn with_metrics(mut self, metrics: &Metrics) -> Self {
        self.label = metrics.label.clone();
        self.legend = metrics.legend();
        self.bound = metrics.error_bound;
        self.bound_missing = metrics.error_bound_missing.clone();
        self
    }

    /// The points Fig. 6 draws of |e|.
    pub fn error_points(&self) -> Vec<(f64, f64)> {
        self.error.points()
    }

    /// The bound at each point Fig. 6 draws of |e|, where there is one.
    pub fn bound_points(&self) -> Option<Vec<(f64, f64)>> {
        let bound = self.bound?;
        Some(
            self.error_points()
                .into_iter()
                .map(|(t, _)| (t, bound.at(t)))
                .collect(),
        )
    }

    fn take(&mut self, sample: &Sample) {
        match sample {
            Sample::Master(s) => {
                for (curve, value) in self.master.iter_mut().zip([s.p1, s.v1, s.p2, s.v2]) {
                    curve.push(s.t, value);
                }
                self.drive.push(s.t, s.u);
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

    /// The transient window and the rest of the run.
    fn windows(&self) -> [(f64, f64); 2] {
        let end = self.last_error_t.unwrap_or(TRANSIENT_S).max(1e-9);
        let split = TRANSIENT_S.min(end);
        [(0.0, split), (split, end)]
    }
}

impl Visit for Curves {
    fn sample(&mut self, sample: &Sample, _: &Stored<'_>) {
        self.take(sample);
    }
}

fn entries(series: &[Series]) -> Vec<Entry> {
    series.iter().map(Entry::of).collect()
}

/// The title across the top; the rest of `root` below it.
fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let (top, rest) = root.split_vertically(tandem_plot::TITLE_SIZE + 20);
    top.titled(title, ("sans-serif", tandem_plot::TITLE_SIZE))?;
    Ok(rest)
}

/// Fig. 4: (a) positions, (b) velocities of m1 and m2, master vs slave.
pub struct Fig4<'a>(pub &'a Curves);

impl Figure for Fig4<'_> {
    fn size(&self) -> (u32, u32) {
        (1600, 1100)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let run = self.0;
        let pair = |i: usize| {
            let (name, unit) = STATES[i];
            [
                Series::solid(
                    format!("{name} master ({unit})"),
                    run.master[i].points(),
                    COLORS[i],
                ),
                Series::dashed(
                    format!("{name} slave ({unit})"),
                    run.slave[i].points(),
                    COLORS[i],
                ),
            ]
        };
        let positions = [pair(0), pair(2)].concat();
        let velocities = [pair(1), pair(3)].concat();
        let title = format!("Fig. 4 ({}): master (solid) and slave (dashed)", run.label);
        let rest = titled(root, &title)?;
        let legend: Vec<Entry> = [entries(&positions), entries(&velocities)].concat();
        let (strip, grid) = rest.split_vertically(legend_height(legend.len(), 4));
        legend_strip(&strip, &legend, 4)?;
        let rows = grid.split_evenly((2, 2));
        let [transient, whole] = run.windows();
        let whole = (transient.0, whole.1);
        let axes = [("t (s)", "position (m)"), ("t (s)", "velocity (m/s)")];
        let panels = [
            ("(a) positions, transient", &positions, axes[0], transient),
            ("(a) positions, whole run", &positions, axes[0], whole),
            ("(b) velocities, transient", &velocities, axes[1], transient),
            ("(b) velocities, whole run", &velocities, axes[1], whole),
        ];
        for (area, (name, series, axes, window)) in rows.iter().zip(panels) {
            panel(area, name, axes, series, Some(window))?;
        }
        Ok(())
    }
}

/// Fig. 5: the master's drive u and the slave's control law v.
pub struct Fig5<'a>(pub &'a Curves);

impl Figure for Fig5<'_> {
    fn size(&self) -> (u32, u32) {
        (1600, 650)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let run = self.0;
        let series = [
            Series::solid("u, the master's drive (N)", run.drive.points(), COLORS[0]),
            Series::solid(
                "v, the slave's control law (N)",
                run.control.points(),
                COLORS[1],
            ),
        ];
        let title = format!("Fig. 5 ({}): the control law v and the drive u", run.label);
        let rest = titled(root, &title)?;
        let legend = entries(&series);
        let (strip, grid) = rest.split_vertically(legend_height(legend.len(), 2));
        legend_strip(&strip, &legend, 2)?;
        let columns = grid.split_evenly((1, 2));
        let [transient, after] = run.windows();
        let axes = ("t (s)", "force (N)");
        panel(&columns[0], "transient", axes, &series, Some(transient))?;
        panel(
            &columns[1],
            "after the transient",
            axes,
            &series,
            Some(after),
        )
    }
}

/// Fig. 6: |e(t)| of every run on a log axis, each certified run's bound
/// dashed in its colour.
pub struct Fig6<'a>(pub &'a [Curves]);

/// The lowest |e| drawn: an exact zero sits here on the log axis.
const ERROR_FLOOR: f64 = 1e-16;

impl Fig6<'_> {
    /// The curves, two a run: |e| solid, its bound dashed, each with its
    /// legend entry (the bound's says why it is missing).
    fn series(&self) -> (Vec<Series>, Vec<Entry>) {
        let mut series = Vec::new();
        let mut legend = Vec::new();
        for (i, run) in self.0.iter().enumerate() {
            let color = COLORS[i % COLORS.len()];
            let error = run.error_points().into_iter();
            let error = error.map(|(t, e)| (t, e.max(ERROR_FLOOR))).collect();
            series.push(Series::solid(run.legend.clone(), error, color));
            legend.push(Entry::of(series.last().expect("just pushed")));
            match (run.bound, run.bound_points()) {
                (Some(bound), Some(points)) => {
                    let name = format!("{}: certified bound {}", run.label, bound.describe());
                    series.push(Series::dashed(name, points, color));
                    legend.push(Entry::of(series.last().expect("just pushed")));
                }
                _ => {
                    let why = run.bound_missing.as_deref().unwrap_or("not verified");
                    legend.push(Entry::note(format!("{}: no bound drawn: {why}", run.label)));
                }
            }
        }
        (series, legend)
    }
}

impl Figure for Fig6<'_> {
    fn size(&self) -> (u32, u32) {
        let entries = 2 * self.0.len();
        (1600, 760 + legend_height(entries, 1))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let (series, legend) = self.series();
        let rest = titled(
            root,
            "Fig. 6: synchronization error of every run, log scale",
        )?;
        let (chart_area, strip) =
            rest.split_vertically(rest.dim_in_pixel().1 - legend_height(legend.len(), 1));
        legend_strip(&strip, &legend, 1)?;
        let points = || series.iter().flat_map(|s| s.points.iter().copied());
        let t_max = points().map(|p| p.0).fold(1e-9, f64::max);
        let high = points().map(|p| p.1).fold(1e-12, f64::max);
        let low = points().map(|p| p.1).fold(high, f64::min).max(ERROR_FLOOR);
        let decades = tandem_plot::decades(low, high);
        let (y0, y1) = (decades[0], *decades.last().expect("one decade at least"));
        let mut chart = ChartBuilder::on(&chart_area)
            .margin(12)
            .margin_right(36)
            .x_label_area_size(52)
            .y_label_area_size(100)
            .build_cartesian_2d(0.0..t_max, (y0..y1).log_scale().with_key_points(decades))?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(ERROR_AXIS)
            .y_label_formatter(&tandem_plot::decade_label)
            .label_style(("sans-serif", tandem_plot::LABEL_SIZE))
            .axis_desc_style(("sans-serif", tandem_plot::LABEL_SIZE))
            .draw()?;
        for s in &series {
            s.draw_on(&mut chart)?;
        }
        Ok(())
    }
}

/// Fig. 4 and 5 of each run and Fig. 6 of all in `out`, PNG and SVG.
pub fn draw_all(curves: &[Curves], out: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let mut paths = Vec::new();
    for run in curves {
        let png = |name: &str| out.join(format!("{}-{name}.png", run.label));
        paths.extend(tandem_plot::save(&Fig4(run), &png("fig4"))?);
        paths.extend(tandem_plot::save(&Fig5(run), &png("fig5"))?);
    }
    paths.extend(tandem_plot::save(&Fig6(curves), &out.join("fig6.png"))?);
    Ok(paths)
}
