//! The paper's figures of recorded runs, each a PNG and an SVG beside it:
//! Fig. 4 (master and slave of every state, paired by colour with the slave
//! dashed, the transient beside the whole run), Fig. 5 (the master's drive
//! u and the slave's control v, the transient beside the rest) and Fig. 6
//! (|e| of every run on a log axis with each certified run's bound).

use crate::downsample::Downsampled;
pub use crate::error_bound::AboveBound;
use crate::error_bound::{AgainstBound, ErrorBound};
use crate::figures::Metrics;
use crate::held_bound::HeldCurve;
use crate::signals::Signals;
use std::path::{Path, PathBuf};
use tandem_format::read::{Recording, Sample, Stored, Visit};
use tandem_format::ticks::ChannelFields;
use tandem_plot::plotters::coord::Shift;
use tandem_plot::plotters::prelude::*;
pub use tandem_plot::{COLORS, FONT_PATHS, PlotError};
use tandem_plot::{DrawResult, Entry, Figure, Series, legend_height, legend_strip, panel};

/// The first seconds, where the transient is, drawn in a panel of their
/// own beside the whole run.
pub const TRANSIENT_S: f64 = 2.0;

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
    /// A run whose answers were held: the held-input certificate's bound,
    /// tick by tick, in place of the on-time one.
    pub held_bound: Option<HeldCurve>,
    /// The names, units and panels of what is drawn.
    pub signals: Signals,
    /// Each state of the master, in the model's order.
    master: Vec<Downsampled>,
    slave: Vec<Downsampled>,
    /// Each input: the master's drive, the slave's control.
    drive: Vec<Downsampled>,
    control: Vec<Downsampled>,
    error: Downsampled,
    last_error_t: Option<f64>,
    error_high: f64,
    /// The largest |x_i| of the master (the scale of round-off in e).
    state_high: f64,
    /// The smallest |e| above 0 (the log axis' floor).
    error_low_positive: f64,
}

impl Default for Curves {
    fn default() -> Self {
        Self::of_signals(Signals::family())
    }
}

impl Curves {
    /// Empty curves for a run of these signals.
    pub fn of_signals(signals: Signals) -> Self {
        let curves = |n: usize| vec![Downsampled::default(); n];
        Self {
            label: String::new(),
            legend: String::new(),
            bound: None,
            bound_missing: None,
            held_bound: None,
            master: curves(signals.states.len()),
            slave: curves(signals.states.len()),
            drive: curves(signals.drives.len()),
            control: curves(signals.drives.len()),
            signals,
            error: Downsampled::default(),
            last_error_t: None,
            error_high: 1e-12,
            state_high: 0.0,
            error_low_positive: f64::INFINITY,
        }
    }

    /// The curves of a recording in memory.
    pub fn of(run: &Recording) -> Self {
        let fields =
            ChannelFields::of_file(&run.info()).unwrap_or_else(|_| ChannelFields::family());
        let mut curves = Self::of_signals(Signals::of_fields(&fields));
        curves.label = run.label.clone();
        curves.legend = run.label.clone();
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

    /// Where the drawn |e| first lies above its bound, and whether all of
    /// it that does lies within double precision's round-off of the states
    /// ([`ROUND_OFF_ULPS`] ε max|x|): the bound is exact arithmetic's.
    pub fn above_bound(&self) -> Option<AboveBound> {
        let bound = self.bound?;
        let above: Vec<(f64, f64)> = (self.error_points().into_iter())
            .filter(|&(t, e)| e > bound.at(t))
            .collect();
        let &(from, _) = above.first()?;
        let (highest, at) =
            (above.iter()).fold(
                (0.0, from),
                |best, &(t, e)| {
                    if e > best.0 { (e, t) } else { best }
                },
            );
        Some(AboveBound {
            from,
            highest,
            judged: AgainstBound::judge(highest, bound.at(at), self.state_high),
        })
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
                self.state_high = self.state_high.max(s.x.amax());
                push_each(&mut self.master, s.t, s.x.as_slice());
                push_each(&mut self.drive, s.t, s.u.as_slice());
            }
            Sample::Slave(s) => push_each(&mut self.slave, s.t, s.y.as_slice()),
            Sample::Control(c) => push_each(&mut self.control, c.t, c.v.as_slice()),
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

/// Each value at `t` onto its curve (the values past the curves' count are
/// the capacity's padding).
fn push_each(curves: &mut [Downsampled], t: f64, values: &[f64]) {
    for (curve, &value) in curves.iter_mut().zip(values) {
        curve.push(t, value);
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

/// Fig. 4: master and slave of every state, a row of panels per unit (the
/// paper's: (a) positions, (b) velocities), the transient beside the run.
pub struct Fig4<'a>(pub &'a Curves);

impl Fig4<'_> {
    /// A panel's curves: master solid, slave dashed, a colour per state.
    fn series(&self, states: &[usize]) -> Vec<Series> {
        let run = self.0;
        let pair = |i: usize| {
            let signal = &run.signals.states[i];
            let (name, unit) = (&signal.name, &signal.unit);
            let color = COLORS[i % COLORS.len()];
            [
                Series::solid(
                    format!("{name} master ({unit})"),
                    run.master[i].points(),
                    color,
                ),
                Series::dashed(
                    format!("{name} slave ({unit})"),
                    run.slave[i].points(),
                    color,
                ),
            ]
        };
        states.iter().flat_map(|&i| pair(i)).collect()
    }
}

impl Figure for Fig4<'_> {
    fn size(&self) -> (u32, u32) {
        (1600, 200 + 450 * self.0.signals.panels.len() as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let run = self.0;
        let panels = &run.signals.panels;
        let series: Vec<Vec<Series>> = panels.iter().map(|p| self.series(&p.states)).collect();
        let title = format!("Fig. 4 ({}): master (solid) and slave (dashed)", run.label);
        let rest = titled(root, &title)?;
        let legend: Vec<Entry> = series.iter().flat_map(|s| entries(s)).collect();
        let (strip, grid) = rest.split_vertically(legend_height(legend.len(), 4));
        legend_strip(&strip, &legend, 4)?;
        let rows = grid.split_evenly((panels.len(), 2));
        let [transient, whole] = run.windows();
        let whole = (transient.0, whole.1);
        for (row, (panel_of, series)) in panels.iter().zip(&series).enumerate() {
            let axes = ("t (s)", panel_of.axis.as_str());
            let name = |part: &str| format!("{}, {part}", panel_of.name);
            panel(
                &rows[2 * row],
                &name("transient"),
                axes,
                series,
                Some(transient),
            )?;
            panel(
                &rows[2 * row + 1],
                &name("whole run"),
                axes,
                series,
                Some(whole),
            )?;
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
        let signals = &run.signals;
        let series: Vec<Series> = (0..signals.drives.len())
            .flat_map(|j| {
                let drive = &signals.drives[j];
                [
                    Series::solid(
                        format!("{} ({})", drive.name, drive.unit),
                        run.drive[j].points(),
                        COLORS[(2 * j) % COLORS.len()],
                    ),
                    Series::solid(
                        signals.controls[j].clone(),
                        run.control[j].points(),
                        COLORS[(2 * j + 1) % COLORS.len()],
                    ),
                ]
            })
            .collect();
        let title = format!("Fig. 5 ({}): the control law v and the drive u", run.label);
        let rest = titled(root, &title)?;
        let legend = entries(&series);
        let (strip, grid) = rest.split_vertically(legend_height(legend.len(), 2));
        legend_strip(&strip, &legend, 2)?;
        let columns = grid.split_evenly((1, 2));
        let [transient, after] = run.windows();
        let axes = ("t (s)", signals.input_axis.as_str());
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
    /// The runs' own axis when they agree; the norm alone when not.
    fn error_axis(&self) -> String {
        let axis = |run: &Curves| run.signals.error_axis.clone();
        match self.0.split_first() {
            Some((first, rest)) if rest.iter().all(|r| axis(r) == axis(first)) => axis(first),
            _ => "‖e‖₂ = ‖y − x‖₂".into(),
        }
    }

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
            match (run.bound, run.bound_points(), &run.held_bound) {
                (Some(bound), Some(points), _) => {
                    let above = run.above_bound().map_or(String::new(), |a| a.describe());
                    let name =
                        format!("{}: certified bound {}{above}", run.label, bound.describe());
                    series.push(Series::dashed(name, points, color));
                    legend.push(Entry::of(series.last().expect("just pushed")));
                }
                (_, _, Some(held)) => {
                    let above = held.above.map_or(String::new(), |a| a.describe());
                    let name = format!(
                        "{}: certified bound, {}{above}",
                        run.label,
                        held.summary.describe()
                    );
                    series.push(Series::dashed(name, held.points.points(), color));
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
            .y_desc(self.error_axis())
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

#[cfg(test)]
mod tests {
    use super::*;
    use tandem::pwa_integrate::StateVector;
    use tandem_format::ticks::{ErrorTick, MasterTick};

    /// |e| at the given times under the bound e^(-t), the master's x1 at
    /// `state`.
    fn curves(errors: &[(f64, f64)], state: f64) -> Curves {
        let mut curves = Curves {
            bound: Some(ErrorBound {
                overshoot: 1.0,
                rate: 1.0,
                t0: 0.0,
                e0: 1.0,
            }),
            ..Curves::default()
        };
        for (seq, &(t, norm)) in errors.iter().enumerate() {
            let x = StateVector::from_fn(|i, _| if i == 0 { state } else { 0.0 });
            let (seq, u, e) = (seq as u64, Default::default(), Default::default());
            curves.take(&Sample::Master(MasterTick {
                t,
                seq,
                x,
                u,
                mode: 1,
                flags: 0,
            }));
            curves.take(&Sample::Error(ErrorTick { t, seq, e, norm }));
        }
        curves
    }

    #[test]
    fn an_error_above_its_bound_is_told_round_off_only_within_the_floor() {
        assert_eq!(curves(&[(0.0, 0.5), (1.0, 0.3)], 1.0).above_bound(), None);
        // e^-40 = 4e-18 under an error of 1e-15 with |x| = 2: round-off.
        let floor = curves(&[(0.0, 0.5), (40.0, 1e-15)], 2.0)
            .above_bound()
            .unwrap();
        assert!(floor.round_off(), "{floor:?}");
        assert_eq!(floor.from, 40.0);
        assert!(
            floor.describe().contains("round-off"),
            "{}",
            floor.describe()
        );
        // 0.5 at t = 2 over e^-2 = 0.135: the bound broken, said so.
        let broken = curves(&[(0.0, 0.5), (2.0, 0.5)], 2.0)
            .above_bound()
            .unwrap();
        assert!(!broken.round_off());
        assert!(broken.describe().contains("ABOVE it from t = 2.0 s"));
    }
}
