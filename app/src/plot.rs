//! Charts for reports (`report.md`'s training curves, and any figure a command writes): line
//! charts with axes, ticks, axis titles with units, a legend and optional error bars, drawn with
//! plotters into an RGB image. Text uses the Ubuntu font that egui embeds, so no system font is
//! needed.

use anyhow::{anyhow, Result};
use image::RgbImage;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::prelude::*;
use std::sync::OnceLock;

/// The font family every chart uses (registered once).
const FAMILY: &str = "sans-serif";

fn register_font() -> Result<()> {
    static DONE: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font(
            FAMILY,
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        )
        .map_err(|_| "the embedded Ubuntu font did not load".to_string())
    })
    .clone()
    .map_err(|e| anyhow!(e))
}

/// One series of a [`LineChart`].
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    /// Points in data units; non-finite ones are left out.
    pub points: Vec<(f64, f64)>,
    pub colour: [u8; 3],
    /// Optional `(low, high)` per point, drawn as error bars.
    pub error: Option<Vec<(f64, f64)>>,
}

impl Series {
    pub fn new(label: impl Into<String>, colour: [u8; 3], points: Vec<(f64, f64)>) -> Self {
        Series {
            label: label.into(),
            points,
            colour,
            error: None,
        }
    }
}

/// A line chart: title, axis titles (with units) and series.
#[derive(Debug, Clone)]
pub struct LineChart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// A logarithmic y axis (losses spanning decades).
    pub log_y: bool,
    pub series: Vec<Series>,
}

/// Two series colours that read well together (and in grey).
pub const BLUE: [u8; 3] = [31, 119, 180];
pub const ORANGE: [u8; 3] = [255, 127, 14];

impl LineChart {
    /// The x and y ranges over every finite point (and error bar), padded a little.
    fn ranges(&self) -> Option<((f64, f64), (f64, f64))> {
        let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
        let mut ys = (f64::INFINITY, f64::NEG_INFINITY);
        let mut see_y = |y: f64| {
            if y.is_finite() && (!self.log_y || y > 0.0) {
                ys = (ys.0.min(y), ys.1.max(y));
            }
        };
        for s in &self.series {
            for (i, &(x, y)) in s.points.iter().enumerate() {
                if !(x.is_finite() && y.is_finite()) {
                    continue;
                }
                xs = (xs.0.min(x), xs.1.max(x));
                see_y(y);
                if let Some((lo, hi)) = s.error.as_ref().and_then(|e| e.get(i)) {
                    see_y(*lo);
                    see_y(*hi);
                }
            }
        }
        if !(xs.0.is_finite() && ys.0.is_finite()) {
            return None;
        }
        if xs.1 <= xs.0 {
            xs = (xs.0 - 0.5, xs.1 + 0.5);
        }
        if self.log_y {
            ys = (ys.0 / 1.3, ys.1 * 1.3);
        } else {
            let pad = ((ys.1 - ys.0) * 0.05).max(1e-9);
            ys = (
                (ys.0 - pad).min(if ys.0 >= 0.0 { 0.0 } else { ys.0 }),
                ys.1 + pad,
            );
        }
        Some((xs, ys))
    }

    /// Draws the chart at `width × height` pixels. A chart with no finite point is an error.
    pub fn render(&self, width: u32, height: u32) -> Result<RgbImage> {
        register_font()?;
        let ((x0, x1), (y0, y1)) = self
            .ranges()
            .ok_or_else(|| anyhow!("chart {:?}: no finite point to draw", self.title))?;
        let mut buf = vec![255u8; width as usize * height as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
            let err = |e: DrawingAreaErrorKind<_>| anyhow!("chart {:?}: {e}", self.title);
            root.fill(&WHITE).map_err(err)?;
            let mut builder = ChartBuilder::on(&root);
            builder
                .caption(&self.title, (FAMILY, 18))
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(60);
            if self.log_y {
                let mut chart = builder
                    .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                    .map_err(err)?;
                self.draw(&mut chart).map_err(err)?;
            } else {
                let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(err)?;
                self.draw(&mut chart).map_err(err)?;
            }
            root.present().map_err(err)?;
        }
        RgbImage::from_raw(width, height, buf)
            .ok_or_else(|| anyhow!("chart {:?}: buffer size", self.title))
    }

    fn draw<'a, DB, Y>(
        &self,
        chart: &mut ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
    ) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>>
    where
        DB: DrawingBackend + 'a,
        Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
    {
        let integer_x = self
            .series
            .iter()
            .flat_map(|s| &s.points)
            .all(|(x, _)| !x.is_finite() || x.fract() == 0.0);
        let x_format = move |x: &f64| {
            if integer_x {
                format!("{x:.0}")
            } else {
                format!("{x}")
            }
        };
        chart
            .configure_mesh()
            .x_label_formatter(&x_format)
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for s in &self.series {
            let [r, g, b] = s.colour;
            let colour = RGBColor(r, g, b);
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite() && (!self.log_y || *y > 0.0))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))?
                .label(&s.label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            if pts.len() <= 30 {
                chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))?;
            }
            if let Some(err) = &s.error {
                chart.draw_series(
                    s.points
                        .iter()
                        .zip(err)
                        .filter(|(&(x, _), &(lo, hi))| {
                            x.is_finite() && lo.is_finite() && hi.is_finite()
                        })
                        .map(|(&(x, _), &(lo, hi))| {
                            ErrorBar::new_vertical(x, lo, (lo + hi) / 2.0, hi, colour, 8)
                        }),
                )?;
            }
        }
        chart
            .configure_series_labels()
            .label_font((FAMILY, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .draw()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart(log_y: bool) -> LineChart {
        LineChart {
            title: "training".into(),
            x_label: "epoch".into(),
            y_label: "MSE (normalised joints²)".into(),
            log_y,
            series: vec![
                Series::new(
                    "train",
                    BLUE,
                    (1..=20).map(|e| (e as f64, 1.0 / e as f64)).collect(),
                ),
                Series::new(
                    "val",
                    ORANGE,
                    (1..=20).map(|e| (e as f64, 1.5 / e as f64)).collect(),
                ),
            ],
        }
    }

    fn count(img: &RgbImage, c: [u8; 3]) -> usize {
        img.pixels().filter(|p| p.0 == c).count()
    }

    #[test]
    fn both_series_and_dark_text_are_drawn() {
        for log_y in [false, true] {
            let img = chart(log_y).render(480, 300).unwrap();
            assert!(count(&img, BLUE) > 100, "log_y {log_y}");
            assert!(count(&img, ORANGE) > 100, "log_y {log_y}");
            // Tick labels, axis titles and the caption are black text.
            let dark = img.pixels().filter(|p| p.0.iter().all(|&v| v < 60)).count();
            assert!(dark > 500, "only {dark} dark pixels: no text?");
        }
    }

    #[test]
    fn error_bars_are_drawn_in_the_series_colour() {
        let mut c = chart(false);
        c.series.truncate(1);
        let plain = count(&c.render(480, 300).unwrap(), BLUE);
        c.series[0].error = Some(
            c.series[0]
                .points
                .iter()
                .map(|&(_, y)| (y - 0.1, y + 0.1))
                .collect(),
        );
        let barred = count(&c.render(480, 300).unwrap(), BLUE);
        assert!(barred > plain + 100, "{barred} vs {plain}");
    }

    #[test]
    fn a_chart_without_finite_points_is_an_error_naming_it() {
        let mut c = chart(false);
        for s in &mut c.series {
            s.points = vec![(f64::NAN, 1.0)];
        }
        let e = c.render(100, 100).unwrap_err().to_string();
        assert!(e.contains("training"), "{e}");
    }
}
