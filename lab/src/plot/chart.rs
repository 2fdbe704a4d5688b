//! Draws learning-curve bands into a PNG with plotters' bitmap backend: one colour per series
//! (SOAP, PPOEM and PPO always in the same colours), a translucent min–max band under a solid
//! mean line, x = env steps, y = ep_return_mean (or an evaluation's mean reward), legend, title = env id.
use super::band::Band;
use super::font::{self, FAMILY};
use anyhow::{anyhow, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

/// One curve of the figure.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// The band to draw.
    pub band: Band,
}

/// The y axis of training curves (progress.csv).
pub const TRAINING_Y: &str = "ep_return_mean";
/// The y axis of evaluation curves (eval.csv).
pub const EVAL_Y: &str = "eval mean_reward";

/// matplotlib's tab10 colours: the paper's figures are matplotlib's.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The colour of the `index`-th series labelled `label`: fixed for the six algorithms, so every
/// figure shows SOAP in blue, PPOEM orange, PPO green, PPOC red, DAC purple and PPO-LSTM brown.
fn colour(label: &str, index: usize) -> RGBColor {
    match label {
        "soap" => PALETTE[0],
        "ppoem" => PALETTE[1],
        "ppo" => PALETTE[2],
        "ppoc" => PALETTE[3],
        "dac" => PALETTE[4],
        "ppo-lstm" => PALETTE[5],
        _ => PALETTE[(index + 6) % PALETTE.len()],
    }
}

/// Writes `series` as a `width` × `height` PNG at `path`, `y_desc` naming the y axis.
pub fn draw(path: &Path, title: &str, y_desc: &str, series: &[Series], (width, height): (u32, u32)) -> Result<()> {
    let text = font::text_available();
    let (x0, x1, y0, y1) = bounds(series);
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    let err = |e: &dyn std::fmt::Display| anyhow!("cannot draw {}: {e}", path.display());
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut builder = ChartBuilder::on(&root);
    builder.margin(16);
    if text {
        builder
            .caption(title, (FAMILY, 26))
            .x_label_area_size(48)
            .y_label_area_size(72);
    } else {
        builder.x_label_area_size(8).y_label_area_size(8);
    }
    let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(|e| err(&e))?;
    let decimals = (-((y1 - y0) / 10.0).log10().floor()).clamp(0.0, 6.0) as usize;
    let y_label = move |y: &f64| value_label(*y, decimals);
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(RGBColor(235, 235, 235));
    if text {
        mesh.x_desc("env steps")
            .y_desc(y_desc)
            .label_style((FAMILY, 15))
            .axis_desc_style((FAMILY, 17))
            .x_label_formatter(&|x| steps_label(*x))
            .y_label_formatter(&y_label);
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(|e| err(&e))?;
    draw_series(&mut chart, series, text).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

/// The axes' ranges: every band's extent, the values padded by 5%; a unit square when there
/// is nothing to show.
fn bounds(series: &[Series]) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &x in &s.band.x {
            (x0, x1) = (x0.min(x), x1.max(x));
        }
        for &y in s.band.min.iter().chain(&s.band.max) {
            (y0, y1) = (y0.min(y), y1.max(y));
        }
    }
    if !(x0.is_finite() && y0.is_finite()) {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |lo: f64, hi: f64| {
        let m = if hi > lo {
            (hi - lo) * 0.05
        } else {
            lo.abs().max(1.0) * 0.05
        };
        (lo - m, hi + m)
    };
    let (y0, y1) = pad(y0, y1);
    let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
    (x0, x1, y0, y1)
}

/// The series on `chart`, with a legend when text can be drawn.
fn draw_series<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    series: &[Series],
    text: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    // Every band first, then every mean line, so no band veils another series' line.
    for (i, s) in series.iter().enumerate() {
        let c = colour(&s.label, i);
        let b = &s.band;
        let outline: Vec<(f64, f64)> =
            b.x.iter()
                .copied()
                .zip(b.max.iter().copied())
                .chain(b.x.iter().copied().zip(b.min.iter().copied()).rev())
                .collect();
        chart.draw_series(std::iter::once(Polygon::new(outline, c.mix(0.2).filled())))?;
    }
    for (i, s) in series.iter().enumerate() {
        let c = colour(&s.label, i);
        let b = &s.band;
        let line = chart.draw_series(LineSeries::new(
            b.x.iter().copied().zip(b.mean.iter().copied()),
            c.stroke_width(2),
        ))?;
        if text {
            line.label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
        }
    }
    if text && !series.is_empty() {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font((FAMILY, 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .draw()?;
    }
    Ok(())
}

/// Env steps as the axis shows them: 40k, 1.5M.
fn steps_label(x: f64) -> String {
    let a = x.abs();
    if a >= 1e6 {
        format!("{}M", trim(x / 1e6))
    } else if a >= 1e3 {
        format!("{}k", trim(x / 1e3))
    } else {
        trim(x)
    }
}

/// A return on the y axis with `decimals` places, never "-0.0".
fn value_label(y: f64, decimals: usize) -> String {
    let s = format!("{y:.decimals$}");
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

fn trim(x: f64) -> String {
    let s = format!("{x:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

#[cfg(test)]
mod tests {
    #[test]
    fn step_labels_are_short() {
        assert_eq!(super::steps_label(40_000.0), "40k");
        assert_eq!(super::steps_label(1_500_000.0), "1.5M");
        assert_eq!(super::steps_label(512.0), "512");
        assert_eq!(super::steps_label(0.0), "0");
        assert_eq!(super::value_label(-0.001, 1), "0.0");
        assert_eq!(super::value_label(-0.25, 2), "-0.25");
    }
}
