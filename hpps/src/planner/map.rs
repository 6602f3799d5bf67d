//! Occupancy grid in the ROS `map_server` format (PGM or PNG + YAML) and its
//! Euclidean clearance field, which gives O(1) static risk for any disc.
use super::dist;
use super::map_yaml::MapYaml;
use crate::error::{Error, Result};
use std::path::Path;

/// Cell states after thresholding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    /// Occupancy probability below the map's `free_thresh`.
    Free,
    /// Occupancy probability above the map's `occupied_thresh`.
    Occupied,
    /// Between the two thresholds; the planner treats it as an obstacle.
    Unknown,
}

/// A thresholded grid plus its clearance field. Row 0 is the bottom row
/// (world y grows with the row), unlike the image, whose row 0 is the top.
/// Unknown cells and everything outside the map count as obstacles.
#[derive(Clone, Debug)]
pub struct OccupancyMap {
    /// Columns, cells.
    pub width: usize,
    /// Rows, cells.
    pub height: usize,
    /// Metres per cell.
    pub resolution: f64,
    /// World position of the lower-left corner of cell (0, 0).
    pub origin: [f64; 2],
    cells: Vec<Cell>,
    /// Distance (m) from each cell centre to the nearest blocked cell's edge.
    clearance: Vec<f32>,
    /// Distance (m) from each cell centre to the nearest convex corner of an obstacle
    /// (a blocked cell with a free neighbour along x and one along y: a wall's end, a
    /// pillar's outline), where people hidden behind it can step into view.
    corners: Vec<f32>,
    /// Centres of the convex corner cells, bucketed in squares of [`CORNER_BUCKET`] cells
    /// (row-major over `corner_cols` columns), for the corners ahead of a moving robot.
    corner_buckets: Vec<Vec<[f64; 2]>>,
    corner_cols: usize,
}

/// Side (cells) of the squares that bucket the convex corners.
const CORNER_BUCKET: usize = 20;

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
            corners: Vec::new(),
            corner_buckets: Vec::new(),
            corner_cols: width.div_ceil(CORNER_BUCKET),
        };
        m.clearance = distance_field(&m, true, |i, j| m.blocked_ij(i, j));
        m.corners = distance_field(&m, false, |i, j| m.convex_corner(i, j));
        let rows = height.div_ceil(CORNER_BUCKET);
        let mut buckets = vec![Vec::new(); m.corner_cols * rows];
        for j in 0..height {
            for i in 0..width {
                if m.convex_corner(i, j) {
                    let c = [origin[0] + (i as f64 + 0.5) * resolution, origin[1] + (j as f64 + 0.5) * resolution];
                    buckets[(j / CORNER_BUCKET) * m.corner_cols + i / CORNER_BUCKET].push(c);
                }
            }
        }
        m.corner_buckets = buckets;
        m
    }

    /// Whether blocked cell (i, j) has a free 4-neighbour along x and one along y.
    fn convex_corner(&self, i: usize, j: usize) -> bool {
        if !self.blocked_ij(i, j) {
            return false;
        }
        let free = |di: i64, dj: i64| {
            let (a, b) = (i as i64 + di, j as i64 + dj);
            a >= 0
                && b >= 0
                && (a as usize) < self.width
                && (b as usize) < self.height
                && !self.blocked_ij(a as usize, b as usize)
        };
        (free(-1, 0) || free(1, 0)) && (free(0, -1) || free(0, 1))
    }

    /// Distance (m) from (x, y) to the nearest convex obstacle corner, never more than
    /// the true distance (as [`OccupancyMap::clearance`]); infinite on a map without one,
    /// 0 outside the map.
    pub fn corner_distance(&self, x: f64, y: f64) -> f64 {
        self.cell_of(x, y).map_or(0.0, |(i, j)| {
            let cx = self.origin[0] + (i as f64 + 0.5) * self.resolution;
            let cy = self.origin[1] + (j as f64 + 0.5) * self.resolution;
            (self.corners[j * self.width + i] as f64 - (x - cx).hypot(y - cy)).max(0.0)
        })
    }

    /// Distance (m) from (x, y) to the nearest convex obstacle corner within `reach` that
    /// lies ahead along the unit vector `dir` (its cell centre in front of the point), never
    /// more than the true distance; infinite if there is none. A corner beside or behind a
    /// moving robot hides no one it could still stop for.
    pub fn corner_distance_ahead(&self, x: f64, y: f64, dir: [f64; 2], reach: f64) -> f64 {
        if self.corner_buckets.is_empty() || self.corner_distance(x, y) > reach {
            return f64::INFINITY;
        }
        let half_diag = 0.5 * std::f64::consts::SQRT_2 * self.resolution;
        let span = (reach + half_diag) / (CORNER_BUCKET as f64 * self.resolution);
        let (bx, by) = (
            (x - self.origin[0]) / (CORNER_BUCKET as f64 * self.resolution),
            (y - self.origin[1]) / (CORNER_BUCKET as f64 * self.resolution),
        );
        let rows = self.corner_buckets.len() / self.corner_cols.max(1);
        let range = |c: f64, n: usize| {
            ((c - span).floor().max(0.0) as usize, ((c + span).floor().max(0.0) as usize).min(n.saturating_sub(1)))
        };
        let ((i0, i1), (j0, j1)) = (range(bx, self.corner_cols), range(by, rows));
        let mut best = f64::INFINITY;
        for j in j0..=j1 {
            for i in i0..=i1 {
                for c in &self.corner_buckets[j * self.corner_cols + i] {
                    let (dx, dy) = (c[0] - x, c[1] - y);
                    if dx * dir[0] + dy * dir[1] > 0.0 {
                        best = best.min((dx.hypot(dy) - half_diag).max(0.0));
                    }
                }
            }
        }
        best
    }

    /// Loads a `map_server` YAML file and the PGM/PNG image it names, each pixel thresholded
    /// by the file's `mode` ([`MapYaml::classify`]).
    pub fn load(yaml_path: &Path) -> Result<Self> {
        let text = crate::error::read_text(yaml_path)?;
        let meta = MapYaml::parse(&text, yaml_path)?;
        let img_path = yaml_path.parent().unwrap_or(Path::new(".")).join(&meta.image);
        let (w, h, pix) = read_map_image(&img_path)?;
        let mut cells = vec![Cell::Free; w * h];
        for r in 0..h {
            for c in 0..w {
                let [luma, alpha] = pix[r * w + c];
                cells[(h - 1 - r) * w + c] = meta.classify(luma, alpha); // image top row = highest y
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

    /// Clearance (m) from (x, y) to the nearest obstacle, never more than the true
    /// distance; 0 outside the map. The field holds a lower bound at each cell centre;
    /// a point elsewhere in the cell is up to half a cell diagonal closer to an obstacle,
    /// so its distance from the centre is subtracted (the distance to a set changes by at
    /// most the distance moved). Reading the centre's value for the whole cell once
    /// overstated the clearance by up to 0.035 m at 5 cm cells, and a robot turning on the
    /// spot 0.302 m from a pillar, where the lookup said 0.315 m, touched it with a corner
    /// of its 0.306 m disc (loitering, seed 60002).
    pub fn clearance(&self, x: f64, y: f64) -> f64 {
        self.cell_of(x, y).map_or(0.0, |(i, j)| {
            let cx = self.origin[0] + (i as f64 + 0.5) * self.resolution;
            let cy = self.origin[1] + (j as f64 + 0.5) * self.resolution;
            (self.clearance[j * self.width + i] as f64 - (x - cx).hypot(y - cy)).max(0.0)
        })
    }

    /// A continuous estimate of the clearance (m) at (x, y): the field's cell-centre values
    /// interpolated bilinearly; 0 outside the map. Not a bound: for comparing nearby places
    /// (does a step move away from the nearest obstacle?), where [`OccupancyMap::clearance`]
    /// is the wrong tool, as it falls off in every direction from a cell's centre: a robot
    /// stopped just inside a pillar's margin found every step out "closer" and turned on
    /// the spot until the time limit (loitering, seed 80012).
    pub fn smooth_clearance(&self, x: f64, y: f64) -> f64 {
        if self.cell_of(x, y).is_none() || self.clearance.is_empty() {
            return 0.0;
        }
        // Position in cell-centre coordinates, clamped to the grid's centres.
        let fx = ((x - self.origin[0]) / self.resolution - 0.5).clamp(0.0, (self.width - 1) as f64);
        let fy = ((y - self.origin[1]) / self.resolution - 0.5).clamp(0.0, (self.height - 1) as f64);
        let (i0, j0) = (fx.floor() as usize, fy.floor() as usize);
        let (i1, j1) = ((i0 + 1).min(self.width - 1), (j0 + 1).min(self.height - 1));
        let (sx, sy) = (fx - i0 as f64, fy - j0 as f64);
        let c = |i: usize, j: usize| self.clearance[j * self.width + i] as f64;
        let (c00, c10, c01, c11) = (c(i0, j0), c(i1, j0), c(i0, j1), c(i1, j1));
        if !(c00.is_finite() && c10.is_finite() && c01.is_finite() && c11.is_finite()) {
            return c00.min(c10).min(c01).min(c11);
        }
        let lo = c00 + sx * (c10 - c00);
        let hi = c01 + sx * (c11 - c01);
        lo + sy * (hi - lo)
    }

    /// The field's value at the centre of the cell holding (x, y) (a lower bound of the
    /// clearance there, not at (x, y)); 0 outside the map.
    pub fn cell_clearance(&self, x: f64, y: f64) -> f64 {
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
            for (ni, nj, _, _) in neighbours8(i, j, self.width, self.height) {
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

/// The eight neighbours of cell (i, j) inside a `cols × rows` grid, with the step (di, dj)
/// to each: the grid searches (reachability here, the recovery's navigation field) share it.
pub(crate) fn neighbours8(
    i: usize,
    j: usize,
    cols: usize,
    rows: usize,
) -> impl Iterator<Item = (usize, usize, isize, isize)> {
    [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)].into_iter().filter_map(move |(di, dj)| {
        let (ni, nj) = (i as isize + di, j as isize + dj);
        (ni >= 0 && nj >= 0 && ni < cols as isize && nj < rows as isize).then_some((ni as usize, nj as usize, di, dj))
    })
}

/// Exact Euclidean distance transform (Felzenszwalb & Huttenlocher) to the cells where
/// `site` holds, over a grid padded by one cell that is a site too when `border` (so the
/// map border acts as a wall). No site at all: infinite.
fn distance_field(m: &OccupancyMap, border: bool, site: impl Fn(usize, usize) -> bool) -> Vec<f32> {
    let (w, h) = (m.width + 2, m.height + 2);
    let inf = 1e20f64;
    let mut f = vec![inf; w * h];
    for j in 0..h {
        for i in 0..w {
            let edge = i == 0 || j == 0 || i == w - 1 || j == h - 1;
            if (edge && border) || (!edge && site(i - 1, j - 1)) {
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
            let f2 = f[(j + 1) * w + (i + 1)];
            if f2 >= inf {
                c[j * m.width + i] = f32::INFINITY;
                continue;
            }
            let d = f2.sqrt() * m.resolution;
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

/// Largest map image read, in pixels: 64 megapixels, the limit the command-line tools put on
/// every picture (`hpps_cli::annotate::MAX_PIXELS`). A few bytes of PGM header can declare a
/// far larger image, which would take gigabytes before the data turned out to be missing.
pub const MAX_MAP_PIXELS: u64 = 64 << 20;

/// Reads a map image as luminance and alpha (255 where the image has none), row 0 at the
/// top: PGM/PPM/PAM (binary or ASCII, any maxval, 8 or 16 bits, scaled to 0..=255) or
/// anything else the `image` crate decodes (PNG), recognised by content.
fn read_map_image(path: &Path) -> Result<(usize, usize, Vec<[u8; 2]>)> {
    use image::{DynamicImage, ImageDecoder};
    let bytes = std::fs::read(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    let bad = |e: &dyn std::fmt::Display| Error::Parse {
        path: path.to_path_buf(),
        msg: format!("cannot decode map image: {e}"),
    };
    let check_size = |(w, h): (u32, u32)| {
        if w as u64 * h as u64 > MAX_MAP_PIXELS {
            return Err(Error::Parse {
                path: path.to_path_buf(),
                msg: format!(
                    "the map image declares {w}x{h} pixels; maps are read up to {} megapixels",
                    MAX_MAP_PIXELS >> 20
                ),
            });
        }
        Ok(())
    };
    let pnm = bytes.len() >= 2 && bytes[0] == b'P' && (b'1'..=b'7').contains(&bytes[1]);
    let img = if pnm {
        let dec = image::codecs::pnm::PnmDecoder::new(std::io::Cursor::new(&bytes)).map_err(|e| bad(&e))?;
        check_size(dec.dimensions())?;
        let maxval = dec.header().maximal_sample();
        let mut img = DynamicImage::from_decoder(dec).map_err(|e| bad(&e))?;
        scale_to_maxval(&mut img, maxval);
        img
    } else {
        let reader = || image::ImageReader::new(std::io::Cursor::new(&bytes)).with_guessed_format();
        let dims = reader().map_err(|e| bad(&e))?.into_dimensions().map_err(|e| bad(&e))?;
        check_size(dims)?;
        reader().map_err(|e| bad(&e))?.decode().map_err(|e| bad(&e))?
    };
    let la = img.to_luma_alpha8();
    let (w, h) = (la.width() as usize, la.height() as usize);
    if w == 0 || h == 0 {
        return Err(bad(&"the image is empty"));
    }
    Ok((w, h, la.pixels().map(|p| p.0).collect()))
}

/// Stretches PNM samples of maxval `m` to the full 8- or 16-bit range (the decoder keeps the
/// raw values): ⌊(min(s, m) · full + m/2) / m⌋, so maxval 15 white is 255 like maxval 255 white.
fn scale_to_maxval(img: &mut image::DynamicImage, m: u32) {
    use image::DynamicImage as D;
    let m = m.max(1) as u64;
    let scale = |s: u64, full: u64| (s.min(m) * full + m / 2) / m;
    match img {
        D::ImageLuma8(b) if m != 255 => b.iter_mut().for_each(|s| *s = scale(*s as u64, 255) as u8),
        D::ImageLumaA8(b) if m != 255 => b.iter_mut().for_each(|s| *s = scale(*s as u64, 255) as u8),
        D::ImageRgb8(b) if m != 255 => b.iter_mut().for_each(|s| *s = scale(*s as u64, 255) as u8),
        D::ImageRgba8(b) if m != 255 => b.iter_mut().for_each(|s| *s = scale(*s as u64, 255) as u8),
        D::ImageLuma16(b) if m != 65535 => b.iter_mut().for_each(|s| *s = scale(*s as u64, 65535) as u16),
        D::ImageLumaA16(b) if m != 65535 => b.iter_mut().for_each(|s| *s = scale(*s as u64, 65535) as u16),
        D::ImageRgb16(b) if m != 65535 => b.iter_mut().for_each(|s| *s = scale(*s as u64, 65535) as u16),
        D::ImageRgba16(b) if m != 65535 => b.iter_mut().for_each(|s| *s = scale(*s as u64, 65535) as u16),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clearance_matches_geometry() {
        // 10 m × 6 m map, a wall at x ∈ [5, 5.2].
        let m = OccupancyMap::from_fn(200, 120, 0.05, [0.0, 0.0], |x, _| (5.0..5.2).contains(&x));
        // A lower bound within a cell diagonal (3.0 is a cell corner, the worst place).
        let diag = 0.05 * std::f64::consts::SQRT_2;
        let c = m.clearance(3.0, 3.0);
        assert!(c <= 2.0 && c > 2.0 - diag - 1e-6, "{c}");
        assert!(m.clearance(5.1, 3.0) == 0.0);
        // Border acts as a wall: 1 m from the bottom edge.
        let c = m.clearance(2.0, 1.0);
        assert!(c <= 1.0 && c > 1.0 - diag - 1e-6, "{c}");
        assert!(m.segment_clear([1.0, 3.0], [4.0, 3.0], 0.3));
        assert!(!m.segment_clear([1.0, 3.0], [8.0, 3.0], 0.3));
        assert!(!m.connected([1.0, 3.0], [8.0, 3.0], 0.3));
        assert!(m.connected([1.0, 3.0], [1.0, 5.0], 0.3));
    }

    /// Writes `map.yaml` (the given text) and its image in a fresh folder and loads it.
    fn load_with(tag: &str, yaml: &str, image_name: &str, image: &[u8]) -> (Result<OccupancyMap>, PathBuf) {
        let dir = std::env::temp_dir().join(format!("hpps-map-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(image_name), image).unwrap();
        std::fs::write(dir.join("map.yaml"), yaml).unwrap();
        let r = OccupancyMap::load(&dir.join("map.yaml"));
        std::fs::remove_dir_all(&dir).ok();
        (r, dir.join(image_name))
    }

    fn yaml(image: &str, extra: &str) -> String {
        format!("image: {image}\nresolution: 1.0\norigin: [0.0, 0.0, 0.0]\n{extra}")
    }

    use std::path::PathBuf;
    use Cell::{Free, Occupied as Occ, Unknown as Unk};

    #[test]
    fn pgm_rows_flip_to_world_y() {
        // 2×2, top row black (occupied), bottom row white (free): 8-bit binary, 16-bit binary,
        // and ASCII with a small maxval, all through the `image` crate's PNM decoder.
        let mut p5 = b"P5\n# c\n2 2\n255\n".to_vec();
        p5.extend_from_slice(&[0, 0, 255, 255]);
        let mut p5_16 = b"P5\n2 2\n65535\n".to_vec();
        p5_16.extend_from_slice(&[0, 0, 0, 0, 255, 255, 255, 255]);
        let mut p5_1000 = b"P5\n2 2\n1000\n".to_vec();
        p5_1000.extend_from_slice(&[0, 3, 0, 0, 3, 232, 3, 232]); // 3, 0, 1000, 1000
        let p2 = b"P2\n2 2\n15\n0 0\n15 15\n".to_vec();
        for (k, img) in [p5, p5_16, p5_1000, p2].iter().enumerate() {
            let (m, _) = load_with(&format!("flip{k}"), &yaml("m.pgm", ""), "m.pgm", img);
            let m = m.unwrap();
            assert_eq!((m.width, m.height), (2, 2));
            assert_eq!(m.cells(), &[Free, Free, Occ, Occ], "image {k}");
            assert_eq!(m.cell(0.5, 1.5), Occ);
            assert_eq!(m.cell(0.5, 0.5), Free);
        }
    }

    #[test]
    fn bad_pgm_names_the_file_and_huge_headers_are_refused() {
        let (r, img) = load_with("trunc", &yaml("m.pgm", ""), "m.pgm", b"P5\n2 2\n255\n\x00");
        let e = r.unwrap_err().to_string();
        assert!(e.contains(&img.display().to_string()) && e.contains("cannot decode map image"), "{e}");
        let (r, _) = load_with("ascii", &yaml("m.pgm", ""), "m.pgm", b"P2\n2 2\n255\n0 0 x 0\n");
        assert!(r.unwrap_err().to_string().contains("cannot decode map image"));
        let (r, img) = load_with("huge", &yaml("m.pgm", ""), "m.pgm", b"P5\n100000 100000\n255\n\x00");
        let e = r.unwrap_err().to_string();
        assert!(e.contains(&img.display().to_string()) && e.contains("64 megapixels"), "{e}");
        let (r, _) = load_with("missing", &yaml("other.pgm", ""), "m.pgm", b"");
        assert!(r.unwrap_err().to_string().contains("other.pgm"));
    }

    #[test]
    fn modes_follow_map_server() {
        // One row: black, white, black but transparent, mid grey, white but transparent.
        let px: [[u8; 2]; 5] = [[0, 255], [254, 255], [0, 0], [128, 255], [254, 0]];
        let img = image::GrayAlphaImage::from_fn(5, 1, |x, _| image::LumaA(px[x as usize]));
        let mut png = std::io::Cursor::new(vec![]);
        img.write_to(&mut png, image::ImageFormat::Png).unwrap();
        let png = png.into_inner();
        let cells =
            |tag: &str, extra: &str| load_with(tag, &yaml("m.png", extra), "m.png", &png).0.unwrap().cells().to_vec();
        assert_eq!(cells("tri", ""), [Occ, Free, Occ, Unk, Free]);
        assert_eq!(cells("tri2", "mode: trinary\n"), [Occ, Free, Occ, Unk, Free]);
        assert_eq!(cells("scale", "mode: scale\n"), [Occ, Free, Unk, Unk, Unk]);
        assert_eq!(cells("neg", "negate: 1\n"), [Free, Occ, Free, Unk, Occ]);
        // Raw: the value is the occupancy in percent, over 100 unknown.
        let mut pgm = b"P5\n8 1\n255\n".to_vec();
        pgm.extend_from_slice(&[0, 10, 50, 70, 100, 101, 255, 19]);
        let (m, _) = load_with("raw", &yaml("m.pgm", "mode: raw\n"), "m.pgm", &pgm);
        assert_eq!(m.unwrap().cells(), &[Free, Free, Unk, Occ, Occ, Unk, Unk, Free]);
        let meta = MapYaml::parse(&yaml("m.pgm", "mode: raw\nnegate: 1\n"), Path::new("m.yaml")).unwrap();
        assert_eq!(meta.classify(255, 255), Free); // negated: 255 - 255 = 0 %
        assert_eq!(meta.classify(0, 255), Unk); // 255: unknown
    }
}
