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
//! boards (9x7) the two black corners give answers 180° apart and OpenCV's pick depends on
//! the order its contour scan and quad graph meet the quads (not reproduced); here the
//! even×even rule is applied instead, row 0 being the one nearer the top, which matches
//! OpenCV on 9 of the 13 9x7 photos.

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
    let black = |parity: usize| (parity % 2 == 0) == even_black;
    let starts = [
        (0, 0, 0),
        (0, cols - 1, cols),
        (rows - 1, 0, rows),
        (rows - 1, cols - 1, rows + cols),
    ];
    let (rs, cs) = starts
        .iter()
        .find(|s| black(s.2))
        .map_or((0, 0), |s| (s.0, s.1));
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
    if cols % 2 == rows % 2 && out[(rows - 1) * cols].y < out[0].y {
        out.reverse();
    }
    out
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
