//! A tiny PNG plot writer for evaluation and simulation figures: line and scatter
//! series with axes, ticks, tick labels, a title and a colour legend, drawn with
//! the built-in 5×7 bitmap font of the crate-internal `font` module. Enough for "x against
//! frame" and "trajectory" figures, nothing more.
//!
//! ```no_run
//! use hpps_sim::plot::Figure;
//! let fig = Figure::new("x against frame")
//!     .x_label("frame")
//!     .y_label("x (m)")
//!     .line("ground truth", (0..100).map(|i| (i as f64, (i as f64 * 0.1).sin())))
//!     .scatter("estimate", vec![(10.0, 0.8), (20.0, 0.9)]);
//! fig.save_png(std::path::Path::new("x.png"), 640, 400, false).unwrap();
//! ```
//! Non-finite points (NaN) are skipped and break a line, which is how "no pose in
//! this frame" shows as a gap.
use crate::font::{ink, GLYPH_H, GLYPH_W};
use hpps::error::Result;
use image::{Rgb, RgbImage};
use std::path::Path;

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// Segments between consecutive finite points.
    Line,
    /// A small square at each point.
    Scatter,
}

/// One named series.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Data points `(x, y)`; non-finite points are skipped and break a line.
    pub points: Vec<(f64, f64)>,
    /// Line or scatter.
    pub style: Style,
    /// RGB colour; `None` takes the next colour of the default palette.
    pub color: Option<[u8; 3]>,
}

/// The default palette (matplotlib's "tab10" order).
pub const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];

/// A single plot: title, axis labels, series, optional fixed ranges.
#[derive(Clone, Debug, Default)]
pub struct Figure {
    /// Title above the plot area.
    pub title: String,
    /// Label under the x axis.
    pub x_label: String,
    /// Label beside the y axis.
    pub y_label: String,
    /// Series in drawing and legend order.
    pub series: Vec<Series>,
    /// Fixed x range `(lo, hi)`; `None` fits the data with a small margin.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range `(lo, hi)`; `None` fits the data with a small margin.
    pub y_range: Option<(f64, f64)>,
    /// Same metres per pixel on both axes (for trajectories).
    pub equal_aspect: bool,
}

const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
const BLACK: Rgb<u8> = Rgb([0, 0, 0]);
const GRID: Rgb<u8> = Rgb([225, 225, 225]);

impl Figure {
    /// An empty figure with this title.
    pub fn new(title: impl Into<String>) -> Self {
        Figure { title: title.into(), ..Default::default() }
    }
    /// Sets the x-axis label.
    pub fn x_label(mut self, s: impl Into<String>) -> Self {
        self.x_label = s.into();
        self
    }
    /// Sets the y-axis label.
    pub fn y_label(mut self, s: impl Into<String>) -> Self {
        self.y_label = s.into();
        self
    }
    /// Adds a line series.
    pub fn line(mut self, name: impl Into<String>, pts: impl IntoIterator<Item = (f64, f64)>) -> Self {
        self.add(name, pts, Style::Line, None);
        self
    }
    /// Adds a scatter series.
    pub fn scatter(mut self, name: impl Into<String>, pts: impl IntoIterator<Item = (f64, f64)>) -> Self {
        self.add(name, pts, Style::Scatter, None);
        self
    }
    /// Adds a series with an explicit style and colour (by `&mut`, for loops).
    pub fn add(
        &mut self,
        name: impl Into<String>,
        pts: impl IntoIterator<Item = (f64, f64)>,
        style: Style,
        color: Option<[u8; 3]>,
    ) {
        self.series.push(Series {
            name: name.into(),
            points: pts.into_iter().collect(),
            style,
            color,
        });
    }
    /// Fixes the x range to `[lo, hi]` instead of fitting the data.
    pub fn x_range(mut self, lo: f64, hi: f64) -> Self {
        self.x_range = Some((lo, hi));
        self
    }
    /// Fixes the y range to `[lo, hi]` instead of fitting the data.
    pub fn y_range(mut self, lo: f64, hi: f64) -> Self {
        self.y_range = Some((lo, hi));
        self
    }
    /// Same units per pixel on both axes when `on` (for trajectories).
    pub fn equal_aspect(mut self, on: bool) -> Self {
        self.equal_aspect = on;
        self
    }

    fn data_range(&self, axis_x: bool) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for s in &self.series {
            for &(x, y) in &s.points {
                let v = if axis_x { x } else { y };
                if x.is_finite() && y.is_finite() {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
        }
        if !lo.is_finite() {
            return (0.0, 1.0);
        }
        if hi - lo < 1e-12 {
            let d = if lo.abs() > 1e-9 { lo.abs() * 0.1 } else { 1.0 };
            return (lo - d, hi + d);
        }
        let pad = (hi - lo) * 0.04;
        (lo - pad, hi + pad)
    }

    /// Draws the figure into a new `w × h` image (minimum 120 × 90).
    pub fn render(&self, w: u32, h: u32) -> RgbImage {
        let (w, h) = (w.max(120), h.max(90));
        let mut img = RgbImage::from_pixel(w, h, WHITE);
        let sc = if w >= 900 { 2 } else { 1 };
        let lh = (GLYPH_H as i64 + 3) * sc;
        let (left, right, top, bottom) = (8 * (GLYPH_W as i64 + 1) * sc + 12, 12i64, lh + 8, 2 * lh + 10);
        let (pw, ph) = (w as i64 - left - right, h as i64 - top - bottom);
        if pw < 10 || ph < 10 {
            return img;
        }
        let (mut x0, mut x1) = self.x_range.unwrap_or_else(|| self.data_range(true));
        let (mut y0, mut y1) = self.y_range.unwrap_or_else(|| self.data_range(false));
        if self.equal_aspect {
            let mx = (x1 - x0) / pw as f64;
            let my = (y1 - y0) / ph as f64;
            let m = mx.max(my);
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            x0 = cx - m * pw as f64 / 2.0;
            x1 = cx + m * pw as f64 / 2.0;
            y0 = cy - m * ph as f64 / 2.0;
            y1 = cy + m * ph as f64 / 2.0;
        }
        let to_px = |x: f64, y: f64| -> (f64, f64) {
            (left as f64 + (x - x0) / (x1 - x0) * pw as f64, top as f64 + (y1 - y) / (y1 - y0) * ph as f64)
        };
        // Grid, ticks and tick labels.
        for (t, label) in ticks(x0, x1) {
            let (px, _) = to_px(t, y0);
            let px = px.round() as i64;
            vline(&mut img, px, top, top + ph, GRID);
            vline(&mut img, px, top + ph, top + ph + 4, BLACK);
            let tw = text_width(&label, sc);
            draw_text(&mut img, px - tw / 2, top + ph + 6, &label, sc, BLACK);
        }
        for (t, label) in ticks(y0, y1) {
            let (_, py) = to_px(x0, t);
            let py = py.round() as i64;
            hline(&mut img, left, left + pw, py, GRID);
            hline(&mut img, left - 4, left, py, BLACK);
            let tw = text_width(&label, sc);
            draw_text(&mut img, left - 6 - tw, py - (GLYPH_H as i64 * sc) / 2, &label, sc, BLACK);
        }
        // Frame.
        hline(&mut img, left, left + pw, top, BLACK);
        hline(&mut img, left, left + pw, top + ph, BLACK);
        vline(&mut img, left, top, top + ph, BLACK);
        vline(&mut img, left + pw, top, top + ph, BLACK);
        // Series, clipped to the plot area.
        let clip = (left, top, left + pw, top + ph);
        for (i, s) in self.series.iter().enumerate() {
            let c = Rgb(s.color.unwrap_or(PALETTE[i % PALETTE.len()]));
            let mut prev: Option<(f64, f64)> = None;
            for &(x, y) in &s.points {
                if !(x.is_finite() && y.is_finite()) {
                    prev = None;
                    continue;
                }
                let p = to_px(x, y);
                match s.style {
                    Style::Line => {
                        if let Some(q) = prev {
                            draw_segment(&mut img, q, p, c, clip);
                        }
                    }
                    Style::Scatter => {
                        let (px, py) = (p.0.round() as i64, p.1.round() as i64);
                        for dy in -1..=1 {
                            for dx in -1..=1 {
                                put(&mut img, px + dx, py + dy, c, clip);
                            }
                        }
                    }
                }
                prev = Some(p);
            }
        }
        // Title, axis labels.
        let tw = text_width(&self.title, sc);
        draw_text(&mut img, left + (pw - tw) / 2, 4, &self.title, sc, BLACK);
        let xw = text_width(&self.x_label, sc);
        draw_text(&mut img, left + (pw - xw) / 2, top + ph + 6 + lh, &self.x_label, sc, BLACK);
        draw_text(&mut img, 4, 4, &self.y_label, sc, BLACK);
        // Legend, top-right inside the plot.
        let lw = self.series.iter().map(|s| text_width(&s.name, sc)).max().unwrap_or(0) + 16 * sc + 8;
        let (lx, mut ly) = (left + pw - lw - 4, top + 4);
        if !self.series.is_empty() {
            let lbh = self.series.len() as i64 * lh + 6;
            fill_rect(&mut img, lx, ly, lw, lbh, WHITE);
            for x in lx..lx + lw {
                put(&mut img, x, ly, GRID, (0, 0, w as i64, h as i64));
                put(&mut img, x, ly + lbh, GRID, (0, 0, w as i64, h as i64));
            }
            ly += 4;
            for (i, s) in self.series.iter().enumerate() {
                let c = Rgb(s.color.unwrap_or(PALETTE[i % PALETTE.len()]));
                fill_rect(&mut img, lx + 4, ly + 2 * sc, 10 * sc, 3 * sc, c);
                draw_text(&mut img, lx + 8 + 12 * sc, ly, &s.name, sc, BLACK);
                ly += lh;
            }
        }
        img
    }

    /// Renders and saves as PNG; refuses to replace an existing file unless `force`.
    pub fn save_png(&self, path: &Path, w: u32, h: u32, force: bool) -> Result<()> {
        save_image(&self.render(w, h), path, force)
    }
}

/// Renders several figures into one PNG, `cols` per row, each `cell_w × cell_h`
/// (like the paper's four-panel x / y / θ / trajectory figures).
pub fn save_grid(figs: &[Figure], cols: u32, cell_w: u32, cell_h: u32, path: &Path, force: bool) -> Result<()> {
    let cols = cols.max(1);
    let rows = (figs.len() as u32).div_ceil(cols).max(1);
    let mut img = RgbImage::from_pixel(cols * cell_w, rows * cell_h, WHITE);
    for (i, f) in figs.iter().enumerate() {
        let sub = f.render(cell_w, cell_h);
        let (ox, oy) = ((i as u32 % cols) * cell_w, (i as u32 / cols) * cell_h);
        for (x, y, p) in sub.enumerate_pixels() {
            if x + ox < img.width() && y + oy < img.height() {
                img.put_pixel(x + ox, y + oy, *p);
            }
        }
    }
    save_image(&img, path, force)
}

fn save_image(img: &RgbImage, path: &Path, force: bool) -> Result<()> {
    hpps::output::write_png(img, path, force)
}

/// "Nice" tick positions (1, 2, 5 × 10^k steps) with labels.
fn ticks(lo: f64, hi: f64) -> Vec<(f64, String)> {
    let span = hi - lo;
    if !span.is_finite() || span <= 0.0 {
        return vec![];
    }
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let decimals = if step >= 1.0 { 0 } else { (-step.log10().floor()) as usize };
    let mut out = vec![];
    let mut t = (lo / step).ceil() * step;
    while t <= hi + 1e-9 * step && out.len() < 50 {
        let v = if t.abs() < step * 1e-9 { 0.0 } else { t };
        out.push((v, format!("{v:.decimals$}")));
        t += step;
    }
    out
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>, clip: (i64, i64, i64, i64)) {
    let inside_clip = x >= clip.0 && y >= clip.1 && x <= clip.2 && y <= clip.3;
    if inside_clip && x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn full(img: &RgbImage) -> (i64, i64, i64, i64) {
    (0, 0, img.width() as i64 - 1, img.height() as i64 - 1)
}

fn hline(img: &mut RgbImage, x0: i64, x1: i64, y: i64, c: Rgb<u8>) {
    let cl = full(img);
    for x in x0..=x1 {
        put(img, x, y, c, cl);
    }
}

fn vline(img: &mut RgbImage, x: i64, y0: i64, y1: i64, c: Rgb<u8>) {
    let cl = full(img);
    for y in y0..=y1 {
        put(img, x, y, c, cl);
    }
}

fn fill_rect(img: &mut RgbImage, x: i64, y: i64, w: i64, h: i64, c: Rgb<u8>) {
    let cl = full(img);
    for yy in y..y + h {
        for xx in x..x + w {
            put(img, xx, yy, c, cl);
        }
    }
}

/// A 2-pixel-wide segment by stepping along its longer axis.
fn draw_segment(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: Rgb<u8>, clip: (i64, i64, i64, i64)) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let n = dx.abs().max(dy.abs()).ceil().clamp(1.0, 20000.0) as i64;
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let (x, y) = ((a.0 + t * dx).round() as i64, (a.1 + t * dy).round() as i64);
        put(img, x, y, c, clip);
        put(img, x + 1, y, c, clip);
        put(img, x, y + 1, c, clip);
    }
}

fn text_width(s: &str, sc: i64) -> i64 {
    s.chars().count() as i64 * (GLYPH_W as i64 + 1) * sc
}

fn draw_text(img: &mut RgbImage, x: i64, y: i64, s: &str, sc: i64, c: Rgb<u8>) {
    let cl = full(img);
    for (i, ch) in s.chars().enumerate() {
        let ox = x + i as i64 * (GLYPH_W as i64 + 1) * sc;
        for row in 0..GLYPH_H {
            for col in 0..GLYPH_W {
                if ink(ch, col, row) {
                    for sy in 0..sc {
                        for sx in 0..sc {
                            put(img, ox + col as i64 * sc + sx, y + row as i64 * sc + sy, c, cl);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice() {
        let t = ticks(0.0, 10.0);
        assert_eq!(t.first().unwrap().1, "0");
        assert_eq!(t.last().unwrap().1, "10");
        let t = ticks(-0.13, 0.42);
        assert!(t.iter().all(|(v, _)| (v * 10.0 - (v * 10.0).round()).abs() < 1e-9));
    }

    #[test]
    fn series_colours_land_in_the_plot() {
        let fig = Figure::new("t").line("a", vec![(0.0, 0.0), (1.0, 1.0)]).scatter("b", vec![(0.5, 0.2)]);
        let img = fig.render(320, 240);
        let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        assert!(count(PALETTE[0]) > 100, "line drawn");
        assert!(count(PALETTE[1]) >= 9, "scatter drawn");
        // NaN breaks the line: no segment across the gap.
        let gap = Figure::new("g").line("a", vec![(0.0, 0.0), (f64::NAN, f64::NAN), (1.0, 1.0)]);
        let img2 = gap.render(320, 240);
        let n2 = img2.pixels().filter(|p| p.0 == PALETTE[0]).count();
        assert!(n2 < 60, "only the legend swatch, got {n2}");
    }
}
