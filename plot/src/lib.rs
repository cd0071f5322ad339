//! Line charts shared by Tandem's tools, each written as a PNG and an SVG
//! from one drawing: a registered font (plotters draws no text without
//! one), a palette, titled panels of labelled series, a legend strip kept
//! off the curves and log axes labelled at every decade.

pub use plotters;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::error::Error;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Where Debian's fonts-dejavu-core puts its sans font.
pub const FONT_PATHS: [&str; 2] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Text sizes, large enough to read when a figure is put in a paper.
pub const TITLE_SIZE: u32 = 26;
pub const LABEL_SIZE: u32 = 19;

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("no font for plot labels: install fonts-dejavu-core (looked in {0:?})")]
    NoFont(Vec<&'static str>),
    #[error("drawing {path}: {message}")]
    Draw { path: PathBuf, message: String },
}

pub fn register_font() -> Result<(), PlotError> {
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

pub const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
];

/// What a drawing returns: any backend's error, boxed.
pub type DrawResult = Result<(), Box<dyn Error>>;

/// A figure drawn the same way on any backend, so that the PNG and the SVG
/// beside it are one drawing.
pub trait Figure {
    /// Width and height in pixels.
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static;
}

/// Writes `figure` as the PNG `png` and as an SVG beside it (the same name
/// ending in `.svg`); returns both paths.
pub fn save(figure: &impl Figure, png: &Path) -> Result<[PathBuf; 2], PlotError> {
    register_font()?;
    let png = png.to_path_buf();
    let svg = png.with_extension("svg");
    draw_on(figure, BitMapBackend::new(&png, figure.size()), &png)?;
    draw_on(figure, SVGBackend::new(&svg, figure.size()), &svg)?;
    Ok([png, svg])
}

fn draw_on<DB: DrawingBackend>(
    figure: &impl Figure,
    backend: DB,
    path: &Path,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let fail = |e: Box<dyn Error>| PlotError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let root = backend.into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(Box::new(e)))?;
    figure.draw(&root).map_err(fail)?;
    root.present().map_err(|e| fail(Box::new(e)))
}

/// One curve: legend, points, colour, dashed.
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub dashed: bool,
}

impl Series {
    pub fn solid(name: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Self {
            name: name.into(),
            points,
            color,
            dashed: false,
        }
    }

    pub fn dashed(name: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Self {
            dashed: true,
            ..Self::solid(name, points, color)
        }
    }

    /// The series' line on a chart of any coordinates.
    pub fn draw_on<DB: DrawingBackend, CT>(
        &self,
        chart: &mut ChartContext<'_, DB, CT>,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
        CT: plotters::coord::CoordTranslate<From = (f64, f64)>,
    {
        let style = ShapeStyle::from(&self.color).stroke_width(2);
        let points = self.points.iter().copied();
        if self.dashed {
            chart.draw_series(DashedLineSeries::new(points, 8, 5, style))?;
        } else {
            chart.draw_series(LineSeries::new(points, style))?;
        }
        Ok(())
    }
}

/// The points of `series` with x in `[x0, x1]`.
fn visible(series: &Series, x0: f64, x1: f64) -> impl Iterator<Item = (f64, f64)> + '_ {
    series
        .points
        .iter()
        .copied()
        .filter(move |&(x, _)| x >= x0 && x <= x1)
}

/// x over `window` (from the first to the last point where None), y over
/// the points in it, padded by 5 %.
pub fn bounds(series: &[Series], window: Option<(f64, f64)>) -> (f64, f64, f64, f64) {
    let (w0, w1) = window.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
    let mut b = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in series.iter().flat_map(|s| visible(s, w0, w1)) {
        b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
    }
    if !b.0.is_finite() {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let pad = ((b.3 - b.2) * 0.05).max(1e-9);
    let (x0, x1) = window.unwrap_or((b.0, b.1));
    (x0, x1.max(x0 + 1e-9), b.2 - pad, b.3 + pad)
}

/// One chart of `series` on `area` with a title and axis labels, over
/// `window` of x (all of it where None); the legend goes in a strip
/// ([`legend_strip`]), not here.
pub fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    (x_label, y_label): (&str, &str),
    series: &[Series],
    window: Option<(f64, f64)>,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (x0, x1, y0, y1) = bounds(series, window);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", LABEL_SIZE + 3))
        .margin(12)
        .margin_right(36)
        .x_label_area_size(52)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", LABEL_SIZE))
        .axis_desc_style(("sans-serif", LABEL_SIZE))
        .draw()?;
    for s in series {
        let clipped = Series {
            points: visible(s, x0, x1).collect(),
            ..s.clone()
        };
        clipped.draw_on(&mut chart)?;
    }
    Ok(())
}

/// How a legend entry shows its curve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line {
    Solid,
    Dashed,
    /// A note without a curve (what is not drawn, and why).
    None,
}

/// One legend entry.
#[derive(Debug, Clone)]
pub struct Entry {
    pub text: String,
    pub color: RGBColor,
    pub line: Line,
}

impl Entry {
    pub fn of(series: &Series) -> Self {
        Self {
            text: series.name.clone(),
            color: series.color,
            line: if series.dashed {
                Line::Dashed
            } else {
                Line::Solid
            },
        }
    }

    pub fn note(text: impl Into<String>) -> Self {
        Self {
            text: text.into(),
            color: BLACK,
            line: Line::None,
        }
    }
}

/// The legend in a strip of its own, `columns` entries a row, so it never
/// covers a curve.
pub fn legend_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
    columns: usize,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (width, _) = area.dim_in_pixel();
    let columns = columns.max(1);
    let column_width = (width as i32 - 24) / columns as i32;
    let row_height = LABEL_SIZE as i32 + 10;
    let font = ("sans-serif", LABEL_SIZE).into_font().color(&BLACK);
    for (i, entry) in entries.iter().enumerate() {
        let x = 12 + (i % columns) as i32 * column_width;
        let y = 8 + (i / columns) as i32 * row_height + row_height / 2;
        let style = ShapeStyle::from(&entry.color).stroke_width(3);
        let dashes: &[i32] = match entry.line {
            Line::Solid => &[0],
            Line::Dashed => &[0, 13, 26],
            Line::None => &[],
        };
        let length = if entry.line == Line::Solid { 34 } else { 8 };
        for dash in dashes {
            let x0 = x + dash;
            area.draw(&PathElement::new(vec![(x0, y), (x0 + length, y)], style))?;
        }
        area.draw(&Text::new(
            entry.text.clone(),
            (x + 44, y - LABEL_SIZE as i32 / 2 - 1),
            font.clone(),
        ))?;
    }
    Ok(())
}

/// The height of a legend strip of `entries` entries in `columns` columns.
pub fn legend_height(entries: usize, columns: usize) -> u32 {
    let rows = entries.div_ceil(columns.max(1)) as u32;
    16 + rows * (LABEL_SIZE + 10)
}

/// Every power of ten from below `low` to above `high`: a log axis' labels.
pub fn decades(low: f64, high: f64) -> Vec<f64> {
    let first = low.max(f64::MIN_POSITIVE).log10().floor() as i32;
    let last = high.max(low).log10().ceil() as i32;
    (first..=last).map(|e| 10f64.powi(e)).collect()
}

/// `1e-3` for 0.001: a decade's label.
pub fn decade_label(v: &f64) -> String {
    format!("1e{}", v.log10().round() as i32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_decade_of_the_range_is_a_label() {
        let d = decades(3e-13, 2.0);
        assert_eq!(d.len(), 15);
        assert_eq!(decade_label(&d[0]), "1e-13");
        assert_eq!(decade_label(d.last().unwrap()), "1e1");
    }

    #[test]
    fn bounds_follow_the_window() {
        let s = [Series::solid(
            "a",
            vec![(0.0, 100.0), (1.0, 1.0), (3.0, 2.0)],
            COLORS[0],
        )];
        let (x0, x1, y0, y1) = bounds(&s, Some((0.5, 3.0)));
        assert_eq!((x0, x1), (0.5, 3.0));
        assert!(
            y0 < 1.0 && y1 > 2.0 && y1 < 3.0,
            "the peak outside is left out"
        );
    }

    #[test]
    fn legend_rows_grow_with_the_entries() {
        assert_eq!(legend_height(4, 4), legend_height(1, 4));
        assert!(legend_height(5, 4) > legend_height(4, 4));
    }
}
