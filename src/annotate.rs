//! Image files in and annotated pictures out, shared by `detect`, `keypoints` and the demo.
use hpps_sim::font::{ink, GLYPH_H, GLYPH_W};
use image::{Rgba, RgbaImage};
use std::path::Path;

/// A message-only error for the command line.
#[derive(Debug)]
pub struct CliError(pub String);

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CliError {}

/// An image file's reader, its format recognised by content (a PNG named `.jpg` is read as
/// the PNG it is), with the errors a user can act on.
fn reader(path: &Path) -> Result<image::ImageReader<std::io::BufReader<std::fs::File>>, CliError> {
    if path.is_dir() {
        return Err(CliError(format!("{}: is a directory, not an image file", path.display())));
    }
    let fail = |e: &dyn std::fmt::Display| CliError(format!("{}: cannot read image: {e}", path.display()));
    let r = image::ImageReader::open(path).map_err(|e| fail(&e))?;
    let r = r.with_guessed_format().map_err(|e| fail(&e))?;
    if r.format().is_none() {
        return Err(CliError(format!(
            "{}: not an image this tool reads (PNG, JPEG, BMP, GIF or PNM, recognised by content)",
            path.display()
        )));
    }
    Ok(r)
}

/// Largest picture read, in pixels: 64 megapixels (256 MiB as RGBA; an 8K frame is 33 MP). A
/// few hundred bytes can declare a far larger picture, which would take gigabytes and minutes.
pub const MAX_PIXELS: u64 = 64 << 20;

/// Width and height of an image file from its header, without decoding the pixels.
pub fn dimensions(path: &Path) -> Result<(u32, u32), CliError> {
    let (w, h) =
        reader(path)?.into_dimensions().map_err(|e| CliError(format!("{}: cannot read image: {e}", path.display())))?;
    if w as u64 * h as u64 > MAX_PIXELS {
        return Err(CliError(format!(
            "{}: the image declares {w}x{h} pixels ({:.0} megapixels); the tools read up to {} megapixels, \
             resize it first",
            path.display(),
            w as f64 * h as f64 / 1e6,
            MAX_PIXELS >> 20
        )));
    }
    Ok((w, h))
}

/// Read any image the `image` crate knows, as RGBA.
pub fn load_rgba(path: &Path) -> Result<RgbaImage, CliError> {
    dimensions(path)?;
    let img = reader(path)?.decode().map_err(|e| CliError(format!("{}: cannot read image: {e}", path.display())))?;
    let rgba = img.to_rgba8();
    if rgba.width() == 0 || rgba.height() == 0 {
        return Err(CliError(format!("{}: image is empty", path.display())));
    }
    Ok(rgba)
}

/// The runtime's view of an RGBA picture.
pub fn to_runtime(img: &RgbaImage) -> Result<hpps_runtime::Image, CliError> {
    hpps_runtime::Image::new(img.width(), img.height(), img.as_raw().clone()).map_err(|e| CliError(e.to_string()))
}

/// Save a PNG atomically, refusing to overwrite an existing file unless `force`.
pub fn save_png(img: &RgbaImage, path: &Path, force: bool) -> Result<(), CliError> {
    hpps::output::write_png(img, path, force).map_err(|e| CliError(e.to_string()))
}

/// Sets one pixel, ignoring coordinates outside the image.
pub fn put(img: &mut RgbaImage, x: i64, y: i64, c: Rgba<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// Axis-aligned rectangle outline of thickness `t`.
pub fn rect(img: &mut RgbaImage, x0: f32, y0: f32, x1: f32, y1: f32, t: i64, c: Rgba<u8>) {
    let (x0, y0, x1, y1) = (x0.round() as i64, y0.round() as i64, x1.round() as i64, y1.round() as i64);
    for k in 0..t {
        for x in x0..=x1 {
            put(img, x, y0 + k, c);
            put(img, x, y1 - k, c);
        }
        for y in y0..=y1 {
            put(img, x0 + k, y, c);
            put(img, x1 - k, y, c);
        }
    }
}

/// Line of thickness ~`t` (Bresenham with a square brush).
pub fn line(img: &mut RgbaImage, x0: f32, y0: f32, x1: f32, y1: f32, t: i64, c: Rgba<u8>) {
    let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as i64).max(1);
    for i in 0..=n {
        let s = i as f32 / n as f32;
        let (x, y) = ((x0 + (x1 - x0) * s).round() as i64, (y0 + (y1 - y0) * s).round() as i64);
        for dy in -(t / 2)..=(t / 2) {
            for dx in -(t / 2)..=(t / 2) {
                put(img, x + dx, y + dy, c);
            }
        }
    }
}

/// Fills a disc of radius `r` pixels centred on (cx, cy).
pub fn disc(img: &mut RgbaImage, cx: f32, cy: f32, r: f32, c: Rgba<u8>) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if (dx * dx + dy * dy) as f32 <= r * r {
                put(img, cx.round() as i64 + dx, cy.round() as i64 + dy, c);
            }
        }
    }
}

/// Text in the built-in 5x7 font at `scale` pixels per font pixel, on a dark backing.
pub fn text(img: &mut RgbaImage, x: f32, y: f32, s: &str, scale: i64, c: Rgba<u8>) {
    let (x, y) = (x.round() as i64, y.round() as i64);
    let w = s.chars().count() as i64 * (GLYPH_W as i64 + 1) * scale;
    for yy in y - 1..y + GLYPH_H as i64 * scale + 1 {
        for xx in x - 1..x + w + 1 {
            put(img, xx, yy, Rgba([0, 0, 0, 255]));
        }
    }
    for (i, ch) in s.chars().enumerate() {
        let ox = x + i as i64 * (GLYPH_W as i64 + 1) * scale;
        for row in 0..GLYPH_H {
            for col in 0..GLYPH_W {
                if ink(ch, col, row) {
                    for sy in 0..scale {
                        for sx in 0..scale {
                            put(img, ox + col as i64 * scale + sx, y + row as i64 * scale + sy, c);
                        }
                    }
                }
            }
        }
    }
}

/// A distinct colour per index.
pub fn palette(i: usize) -> Rgba<u8> {
    const P: [[u8; 3]; 8] = [
        [255, 56, 56],
        [56, 120, 255],
        [255, 178, 29],
        [72, 249, 10],
        [207, 56, 255],
        [0, 212, 187],
        [255, 112, 31],
        [146, 204, 23],
    ];
    let p = P[i % P.len()];
    Rgba([p[0], p[1], p[2], 255])
}
