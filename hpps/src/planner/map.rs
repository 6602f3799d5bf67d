//! Occupancy grid in the ROS `map_server` format (PGM or PNG + YAML) and its
//! Euclidean clearance field, which gives O(1) static risk for any disc.
use super::dist;
use super::map_yaml::MapYaml;
use crate::error::{Error, Result};
use std::path::Path;

/// Cell states after thresholding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    Free,
    Occupied,
    Unknown,
}

/// A thresholded grid plus its clearance field. Row 0 is the bottom row
/// (world y grows with the row), unlike the image, whose row 0 is the top.
/// Unknown cells and everything outside the map count as obstacles.
#[derive(Clone, Debug)]
pub struct OccupancyMap {
    pub width: usize,
    pub height: usize,
    /// Metres per cell.
    pub resolution: f64,
    /// World position of the lower-left corner of cell (0, 0).
    pub origin: [f64; 2],
    cells: Vec<Cell>,
    /// Distance (m) from each cell centre to the nearest blocked cell's edge.
    clearance: Vec<f32>,
}

impl OccupancyMap {
    /// Builds a map from a predicate `blocked(x, y)` evaluated at cell centres.
    pub fn from_fn(
        width: usize,
        height: usize,
        resolution: f64,
        origin: [f64; 2],
        blocked: impl Fn(f64, f64) -> bool,
    ) -> Self {
        let mut cells = vec![Cell::Free; width * height];
        for j in 0..height {
            for i in 0..width {
                let x = origin[0] + (i as f64 + 0.5) * resolution;
                let y = origin[1] + (j as f64 + 0.5) * resolution;
                if blocked(x, y) {
                    cells[j * width + i] = Cell::Occupied;
                }
            }
        }
        Self::from_cells(width, height, resolution, origin, cells)
    }

    /// Builds a map from thresholded cells (row 0 = bottom).
    pub fn from_cells(width: usize, height: usize, resolution: f64, origin: [f64; 2], cells: Vec<Cell>) -> Self {
        assert_eq!(cells.len(), width * height, "cell count must be width × height");
        let mut m = OccupancyMap {
            width,
            height,
            resolution,
            origin,
            cells,
            clearance: Vec::new(),
        };
        m.clearance = clearance_field(&m);
        m
    }

    /// Loads a `map_server` YAML file and the PGM/PNG image it names.
    pub fn load(yaml_path: &Path) -> Result<Self> {
        let text = crate::error::read_text(yaml_path)?;
        let meta = MapYaml::parse(&text, yaml_path)?;
        let img_path = yaml_path.parent().unwrap_or(Path::new(".")).join(&meta.image);
        let (w, h, pix) = read_gray(&img_path)?;
        let mut cells = vec![Cell::Free; w * h];
        for r in 0..h {
            for c in 0..w {
                let g = pix[r * w + c] as f64 / 255.0;
                let p = if meta.negate { g } else { 1.0 - g };
                let cell = if p > meta.occupied_thresh {
                    Cell::Occupied
                } else if p < meta.free_thresh {
                    Cell::Free
                } else {
                    Cell::Unknown
                };
                cells[(h - 1 - r) * w + c] = cell; // image top row = highest y
            }
        }
        Ok(Self::from_cells(w, h, meta.resolution, [meta.origin[0], meta.origin[1]], cells))
    }

    /// World extents `[x_min, y_min, x_max, y_max]`.
    pub fn bounds(&self) -> [f64; 4] {
        [
            self.origin[0],
            self.origin[1],
            self.origin[0] + self.width as f64 * self.resolution,
            self.origin[1] + self.height as f64 * self.resolution,
        ]
    }

    /// Cell index of a world point, if inside the map.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let fi = (x - self.origin[0]) / self.resolution;
        let fj = (y - self.origin[1]) / self.resolution;
        if fi < 0.0 || fj < 0.0 || !fi.is_finite() || !fj.is_finite() {
            return None;
        }
        let (i, j) = (fi as usize, fj as usize);
        (i < self.width && j < self.height).then_some((i, j))
    }

    /// State of the cell containing (x, y); outside is `Occupied`.
    pub fn cell(&self, x: f64, y: f64) -> Cell {
        self.cell_of(x, y).map_or(Cell::Occupied, |(i, j)| self.cells[j * self.width + i])
    }

    /// Whether cell (i, j) is blocked (occupied or unknown).
    pub fn blocked_ij(&self, i: usize, j: usize) -> bool {
        self.cells[j * self.width + i] != Cell::Free
    }

    /// Clearance (m) from (x, y) to the nearest obstacle; 0 outside the map.
    pub fn clearance(&self, x: f64, y: f64) -> f64 {
        self.cell_of(x, y).map_or(0.0, |(i, j)| self.clearance[j * self.width + i] as f64)
    }

    /// Whether a disc of `radius` can move straight from `a` to `b` without
    /// touching an obstacle (checked every half cell).
    pub fn segment_clear(&self, a: [f64; 2], b: [f64; 2], radius: f64) -> bool {
        let len = dist(a, b);
        let n = (len / (0.5 * self.resolution)).ceil().max(1.0) as usize;
        (0..=n).all(|k| {
            let s = k as f64 / n as f64;
            self.clearance(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])) > radius
        })
    }

    /// Whether a disc of `radius` can travel (8-connected, through cells with
    /// enough clearance) from `a` to `b`; used to report an unreachable goal
    /// at once instead of searching forever.
    pub fn connected(&self, a: [f64; 2], b: [f64; 2], radius: f64) -> bool {
        let (Some(s), Some(g)) = (self.cell_of(a[0], a[1]), self.cell_of(b[0], b[1])) else {
            return false;
        };
        let ok = |i: usize, j: usize| self.clearance[j * self.width + i] as f64 > radius;
        if !ok(g.0, g.1) {
            return false;
        }
        let mut seen = vec![false; self.width * self.height];
        let mut stack = vec![s];
        seen[s.1 * self.width + s.0] = true;
        while let Some((i, j)) = stack.pop() {
            if (i, j) == g {
                return true;
            }
            for (di, dj) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1), (-1, -1), (1, 1), (-1, 1), (1, -1)] {
                let (ni, nj) = (i as i64 + di, j as i64 + dj);
                if ni < 0 || nj < 0 || ni >= self.width as i64 || nj >= self.height as i64 {
                    continue;
                }
                let (ni, nj) = (ni as usize, nj as usize);
                let k = nj * self.width + ni;
                // The start cell may itself be tight (the robot is already there).
                if !seen[k] && ok(ni, nj) {
                    seen[k] = true;
                    stack.push((ni, nj));
                }
            }
        }
        false
    }

    /// Raw cell view for drawing.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }
}

/// Exact Euclidean distance transform (Felzenszwalb & Huttenlocher) over a grid
/// padded by one blocked cell, so the map border acts as a wall.
fn clearance_field(m: &OccupancyMap) -> Vec<f32> {
    let (w, h) = (m.width + 2, m.height + 2);
    let inf = 1e20f64;
    let mut f = vec![inf; w * h];
    for j in 0..h {
        for i in 0..w {
            let border = i == 0 || j == 0 || i == w - 1 || j == h - 1;
            if border || m.blocked_ij(i - 1, j - 1) {
                f[j * w + i] = 0.0;
            }
        }
    }
    let mut buf = vec![0.0; w.max(h)];
    let mut out = vec![0.0; w.max(h)];
    for i in 0..w {
        for j in 0..h {
            buf[j] = f[j * w + i];
        }
        edt_1d(&buf[..h], &mut out[..h]);
        for j in 0..h {
            f[j * w + i] = out[j];
        }
    }
    for j in 0..h {
        buf[..w].copy_from_slice(&f[j * w..(j + 1) * w]);
        edt_1d(&buf[..w], &mut out[..w]);
        f[j * w..(j + 1) * w].copy_from_slice(&out[..w]);
    }
    let mut c = vec![0.0f32; m.width * m.height];
    let half_diag = 0.5 * std::f64::consts::SQRT_2 * m.resolution;
    for j in 0..m.height {
        for i in 0..m.width {
            let d = f[(j + 1) * w + (i + 1)].sqrt() * m.resolution;
            // Centre-to-centre distance minus half a cell diagonal: never more than the true clearance.
            c[j * m.width + i] = (d - half_diag).max(0.0) as f32;
        }
    }
    c
}

/// 1-D squared distance transform of a sampled function (lower envelope of parabolas).
fn edt_1d(f: &[f64], d: &mut [f64]) {
    let n = f.len();
    let mut v = vec![0usize; n];
    let mut z = vec![0.0f64; n + 1];
    let mut k = 0usize;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            if s <= z[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= z[k] {
                // k == 0 and the new parabola dominates everywhere.
                v[0] = q;
                z[0] = f64::NEG_INFINITY;
                z[1] = f64::INFINITY;
                break;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        *dq = (q as f64 - p as f64).powi(2) + f[p];
    }
}

/// Reads an 8-bit greyscale image: PGM (P2/P5, read here) or anything the
/// `image` crate decodes (PNG), converted to luma.
fn read_gray(path: &Path) -> Result<(usize, usize, Vec<u8>)> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        return parse_pgm(&bytes).map_err(|msg| Error::Parse { path: path.to_path_buf(), msg });
    }
    let img = image::load_from_memory(&bytes)
        .map_err(|e| Error::Parse {
            path: path.to_path_buf(),
            msg: format!("cannot decode map image: {e}"),
        })?
        .to_luma8();
    Ok((img.width() as usize, img.height() as usize, img.into_raw()))
}

fn parse_pgm(b: &[u8]) -> std::result::Result<(usize, usize, Vec<u8>), String> {
    let binary = b.starts_with(b"P5");
    let mut pos = 2;
    let mut header = [0usize; 3];
    for (k, slot) in header.iter_mut().enumerate() {
        loop {
            while pos < b.len() && b[pos].is_ascii_whitespace() {
                pos += 1;
            }
            if pos < b.len() && b[pos] == b'#' {
                while pos < b.len() && b[pos] != b'\n' {
                    pos += 1;
                }
                continue;
            }
            break;
        }
        let start = pos;
        while pos < b.len() && b[pos].is_ascii_digit() {
            pos += 1;
        }
        let name = ["width", "height", "maxval"][k];
        *slot = std::str::from_utf8(&b[start..pos])
            .ok()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| format!("PGM header: bad {name}"))?;
    }
    let [w, h, maxval] = header;
    if w == 0 || h == 0 || maxval == 0 || maxval > 65535 {
        return Err(format!("PGM header: unsupported size {w}×{h} or maxval {maxval}"));
    }
    let scale = |v: usize| ((v.min(maxval) * 255 + maxval / 2) / maxval) as u8;
    let n = w.checked_mul(h).filter(|&n| n <= 1 << 28).ok_or_else(|| format!("PGM header: {w}×{h} is too large"))?;
    if binary {
        pos += 1; // single whitespace after maxval
        let bpp = if maxval > 255 { 2 } else { 1 };
        let data = b.get(pos..pos + n * bpp).ok_or_else(|| format!("PGM data truncated: need {} bytes", n * bpp))?;
        Ok((
            w,
            h,
            (0..n)
                .map(|k| {
                    scale(if bpp == 1 {
                        data[k] as usize
                    } else {
                        (data[2 * k] as usize) << 8 | data[2 * k + 1] as usize
                    })
                })
                .collect(),
        ))
    } else {
        let text = std::str::from_utf8(&b[pos..]).map_err(|_| "PGM (P2) data is not text".to_string())?;
        let vals: Vec<u8> = text
            .split_ascii_whitespace()
            .take(n)
            .map(|t| t.parse::<usize>().map(scale).map_err(|_| format!("PGM value `{t}` is not a number")))
            .collect::<std::result::Result<_, _>>()?;
        if vals.len() < n {
            return Err(format!("PGM data truncated: {} of {n} values", vals.len()));
        }
        Ok((w, h, vals))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clearance_matches_geometry() {
        // 10 m × 6 m map, a wall at x ∈ [5, 5.2].
        let m = OccupancyMap::from_fn(200, 120, 0.05, [0.0, 0.0], |x, _| (5.0..5.2).contains(&x));
        let c = m.clearance(3.0, 3.0);
        assert!((c - 2.0).abs() < 0.06, "{c}");
        assert!(m.clearance(5.1, 3.0) == 0.0);
        // Border acts as a wall: 1 m from the bottom edge.
        assert!((m.clearance(2.0, 1.0) - 1.0).abs() < 0.06);
        assert!(m.segment_clear([1.0, 3.0], [4.0, 3.0], 0.3));
        assert!(!m.segment_clear([1.0, 3.0], [8.0, 3.0], 0.3));
        assert!(!m.connected([1.0, 3.0], [8.0, 3.0], 0.3));
        assert!(m.connected([1.0, 3.0], [1.0, 5.0], 0.3));
    }

    #[test]
    fn pgm_rows_flip_to_world_y() {
        // 2×2, top row black (occupied), bottom row white (free).
        let mut pgm = b"P5\n# c\n2 2\n255\n".to_vec();
        pgm.extend_from_slice(&[0, 0, 255, 255]);
        let (w, h, pix) = parse_pgm(&pgm).unwrap();
        assert_eq!((w, h), (2, 2));
        assert_eq!(pix, vec![0, 0, 255, 255]);
        assert!(parse_pgm(b"P5\n2 2\n255\n\x00").unwrap_err().contains("truncated"));
    }
}
