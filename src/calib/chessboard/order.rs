//! OpenCV's corner order for a complete lattice, and its monotony check.
//!
//! OpenCV (`calibinit.cpp`, `checkQuadGroup`) starts at the inner corner of a board-corner
//! square that is black (its quads are the black squares, and it prefers a quad with a single
//! neighbour), walks the side of `cols` corners as row 0, then the following rows away from
//! the start. If `(p1 − p0) × (p2 − p1) < 0` (p0 first corner, p1 end of row 0, p2 start of
//! row 1), it mirrors: each row reversed when `cols` is even, else the row order reversed.
//! For an even×even board it then turns the list by 180° when the first corner of the last
//! row is above corner 0.
//!
//! For odd×even boards the two black board corners give the same answer, so this is exact
//! (9x6: every shared photo agrees). For even×even boards the 180° rule decides. For odd×odd
//! boards (9x7) the two black board corners give answers 180° apart, and OpenCV takes the one
//! its quad graph lists first; [`odd_odd_start`] replays that walk on our lattice. It matches
//! OpenCV on the 13 shared 9x7 photos and on 137 of 139 turned, mirrored and rendered 9x7
//! views (`tests/opencv_chessboard.rs`); see its doc for what it cannot see.

use super::response::FloatImage;
use super::BoardSize;
use nalgebra::Point2;

/// `grid[j][i]` (a complete lattice, either way round) in OpenCV's row-major order with
/// `board.cols` corners per row.
pub fn opencv_order(
    img: &FloatImage,
    grid: &[Vec<Point2<f32>>],
    board: BoardSize,
) -> Vec<Point2<f32>> {
    let (rows, cols) = (board.rows, board.cols);
    let m: Vec<Vec<Point2<f32>>> = if grid.len() == rows && grid[0].len() == cols {
        grid.to_vec()
    } else {
        (0..rows)
            .map(|r| (0..cols).map(|c| grid[c][r]).collect())
            .collect()
    };
    // Which parity of inner square is black: square (a, b) lies between corners a..a+1 of
    // rows b..b+1; compare the mean grey of the two parities.
    let (mut sum, mut count) = ([0.0f64; 2], [0usize; 2]);
    for b in 0..rows - 1 {
        for a in 0..cols - 1 {
            let p = [m[b][a], m[b][a + 1], m[b + 1][a], m[b + 1][a + 1]];
            let cx = p.iter().map(|q| q.x).sum::<f32>() * 0.25;
            let cy = p.iter().map(|q| q.y).sum::<f32>() * 0.25;
            let k = (a + b) % 2;
            sum[k] += f64::from(img.sample(cx, cy));
            count[k] += 1;
        }
    }
    let even_black = count[1] == 0 || sum[0] / count[0] as f64 <= sum[1] / count[1] as f64;
    // The outer square at each board corner has the parity of the inner square there, seen
    // from (0, 0): top-right `cols`, bottom-left `rows`, bottom-right `cols + rows`.
    let black = |parity: usize| parity.is_multiple_of(2) == even_black;
    let starts = [
        (0, 0, 0),
        (0, cols - 1, cols),
        (rows - 1, 0, rows),
        (rows - 1, cols - 1, rows + cols),
    ];
    let odd_odd = cols % 2 == 1 && rows % 2 == 1;
    let (rs, cs) = if odd_odd {
        odd_odd_start(&m, even_black)
    } else {
        starts
            .iter()
            .find(|s| black(s.2))
            .map_or((0, 0), |s| (s.0, s.1))
    };
    let at = |r: usize, c: usize| {
        let rr = if rs == 0 { r } else { rows - 1 - r };
        let cc = if cs == 0 { c } else { cols - 1 - c };
        m[rr][cc]
    };
    let mut out: Vec<Point2<f32>> = (0..rows)
        .flat_map(|r| (0..cols).map(move |c| (r, c)))
        .map(|(r, c)| at(r, c))
        .collect();
    let (p0, p1, p2) = (out[0], out[cols - 1], out[cols]);
    let cross = (p1.x - p0.x) * (p2.y - p1.y) - (p1.y - p0.y) * (p2.x - p1.x);
    if cross < 0.0 {
        if cols % 2 == 0 {
            for row in out.chunks_mut(cols) {
                row.reverse();
            }
        } else {
            let old = out.clone();
            for r in 0..rows {
                out[r * cols..(r + 1) * cols]
                    .copy_from_slice(&old[(rows - 1 - r) * cols..(rows - r) * cols]);
            }
        }
    }
    if cols % 2 == 0 && rows % 2 == 0 && out[(rows - 1) * cols].y < out[0].y {
        out.reverse();
    }
    out
}

/// The black board corner OpenCV starts from on an odd×odd board, as (row, column) of `m`
/// (`rows × cols` inner corners, row-major); `even_black`: square (0, 0), the outer square at
/// `m[0][0]`, is black.
///
/// OpenCV's quads are the black squares, in the raster order of their contours' start pixels (top
/// row first, then left to right: `findContours`' list read backwards, as `generateQuads` reads
/// it). Each quad's corners run clockwise on screen from the one `approxPolyDP` puts first: the
/// vertex farthest from the vertex farthest from the start pixel, i.e. the topmost corner (the left
/// one when the top side is level within a pixel row). Quad neighbour `k` is the quad across corner
/// `k`. `findConnectedQuads` collects the group depth-first from the first quad: pop a quad, append
/// its unlisted neighbours in corner order, go on from the last one appended. `checkQuadGroup` then
/// lists the inner corners in that quad order, and its start is the first listed corner with two
/// neighbour corners that belongs to a quad with a single neighbour: the inner corner of the black
/// board-corner square whose square, or the square diagonally inside it, comes first in the group.
///
/// Replayed here from our corners: outer square corners extrapolated by one spacing, a square's
/// first corner taken as its topmost one, and the raster order of the squares as the (y, x) order
/// of those corners. What it cannot see: the pixel rounding that decides between two corners (or
/// two squares) within about a pixel of the same height, quads OpenCV did not find or merged with
/// the background, and the order of a square board (cols = rows), where the direction of the first
/// row also counts.
fn odd_odd_start(m: &[Vec<Point2<f32>>], even_black: bool) -> (usize, usize) {
    let (rows, cols) = (m.len(), m[0].len());
    // Corner lattice with the outer ring extrapolated: v[r + 1][c + 1] = m[r][c].
    let mut v = vec![vec![Point2::origin(); cols + 2]; rows + 2];
    for r in 0..rows {
        v[r + 1][1..=cols].copy_from_slice(&m[r]);
    }
    // One spacing beyond `near`, away from `far` (the ends are redone below).
    let beyond = |near: &[Point2<f32>], far: &[Point2<f32>]| -> Vec<Point2<f32>> {
        near.iter().zip(far).map(|(p, q)| p + (p - q)).collect()
    };
    v[0] = beyond(&v[1], &v[2]);
    v[rows + 1] = beyond(&v[rows], &v[rows - 1]);
    for row in &mut v {
        row[0] = row[1] + (row[1] - row[2]);
        row[cols + 1] = row[cols] + (row[cols] - row[cols - 1]);
    }
    // Squares (a, b), a in 0..=cols, b in 0..=rows; square (a, b) spans v[b..=b+1][a..=a+1].
    let (nx, ny) = (cols + 1, rows + 1);
    let black = |a: usize, b: usize| (a + b).is_multiple_of(2) == even_black;
    // Lattice order of a square's corners (v offsets) and of the squares across them.
    let mut corner_off = [(0, 0), (1, 0), (1, 1), (0, 1)];
    let mut across = [(-1, -1), (1, -1), (1, 1), (-1, 1)];
    let outline = [
        v[0][0],
        v[0][cols + 1],
        v[rows + 1][cols + 1],
        v[rows + 1][0],
    ];
    let area2: f32 = (0..4)
        .map(|i| {
            let (p, q) = (outline[i], outline[(i + 1) % 4]);
            p.x * q.y - q.x * p.y
        })
        .sum();
    if area2 < 0.0 {
        // Lattice order is counter-clockwise on screen (y down): reverse it.
        corner_off.swap(1, 3);
        across.swap(1, 3);
    }
    let id = |a: usize, b: usize| b * nx + a;
    // Per black square: its neighbours in OpenCV's corner order, and its topmost corner.
    let mut neighbours = vec![[None::<usize>; 4]; nx * ny];
    let mut seed: Option<(usize, Point2<f32>)> = None;
    let above = |p: Point2<f32>, q: Point2<f32>| p.y.total_cmp(&q.y).then(p.x.total_cmp(&q.x));
    for b in 0..ny {
        for a in 0..nx {
            if !black(a, b) {
                continue;
            }
            let corner = |k: usize| v[b + corner_off[k].1][a + corner_off[k].0];
            let k0 = (1..4).fold(0, |best, k| {
                if above(corner(k), corner(best)).is_lt() {
                    k
                } else {
                    best
                }
            });
            for k in 0..4 {
                let (da, db) = across[(k0 + k) % 4];
                let (na, nb) = (a as isize + da, b as isize + db);
                if (0..nx as isize).contains(&na) && (0..ny as isize).contains(&nb) {
                    neighbours[id(a, b)][k] = Some(id(na as usize, nb as usize));
                }
            }
            let top = corner(k0);
            if seed.is_none_or(|(_, t)| above(top, t).is_lt()) {
                seed = Some((id(a, b), top));
            }
        }
    }
    // findConnectedQuads: rank of each square in the group.
    let mut rank = vec![usize::MAX; nx * ny];
    let mut stack = Vec::new();
    if let Some((s, _)) = seed {
        rank[s] = 0;
        stack.push(s);
    }
    let mut next = 1;
    while let Some(q) = stack.pop() {
        for n in neighbours[q].into_iter().flatten() {
            if rank[n] == usize::MAX {
                rank[n] = next;
                next += 1;
                stack.push(n);
            }
        }
    }
    // Board-corner square, the square diagonally inside it, and its inner corner in `m`.
    let ends = [
        (id(0, 0), id(1, 1), (0, 0)),
        (id(cols, 0), id(cols - 1, 1), (0, cols - 1)),
        (id(0, rows), id(1, rows - 1), (rows - 1, 0)),
        (id(cols, rows), id(cols - 1, rows - 1), (rows - 1, cols - 1)),
    ];
    ends.iter()
        .filter(|e| black(e.0 % nx, e.0 / nx))
        .min_by_key(|e| rank[e.0].min(rank[e.1]))
        .map_or((0, 0), |e| e.2)
}

/// OpenCV's `checkBoardMonotony`: along every row and column, the inner corners project onto
/// the segment between its end corners in increasing order, inside the segment.
pub fn monotone(c: &[Point2<f64>], board: BoardSize) -> bool {
    let (w, h) = (board.cols, board.rows);
    let line = |idx: &dyn Fn(usize) -> usize, len: usize| -> bool {
        let a = c[idx(0)];
        let b = c[idx(len - 1)];
        let d = b - a;
        if d.x.abs() + d.y.abs() < f64::from(f32::EPSILON) {
            return false;
        }
        let mut prev = 0.0;
        for j in 1..len - 1 {
            let p = c[idx(j)] - a;
            let t = (p.x * d.x + p.y * d.y) / (d.x * d.x + d.y * d.y);
            if t < prev || t > 1.0 {
                return false;
            }
            prev = t;
        }
        true
    };
    (0..h).all(|r| line(&|j| r * w + j, w)) && (0..w).all(|k| line(&|j| j * w + k, h))
}
