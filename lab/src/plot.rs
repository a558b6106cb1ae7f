//! Figures of the analyses, as PNG and SVG: mean IoU with a ±1 σ band
//! against a noise level, and a correlation heatmap. Text in the PNGs uses
//! DejaVu Sans shipped in `assets/fonts` (plotters' bitmap backend has no
//! font of its own; no system fonts are needed). The SVGs carry the text as
//! text.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// A plot that could not be drawn or written is an output error; the
/// message names the file.
pub use pedrisk_plugins::OutputError as PlotError;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is ours and known to parse; a failure would show as missing text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One curve: a name, its colour index, dashed or solid, and (x, mean, σ) points.
pub struct Curve {
    pub name: String,
    pub colour: usize,
    pub dashed: bool,
    pub points: Vec<(f64, f64, f64)>,
}

/// A line plot with ±1 σ bands.
pub struct BandPlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub curves: Vec<Curve>,
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn draw_bands<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, p: &BandPlot) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let xs = p.curves.iter().flat_map(|c| c.points.iter().map(|q| q.0));
    let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    let (x0, x1) = if x0.is_finite() && x1 > x0 { (x0, x1) } else { (0.0, 1.0) };
    let mut chart = ChartBuilder::on(&root)
        .caption(&p.title, ("sans-serif", 26))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, 0f64..100f64)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(&p.x_label)
        .y_desc(&p.y_label)
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    for c in &p.curves {
        let colour = COLOURS[c.colour % COLOURS.len()];
        let mut band: Vec<(f64, f64)> = c.points.iter().map(|&(x, m, s)| (x, (m + s).min(100.0))).collect();
        band.extend(c.points.iter().rev().map(|&(x, m, s)| (x, (m - s).max(0.0))));
        chart.draw_series(std::iter::once(Polygon::new(band, colour.mix(0.12)))).map_err(err)?;
    }
    for c in &p.curves {
        let colour = COLOURS[c.colour % COLOURS.len()];
        let style = colour.stroke_width(3);
        let pts: Vec<(f64, f64)> = c.points.iter().map(|&(x, m, _)| (x, m)).collect();
        let dashed = c.dashed;
        let series = if dashed {
            chart.draw_series(DashedLineSeries::new(pts, 10, 6, style)).map_err(err)?
        } else {
            chart.draw_series(LineSeries::new(pts, style)).map_err(err)?
        };
        series.label(&c.name).legend(move |(x, y)| {
            if dashed {
                PathElement::new(vec![(x, y), (x + 9, y)], colour.stroke_width(3))
            } else {
                PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
            }
        });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 17))
        .draw()
        .map_err(err)?;
    root.present().map_err(|e| PlotError(err(e)))
}

/// Writes `stem.png` and `stem.svg`.
pub fn band_plot(stem: &Path, p: &BandPlot) -> Result<(), PlotError> {
    register_font();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    // Each file whole or not at all (pedrisk_output).
    pedrisk_output::write_via(&png, |tmp| {
        draw_bands(BitMapBackend::new(tmp, (1100, 700)).into_drawing_area(), p)
            .map_err(|e| PlotError(format!("{}: {e}", png.display())))
    })?;
    pedrisk_output::write_via(&svg, |tmp| {
        draw_bands(SVGBackend::new(tmp, (1100, 700)).into_drawing_area(), p)
            .map_err(|e| PlotError(format!("{}: {e}", svg.display())))
    })
}

/// A square matrix of values in [−1, 1], with names.
pub struct Heatmap {
    pub title: String,
    pub names: Vec<String>,
    pub values: Vec<Vec<f64>>,
}

/// Diverging blue-white-red.
fn diverging(v: f64) -> RGBColor {
    let v = v.clamp(-1.0, 1.0);
    let mix = |a: u8, b: u8, t: f64| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
    if v >= 0.0 {
        RGBColor(mix(255, 178, v), mix(255, 24, v), mix(255, 43, v))
    } else {
        RGBColor(mix(255, 33, -v), mix(255, 102, -v), mix(255, 172, -v))
    }
}

fn draw_heatmap<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, h: &Heatmap) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let n = h.names.len() as i32;
    let (left, top, cell) = (330, 90, 78);
    let title = ("sans-serif", 26).into_font().color(&BLACK).pos(Pos::new(HPos::Center, VPos::Top));
    let (w, _) = root.dim_in_pixel();
    root.draw(&Text::new(h.title.clone(), (w as i32 / 2, 20), title)).map_err(err)?;
    let label = ("sans-serif", 17).into_font().color(&BLACK);
    for (i, name) in h.names.iter().enumerate() {
        let y = top + i as i32 * cell + cell / 2;
        let row = label.clone().pos(Pos::new(HPos::Right, VPos::Center));
        root.draw(&Text::new(format!("{name}  ({})", i + 1), (left - 10, y), row)).map_err(err)?;
        let x = left + i as i32 * cell + cell / 2;
        let col = label.clone().pos(Pos::new(HPos::Center, VPos::Top));
        root.draw(&Text::new(format!("({})", i + 1), (x, top + n * cell + 8), col)).map_err(err)?;
        for (j, &v) in h.values[i].iter().enumerate() {
            let (x0, y0) = (left + j as i32 * cell, top + i as i32 * cell);
            root.draw(&Rectangle::new([(x0, y0), (x0 + cell, y0 + cell)], diverging(v).filled())).map_err(err)?;
            root.draw(&Rectangle::new([(x0, y0), (x0 + cell, y0 + cell)], BLACK.mix(0.3))).map_err(err)?;
            let ink = if v.abs() > 0.6 { WHITE } else { BLACK };
            let text = ("sans-serif", 17).into_font().color(&ink).pos(Pos::new(HPos::Center, VPos::Center));
            root.draw(&Text::new(format!("{v:+.2}"), (x0 + cell / 2, y0 + cell / 2), text)).map_err(err)?;
        }
    }
    // Colour scale.
    let (sx, sy) = (left + n * cell + 40, top);
    for k in 0..=40 {
        let v = 1.0 - k as f64 / 20.0;
        let y = sy + k * (n * cell) / 41;
        root.draw(&Rectangle::new([(sx, y), (sx + 24, y + (n * cell) / 41 + 1)], diverging(v).filled()))
            .map_err(err)?;
    }
    let scale = label.pos(Pos::new(HPos::Left, VPos::Center));
    for (v, k) in [(1.0, 0), (0.0, 20), (-1.0, 40)] {
        let y = sy + k * (n * cell) / 41 + 4;
        root.draw(&Text::new(format!("{v:+.0}"), (sx + 32, y), scale.clone())).map_err(err)?;
    }
    root.present().map_err(|e| PlotError(err(e)))
}

/// Writes `stem.png` and `stem.svg`.
pub fn heatmap(stem: &Path, h: &Heatmap) -> Result<(), PlotError> {
    register_font();
    let n = h.names.len() as u32;
    let size = (330 + n * 78 + 140, 90 + n * 78 + 60);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    pedrisk_output::write_via(&png, |tmp| {
        draw_heatmap(BitMapBackend::new(tmp, size).into_drawing_area(), h)
            .map_err(|e| PlotError(format!("{}: {e}", png.display())))
    })?;
    pedrisk_output::write_via(&svg, |tmp| {
        draw_heatmap(SVGBackend::new(tmp, size).into_drawing_area(), h)
            .map_err(|e| PlotError(format!("{}: {e}", svg.display())))
    })
}
