//! Procedural background textures, defined on a plane in metres and returning a reflectance
//! in `[0, 1]` (0 black ink, 1 white paper).
//!
//! Every texture is a pure function of the plane point and its own seed, so a scene renders
//! identically whatever the camera or thread count. The clutter texture (random dark
//! rectangles, frames and lines) exists to test false positives: it has many quadrilateral,
//! marker-like dark shapes but no marker code, so a detector must report nothing on it.

use super::error::{non_negative, positive, reflectance, SimError};
use super::rng::SimRng;

/// Largest number of clutter shapes (bounds memory and build time).
pub const MAX_CLUTTER_SHAPES: u32 = 1_000_000;

/// Largest number of cells of the clutter's acceleration grid.
const MAX_CLUTTER_GRID_CELLS: u64 = 1 << 22;

/// Largest number of value-noise octaves (beyond 12 the finest detail is below any pixel).
pub const MAX_OCTAVES: u32 = 12;

/// Contrast of the smooth noise under the clutter shapes (reflectance units).
const CLUTTER_BASE_NOISE: f64 = 0.08;

/// A background texture on a plane (coordinates in metres, reflectance in `[0, 1]`).
#[derive(Debug, Clone, PartialEq)]
pub enum Texture {
    /// One reflectance everywhere.
    Uniform {
        /// Reflectance in `[0, 1]`.
        reflectance: f64,
    },
    /// Smooth value noise (fractal sum of `octaves` octaves, each half the size of the last).
    ValueNoise {
        /// Size of the coarsest features, metres (positive).
        feature_m: f64,
        /// Number of octaves, `1..=MAX_OCTAVES`.
        octaves: u32,
        /// Mean reflectance.
        mean: f64,
        /// Peak deviation from the mean (reflectance units); the result is clamped to `[0, 1]`.
        amplitude: f64,
        /// Noise seed.
        seed: u64,
    },
    /// A checkerboard aligned with the plane axes, a dark cell at the origin's upper right.
    Checker {
        /// Side of one square, metres (positive).
        cell_m: f64,
        /// Reflectance of the dark squares.
        dark: f64,
        /// Reflectance of the light squares.
        light: f64,
    },
    /// Wood-like rings: concentric bands around the plane origin, warped by smooth noise.
    Wood {
        /// Distance between rings, metres (positive).
        ring_m: f64,
        /// Warp of the rings, in ring spacings (0 gives perfect circles).
        warp: f64,
        /// Reflectance of the dark grain.
        dark: f64,
        /// Reflectance of the light wood.
        light: f64,
        /// Noise seed.
        seed: u64,
    },
    /// Clutter: `count` random dark filled rectangles, rectangular frames and lines, centres
    /// uniform in the square `[-extent_m, extent_m]²`, painted in order over a mildly noisy
    /// base.
    Clutter {
        /// Half-side of the square holding the shape centres, metres (positive).
        extent_m: f64,
        /// Number of shapes, at most [`MAX_CLUTTER_SHAPES`].
        count: u32,
        /// Largest shape side (rectangles) or length (lines), metres (positive).
        max_size_m: f64,
        /// Reflectance of the base.
        base: f64,
        /// Shape seed.
        seed: u64,
    },
    /// A finite calibration chessboard of `cols × rows` inner corners: (cols + 1) × (rows + 1)
    /// squares of side `square_m`, the first inner corner at the plane origin and inner corner
    /// (r, c) at (c·s, r·s) (OpenCV's object points), the corner square at (−s, −s) dark. The
    /// squares sit on white paper (reflectance 1) extending `margin_m` beyond them; the rest of
    /// the plane is `light`.
    Chessboard {
        /// Inner corners per row (at least 1).
        cols: u32,
        /// Rows of inner corners (at least 1).
        rows: u32,
        /// Side of one square, metres (positive).
        square_m: f64,
        /// White paper around the squares, metres (≥ 0).
        margin_m: f64,
        /// Reflectance of the dark squares.
        dark: f64,
        /// Reflectance of the light squares and of the plane beyond the paper.
        light: f64,
    },
}

impl Texture {
    /// A plain texture of one reflectance.
    pub fn uniform(reflectance: f64) -> Self {
        Texture::Uniform { reflectance }
    }

    /// Rejects out-of-range parameters.
    ///
    /// # Errors
    /// [`SimError::BadParameter`] naming the field, or [`SimError::TextureTooLarge`].
    pub fn validate(&self) -> Result<(), SimError> {
        match *self {
            Texture::Uniform { reflectance: r } => reflectance("uniform reflectance", r),
            Texture::ValueNoise {
                feature_m,
                octaves,
                mean,
                amplitude,
                ..
            } => {
                positive("noise feature_m", feature_m)?;
                if !(1..=MAX_OCTAVES).contains(&octaves) {
                    return Err(SimError::BadParameter {
                        name: "noise octaves",
                        value: f64::from(octaves),
                        requirement: "between 1 and 12",
                    });
                }
                reflectance("noise mean", mean)?;
                non_negative("noise amplitude", amplitude)
            }
            Texture::Checker {
                cell_m,
                dark,
                light,
            } => {
                positive("checker cell_m", cell_m)?;
                reflectance("checker dark", dark)?;
                reflectance("checker light", light)
            }
            Texture::Wood {
                ring_m,
                warp,
                dark,
                light,
                ..
            } => {
                positive("wood ring_m", ring_m)?;
                non_negative("wood warp", warp)?;
                reflectance("wood dark", dark)?;
                reflectance("wood light", light)
            }
            Texture::Clutter {
                extent_m,
                count,
                max_size_m,
                base,
                ..
            } => {
                positive("clutter extent_m", extent_m)?;
                positive("clutter max_size_m", max_size_m)?;
                reflectance("clutter base", base)?;
                if count > MAX_CLUTTER_SHAPES {
                    return Err(SimError::TextureTooLarge {
                        name: "clutter count",
                        value: u64::from(count),
                        max: u64::from(MAX_CLUTTER_SHAPES),
                    });
                }
                Ok(())
            }
            Texture::Chessboard {
                cols,
                rows,
                square_m,
                margin_m,
                dark,
                light,
            } => {
                if cols == 0 || rows == 0 {
                    return Err(SimError::BadParameter {
                        name: "chessboard cols/rows",
                        value: f64::from(cols.min(rows)),
                        requirement: "at least 1",
                    });
                }
                positive("chessboard square_m", square_m)?;
                non_negative("chessboard margin_m", margin_m)?;
                reflectance("chessboard dark", dark)?;
                reflectance("chessboard light", light)
            }
        }
    }

    /// Prepares the texture for sampling (noise tables, the clutter's shapes and grid).
    pub(crate) fn compile(&self) -> Result<CompiledTexture, SimError> {
        self.validate()?;
        Ok(match *self {
            Texture::Uniform { reflectance } => CompiledTexture::Uniform(reflectance),
            Texture::ValueNoise {
                feature_m,
                octaves,
                mean,
                amplitude,
                seed,
            } => CompiledTexture::Noise {
                lattice: Lattice::new(seed),
                inv_feature: 1.0 / feature_m,
                octaves,
                mean,
                amplitude,
            },
            Texture::Checker {
                cell_m,
                dark,
                light,
            } => CompiledTexture::Checker {
                inv_cell: 1.0 / cell_m,
                dark,
                light,
            },
            Texture::Wood {
                ring_m,
                warp,
                dark,
                light,
                seed,
            } => CompiledTexture::Wood {
                lattice: Lattice::new(seed),
                inv_ring: 1.0 / ring_m,
                warp,
                dark,
                light,
            },
            Texture::Clutter {
                extent_m,
                count,
                max_size_m,
                base,
                seed,
            } => CompiledTexture::Clutter(Clutter::new(extent_m, count, max_size_m, base, seed)?),
            Texture::Chessboard {
                cols,
                rows,
                square_m,
                margin_m,
                dark,
                light,
            } => CompiledTexture::Chessboard {
                inv_cell: 1.0 / square_m,
                cols: i64::from(cols),
                rows: i64::from(rows),
                paper: [
                    -square_m - margin_m,
                    f64::from(cols) * square_m + margin_m,
                    -square_m - margin_m,
                    f64::from(rows) * square_m + margin_m,
                ],
                dark,
                light,
            },
        })
    }
}

/// Lattice period of the value noise, cells per octave (a power of two).
const LATTICE: usize = 256;

/// Value-noise lattice: a seeded permutation (doubled to skip one wrap) and one random value
/// per entry. Table lookups instead of hashing keep a noise sample at a few nanoseconds.
#[derive(Debug, Clone)]
pub(crate) struct Lattice {
    perm: Vec<u8>,
    values: Vec<f64>,
}

impl Lattice {
    pub(crate) fn new(seed: u64) -> Self {
        let mut rng = SimRng::new(seed);
        let mut perm: Vec<u8> = (0..LATTICE).map(|i| i as u8).collect();
        for i in (1..LATTICE).rev() {
            let j = (rng.next_u64() % (i as u64 + 1)) as usize;
            perm.swap(i, j);
        }
        let doubled: Vec<u8> = perm.iter().chain(perm.iter()).copied().collect();
        let values = (0..LATTICE).map(|_| rng.uniform()).collect();
        Self {
            perm: doubled,
            values,
        }
    }

    #[inline]
    fn at(&self, ix: i64, iy: i64) -> f64 {
        let a = self.perm[(ix & (LATTICE as i64 - 1)) as usize] as usize;
        self.values[self.perm[a + (iy & (LATTICE as i64 - 1)) as usize] as usize]
    }

    /// Value noise in `[0, 1]` at (x, y) in lattice units.
    #[inline]
    fn noise(&self, x: f64, y: f64) -> f64 {
        let (fx, fy) = (floor_fast(x), floor_fast(y));
        let (ix, iy) = (fx as i64, fy as i64);
        let (tx, ty) = (fade(x - fx), fade(y - fy));
        let (v00, v10) = (self.at(ix, iy), self.at(ix + 1, iy));
        let (v01, v11) = (self.at(ix, iy + 1), self.at(ix + 1, iy + 1));
        let top = v00 + (v10 - v00) * tx;
        let bottom = v01 + (v11 - v01) * tx;
        top + (bottom - top) * ty
    }

    /// Fractal value noise in `[0, 1]`: octaves of halving size and amplitude, each shifted
    /// by an irrational offset so their lattices do not line up.
    #[inline]
    fn fbm(&self, x: f64, y: f64, octaves: u32) -> f64 {
        let (mut sum, mut norm, mut amp, mut freq) = (0.0, 0.0, 1.0, 1.0);
        for octave in 0..octaves {
            let shift = f64::from(octave) * 17.618_034;
            sum += amp * self.noise(x * freq + shift, y * freq - shift);
            norm += amp;
            amp *= 0.5;
            freq *= 2.0;
        }
        sum / norm
    }
}

/// `x.floor()` without the libm call that baseline x86-64 (no SSE4.1 `roundsd`) makes for
/// `f64::floor`: the renderer floors several times per sub-sample. Exact for |x| < 2⁶³;
/// saturates beyond, and NaN gives 0 (callers only pass finite values).
#[inline]
pub(crate) fn floor_fast(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// Quintic fade of value noise (C² continuous, so no visible grid creases).
#[inline]
fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// A texture ready to sample.
#[derive(Debug, Clone)]
pub(crate) enum CompiledTexture {
    Uniform(f64),
    Noise {
        lattice: Lattice,
        inv_feature: f64,
        octaves: u32,
        mean: f64,
        amplitude: f64,
    },
    Checker {
        inv_cell: f64,
        dark: f64,
        light: f64,
    },
    Wood {
        lattice: Lattice,
        inv_ring: f64,
        warp: f64,
        dark: f64,
        light: f64,
    },
    Clutter(Clutter),
    Chessboard {
        inv_cell: f64,
        cols: i64,
        rows: i64,
        /// The paper: x from, x to, y from, y to (metres).
        paper: [f64; 4],
        dark: f64,
        light: f64,
    },
}

impl CompiledTexture {
    /// Size of the finest detail, metres: infinite for a uniform texture, 0 for textures
    /// with sharp edges (which must be supersampled).
    pub(crate) fn finest_feature_m(&self) -> f64 {
        match self {
            CompiledTexture::Uniform(_) => f64::INFINITY,
            CompiledTexture::Noise {
                inv_feature,
                octaves,
                ..
            } => 1.0 / (inv_feature * f64::from(1u32 << (octaves - 1))),
            // The fine grain runs at an eighth of the ring spacing.
            CompiledTexture::Wood { inv_ring, .. } => 0.125 / inv_ring,
            CompiledTexture::Checker { .. }
            | CompiledTexture::Clutter(_)
            | CompiledTexture::Chessboard { .. } => 0.0,
        }
    }

    /// Reflectance in `[0, 1]` at plane point (x, y), metres.
    #[inline]
    pub(crate) fn sample(&self, x: f64, y: f64) -> f64 {
        match self {
            CompiledTexture::Uniform(r) => *r,
            CompiledTexture::Clutter(c) => c.sample(x, y),
            CompiledTexture::Noise {
                lattice,
                inv_feature,
                octaves,
                mean,
                amplitude,
            } => {
                let n = lattice.fbm(x * inv_feature, y * inv_feature, *octaves);
                (mean + amplitude * (2.0 * n - 1.0)).clamp(0.0, 1.0)
            }
            CompiledTexture::Checker {
                inv_cell,
                dark,
                light,
            } => {
                let i = floor_fast(x * inv_cell) as i64 + floor_fast(y * inv_cell) as i64;
                if i.rem_euclid(2) == 0 {
                    *dark
                } else {
                    *light
                }
            }
            CompiledTexture::Chessboard {
                inv_cell,
                cols,
                rows,
                paper,
                dark,
                light,
            } => {
                if x < paper[0] || x > paper[1] || y < paper[2] || y > paper[3] {
                    return *light;
                }
                let (i, j) = (
                    floor_fast(x * inv_cell) as i64,
                    floor_fast(y * inv_cell) as i64,
                );
                if i < -1 || j < -1 || i >= *cols || j >= *rows {
                    1.0
                } else if (i + j).rem_euclid(2) == 0 {
                    *dark
                } else {
                    *light
                }
            }
            CompiledTexture::Wood {
                lattice,
                inv_ring,
                warp,
                dark,
                light,
            } => {
                let (u, v) = (x * inv_ring, y * inv_ring);
                // Rings stretched along x like a plank's grain, warped by coarse noise.
                let r = (0.15 * u * u + v * v).sqrt()
                    + warp * (2.0 * lattice.fbm(u * 0.25, v * 0.25, 3) - 1.0);
                let band = 0.5 + 0.5 * (std::f64::consts::TAU * r).cos();
                // Sharpened bands: thin dark latewood, wide light earlywood.
                let grain = band * band * band;
                let fine = 0.1 * (lattice.noise(u * 8.0 + 101.5, v * 0.5 - 57.25) - 0.5);
                (light + (dark - light) * grain + fine).clamp(0.0, 1.0)
            }
        }
    }
}

/// What a clutter shape is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ShapeKind {
    /// A filled rectangle.
    Filled,
    /// A rectangular frame: the part of the rectangle outside the inner rectangle of
    /// half-sides `(hx - w, hy - w)`.
    Frame { width: f64 },
}

/// One clutter shape: a rectangle of half-sides (hx, hy) at a centre, turned by an angle.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Shape {
    cx: f64,
    cy: f64,
    cos: f64,
    sin: f64,
    hx: f64,
    hy: f64,
    kind: ShapeKind,
    reflectance: f64,
}

impl Shape {
    #[inline]
    fn contains(&self, x: f64, y: f64) -> bool {
        let (dx, dy) = (x - self.cx, y - self.cy);
        let u = (self.cos * dx + self.sin * dy).abs();
        let v = (-self.sin * dx + self.cos * dy).abs();
        if u > self.hx || v > self.hy {
            return false;
        }
        match self.kind {
            ShapeKind::Filled => true,
            ShapeKind::Frame { width } => u > self.hx - width || v > self.hy - width,
        }
    }
}

/// Clutter shapes binned in a square grid of `cell_m` cells (compressed rows: `starts[c]..
/// starts[c + 1]` indexes `members`, shape indices in painting order).
#[derive(Debug, Clone)]
pub(crate) struct Clutter {
    shapes: Vec<Shape>,
    origin: f64,
    cell_m: f64,
    cells: usize,
    starts: Vec<u32>,
    members: Vec<u32>,
    base: f64,
    lattice: Lattice,
}

impl Clutter {
    fn new(
        extent_m: f64,
        count: u32,
        max_size_m: f64,
        base: f64,
        seed: u64,
    ) -> Result<Self, SimError> {
        let mut rng = SimRng::new(seed);
        let mut shapes = Vec::with_capacity(count as usize);
        for _ in 0..count {
            let kind_pick = rng.uniform();
            let angle = rng.range(0.0, std::f64::consts::PI);
            let size = rng.range(0.1, 1.0) * max_size_m;
            let (hx, hy, kind) = if kind_pick < 0.5 {
                let aspect = rng.range(0.3, 1.0);
                (0.5 * size, 0.5 * size * aspect, ShapeKind::Filled)
            } else if kind_pick < 0.75 {
                let aspect = rng.range(0.6, 1.0);
                let width = 0.5 * size * rng.range(0.08, 0.3);
                (0.5 * size, 0.5 * size * aspect, ShapeKind::Frame { width })
            } else {
                // A line: a thin filled rectangle.
                let width = max_size_m * rng.range(0.005, 0.03);
                (0.5 * size, 0.5 * width, ShapeKind::Filled)
            };
            shapes.push(Shape {
                cx: rng.range(-extent_m, extent_m),
                cy: rng.range(-extent_m, extent_m),
                cos: angle.cos(),
                sin: angle.sin(),
                hx,
                hy,
                kind,
                reflectance: rng.range(0.02, 0.45),
            });
        }
        // Grid cells of the largest shape size; each shape goes into every cell its bounding
        // circle (radius ≤ max_size · √2 / 2) touches.
        let origin = -extent_m - max_size_m;
        let span = 2.0 * (extent_m + max_size_m);
        let mut cell_m = max_size_m;
        let mut cells = (span / cell_m).ceil().max(1.0);
        if cells * cells > MAX_CLUTTER_GRID_CELLS as f64 {
            cells = (MAX_CLUTTER_GRID_CELLS as f64).sqrt().floor();
            cell_m = span / cells;
        }
        let cells = cells as usize;
        let cell_of = |v: f64| (((v - origin) / cell_m).floor().max(0.0) as usize).min(cells - 1);
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); cells * cells];
        for (index, s) in shapes.iter().enumerate() {
            let radius = s.hx.hypot(s.hy);
            for gy in cell_of(s.cy - radius)..=cell_of(s.cy + radius) {
                for gx in cell_of(s.cx - radius)..=cell_of(s.cx + radius) {
                    lists[gy * cells + gx].push(index as u32);
                }
            }
        }
        let total: usize = lists.iter().map(Vec::len).sum();
        if total > u32::MAX as usize {
            return Err(SimError::TextureTooLarge {
                name: "clutter grid entries",
                value: total as u64,
                max: u64::from(u32::MAX),
            });
        }
        let mut starts = Vec::with_capacity(lists.len() + 1);
        let mut members = Vec::with_capacity(total);
        starts.push(0);
        for list in &lists {
            members.extend_from_slice(list);
            starts.push(members.len() as u32);
        }
        Ok(Self {
            shapes,
            origin,
            cell_m,
            cells,
            starts,
            members,
            base,
            lattice: Lattice::new(seed ^ 0xba5e),
        })
    }

    #[inline]
    fn sample(&self, x: f64, y: f64) -> f64 {
        let gx = floor_fast((x - self.origin) / self.cell_m);
        let gy = floor_fast((y - self.origin) / self.cell_m);
        let n = self.cells as f64;
        if gx >= 0.0 && gy >= 0.0 && gx < n && gy < n {
            let cell = gy as usize * self.cells + gx as usize;
            let list = &self.members[self.starts[cell] as usize..self.starts[cell + 1] as usize];
            // The last painted shape is on top.
            for &i in list.iter().rev() {
                let s = &self.shapes[i as usize];
                if s.contains(x, y) {
                    return s.reflectance;
                }
            }
        }
        let feature = 4.0 * self.cell_m;
        let noise = self.lattice.noise(x / feature, y / feature);
        (self.base + CLUTTER_BASE_NOISE * (2.0 * noise - 1.0)).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all_textures() -> Vec<Texture> {
        vec![
            Texture::uniform(0.6),
            Texture::ValueNoise {
                feature_m: 0.2,
                octaves: 5,
                mean: 0.5,
                amplitude: 0.4,
                seed: 3,
            },
            Texture::Checker {
                cell_m: 0.05,
                dark: 0.1,
                light: 0.9,
            },
            Texture::Wood {
                ring_m: 0.02,
                warp: 1.5,
                dark: 0.3,
                light: 0.8,
                seed: 9,
            },
            Texture::Clutter {
                extent_m: 1.0,
                count: 400,
                max_size_m: 0.1,
                base: 0.75,
                seed: 5,
            },
        ]
    }

    #[test]
    fn every_texture_gives_reflectances() -> Result<(), SimError> {
        for t in all_textures() {
            let c = t.compile()?;
            let mut rng = SimRng::new(1);
            for _ in 0..5000 {
                let v = c.sample(rng.range(-2.0, 2.0), rng.range(-2.0, 2.0));
                assert!((0.0..=1.0).contains(&v), "{t:?}: {v}");
            }
        }
        Ok(())
    }

    #[test]
    fn value_noise_is_continuous_across_lattice_lines() {
        for x in [0.0, 1.0, -3.0] {
            let lattice = Lattice::new(4);
            let a = lattice.noise(x - 1e-9, 0.3);
            let b = lattice.noise(x + 1e-9, 0.3);
            assert!((a - b).abs() < 1e-6, "{a} {b}");
        }
    }

    #[test]
    fn fast_floor_is_floor() {
        for x in [
            -2.5,
            -2.0,
            -1e-300,
            -0.0,
            0.0,
            0.3,
            1.0,
            7.999_999,
            1e15 + 0.5,
            -1e15 - 0.5,
        ] {
            assert_eq!(floor_fast(x), x.floor(), "{x}");
        }
    }

    #[test]
    fn checker_alternates() -> Result<(), SimError> {
        let c = Texture::Checker {
            cell_m: 1.0,
            dark: 0.0,
            light: 1.0,
        }
        .compile()?;
        assert_eq!(c.sample(0.5, 0.5), 0.0);
        assert_eq!(c.sample(1.5, 0.5), 1.0);
        assert_eq!(c.sample(-0.5, 0.5), 1.0);
        Ok(())
    }

    #[test]
    fn chessboard_has_dark_corner_squares_white_paper_and_light_beyond() -> Result<(), SimError> {
        let c = Texture::Chessboard {
            cols: 3,
            rows: 2,
            square_m: 1.0,
            margin_m: 0.5,
            dark: 0.1,
            light: 0.8,
        }
        .compile()?;
        // 4 × 3 squares from (−1, −1) to (3, 2), the one at (−1, −1) dark.
        assert_eq!(c.sample(-0.5, -0.5), 0.1);
        assert_eq!(c.sample(0.5, -0.5), 0.8);
        assert_eq!(c.sample(2.5, -0.5), 0.8);
        assert_eq!(c.sample(2.5, 1.5), 0.8);
        assert_eq!(c.sample(-0.5, 1.5), 0.1);
        assert_eq!(c.sample(0.5, 0.5), 0.1);
        // Paper margin, then the plane.
        assert_eq!(c.sample(3.2, 0.5), 1.0);
        assert_eq!(c.sample(-1.4, 0.5), 1.0);
        assert_eq!(c.sample(3.6, 0.5), 0.8);
        assert_eq!(c.sample(0.5, -1.6), 0.8);
        let bad = Texture::Chessboard {
            cols: 0,
            rows: 2,
            square_m: 1.0,
            margin_m: 0.0,
            dark: 0.0,
            light: 1.0,
        };
        assert!(bad.validate().is_err());
        Ok(())
    }

    #[test]
    fn clutter_grid_finds_what_brute_force_finds() -> Result<(), SimError> {
        let c = Clutter::new(0.5, 300, 0.08, 0.8, 11)?;
        let mut rng = SimRng::new(2);
        let mut hits = 0;
        for _ in 0..20_000 {
            let (x, y) = (rng.range(-0.7, 0.7), rng.range(-0.7, 0.7));
            let brute = c.shapes.iter().rev().find(|s| s.contains(x, y));
            let v = c.sample(x, y);
            if let Some(s) = brute {
                hits += 1;
                assert_eq!(v, s.reflectance, "at ({x}, {y})");
            } else {
                assert!(v > 0.5, "base expected at ({x}, {y}), got {v}");
            }
        }
        assert!(hits > 1000, "only {hits} shape hits");
        Ok(())
    }

    #[test]
    fn bad_parameters_are_named() {
        let err = Texture::Checker {
            cell_m: 0.0,
            dark: 0.0,
            light: 1.0,
        }
        .validate()
        .unwrap_err();
        assert!(err.to_string().contains("cell_m"), "{err}");
        let err = Texture::uniform(1.5).validate().unwrap_err();
        assert!(err.to_string().contains("reflectance"), "{err}");
        let err = Texture::Clutter {
            extent_m: 1.0,
            count: MAX_CLUTTER_SHAPES + 1,
            max_size_m: 0.1,
            base: 0.5,
            seed: 0,
        }
        .validate()
        .unwrap_err();
        assert!(matches!(err, SimError::TextureTooLarge { .. }), "{err}");
    }
}
