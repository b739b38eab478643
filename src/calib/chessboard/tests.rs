use super::*;
use proptest::prelude::*;

/// A synthetic board: `cols × rows` inner corners, square side `sq` pixels, top-left inner
/// corner at `(x0, y0)`, black square at the top-left board corner.
fn board_image(cols: usize, rows: usize, sq: f64, x0: f64, y0: f64, w: u32, h: u32) -> GrayImage {
    GrayImage::from_fn(w, h, |x, y| {
        let u = (x as f64 - x0) / sq + 1.0;
        let v = (y as f64 - y0) / sq + 1.0;
        let inside = u >= 0.0 && v >= 0.0 && u < (cols + 1) as f64 && v < (rows + 1) as f64;
        let black = inside && ((u.floor() as i64 + v.floor() as i64) % 2 == 0);
        image::Luma([if black { 25 } else { 225 }])
    })
}

/// A `cols × rows` board (square side `sq` pixels, one white square of margin) turned by
/// `angle` radians (clockwise on screen) about `(cx, cy)`; `black_first`: the board-corner
/// square next to inner corner (0, 0) is black. Returns the image and a function giving the
/// pixel position of inner corner (row, col).
fn turned_board(
    cols: usize,
    rows: usize,
    sq: f64,
    (cx, cy): (f64, f64),
    angle: f64,
    black_first: bool,
) -> (GrayImage, impl Fn(usize, usize) -> (f64, f64)) {
    let (s, c) = angle.sin_cos();
    let (hw, hh) = ((cols + 1) as f64 * sq * 0.5, (rows + 1) as f64 * sq * 0.5);
    let img = GrayImage::from_fn(400, 300, move |x, y| {
        // Board frame: (u, v) in squares from the board's top-left corner.
        let (dx, dy) = (x as f64 - cx, y as f64 - cy);
        let u = (c * dx + s * dy + hw) / sq;
        let v = (-s * dx + c * dy + hh) / sq;
        let inside = u >= 0.0 && v >= 0.0 && u < (cols + 1) as f64 && v < (rows + 1) as f64;
        let even = (u.floor() as i64 + v.floor() as i64) % 2 == 0;
        image::Luma([if inside && even == black_first {
            25
        } else {
            225
        }])
    });
    let corner = move |r: usize, k: usize| {
        let (bx, by) = ((k + 1) as f64 * sq - hw, (r + 1) as f64 * sq - hh);
        (cx + c * bx - s * by, cy + s * bx + c * by)
    };
    (img, corner)
}

#[test]
fn odd_odd_board_starts_at_a_topmost_black_corner_square() {
    // 9x7 turned so that one board-corner square is the topmost black square: OpenCV's quad
    // graph starts there, so its inner corner comes first in checkQuadGroup; then row 0
    // runs along the 9-corner side with positive handedness (else the row order is reversed).
    // Turned clockwise with the top-left square black: the top-left inner corner is corner 0,
    // row 0 the top side. Turned anticlockwise with the top-right square black: the walk
    // from the top-right has negative handedness, so corner 0 is the bottom-right inner
    // corner and row 0 runs right to left along the bottom side.
    let b = BoardSize { cols: 9, rows: 7 };
    for (angle, black_first, first, second) in
        [(0.35, true, (0, 0), (0, 1)), (-0.35, false, (6, 8), (6, 7))]
    {
        let (img, corner) = turned_board(9, 7, 24.0, (200.3, 150.6), angle, black_first);
        let c = find_chessboard(&img, b, &ChessboardParams::default())
            .unwrap()
            .expect("board found");
        for (k, (r, col)) in [first, second].into_iter().enumerate() {
            let (ex, ey) = corner(r, col);
            assert!(
                (c[k].x - ex).abs() < 0.5 && (c[k].y - ey).abs() < 0.5,
                "angle {angle}: corner {k} {:?}, expected inner corner ({r}, {col}) at ({ex:.1}, {ey:.1})",
                c[k]
            );
        }
    }
}

#[test]
fn board_size_parses_and_prints() {
    let b: BoardSize = "9x6".parse().unwrap();
    assert_eq!(b, BoardSize { cols: 9, rows: 6 });
    assert_eq!("9X6".parse::<BoardSize>().unwrap(), b);
    assert_eq!(b.to_string(), "9x6");
    assert!(matches!(
        "2x6".parse::<BoardSize>(),
        Err(ChessboardError::BoardSize { .. })
    ));
    assert!(matches!(
        "9by6".parse::<BoardSize>(),
        Err(ChessboardError::BoardSizeSyntax { .. })
    ));
    assert!("x6".parse::<BoardSize>().is_err());
    assert!("9x-6".parse::<BoardSize>().is_err());
}

#[test]
fn synthetic_board_is_found_in_opencv_order() {
    // 9x6: black board corners both on the left (odd cols): corner 0 at the top-left or
    // bottom-left with positive handedness, i.e. rows to the right and the next row below:
    // OpenCV gives corner 0 top-left, rows left to right.
    let img = board_image(9, 6, 30.0, 60.5, 50.5, 400, 300);
    let c = find_chessboard(
        &img,
        BoardSize { cols: 9, rows: 6 },
        &ChessboardParams::default(),
    )
    .unwrap()
    .expect("board found");
    assert_eq!(c.len(), 54);
    for (k, p) in c.iter().enumerate() {
        let (col, row) = ((k % 9) as f64, (k / 9) as f64);
        let (ex, ey) = (60.5 + 30.0 * col, 50.5 + 30.0 * row);
        assert!(
            (p.x - ex).abs() < 0.3 && (p.y - ey).abs() < 0.3,
            "corner {k}: {p:?} vs ({ex}, {ey})"
        );
    }
}

#[test]
fn transposed_request_finds_the_same_board() {
    let img = board_image(9, 6, 30.0, 60.5, 50.5, 400, 300);
    let c = find_chessboard(
        &img,
        BoardSize { cols: 6, rows: 9 },
        &ChessboardParams::default(),
    )
    .unwrap()
    .expect("board found");
    assert_eq!(c.len(), 54);
}

#[test]
fn wrong_size_is_not_found() {
    let img = board_image(9, 6, 30.0, 60.5, 50.5, 400, 300);
    for (cols, rows) in [(8, 6), (10, 7), (9, 5), (10, 6)] {
        let r =
            find_chessboard(&img, BoardSize { cols, rows }, &ChessboardParams::default()).unwrap();
        assert!(r.is_none(), "{cols}x{rows} found on a 9x6 board");
    }
}

#[test]
fn board_at_the_border_is_not_found() {
    // Corner 0 at x = 6 px, inside OpenCV's 8-pixel border.
    let img = board_image(9, 6, 30.0, 6.5, 50.5, 300, 300);
    let r = find_chessboard(
        &img,
        BoardSize { cols: 9, rows: 6 },
        &ChessboardParams::default(),
    )
    .unwrap();
    assert!(r.is_none());
}

#[test]
fn uniform_and_tiny_images_do_not_panic() {
    let p = ChessboardParams::default();
    let b = BoardSize { cols: 9, rows: 6 };
    assert!(
        find_chessboard(&GrayImage::from_pixel(640, 480, image::Luma([128])), b, &p)
            .unwrap()
            .is_none()
    );
    assert!(matches!(
        find_chessboard(&GrayImage::new(1, 1), b, &p),
        Err(ChessboardError::ImageTooSmall { .. })
    ));
    assert!(find_chessboard(&GrayImage::new(24, 24), b, &p)
        .unwrap()
        .is_none());
}

#[test]
fn bad_board_and_params_are_errors() {
    let img = GrayImage::new(64, 64);
    let p = ChessboardParams::default();
    assert!(find_chessboard(&img, BoardSize { cols: 2, rows: 6 }, &p).is_err());
    let bad = ChessboardParams {
        relative_strength: 1.5,
        ..p.clone()
    };
    assert!(matches!(
        find_chessboard(&img, BoardSize { cols: 9, rows: 6 }, &bad),
        Err(ChessboardError::Param { .. })
    ));
}

#[test]
fn refine_corners_moves_to_the_crossing() {
    let img = board_image(9, 6, 30.0, 60.5, 50.5, 400, 300);
    let mut c = vec![Point2::new(91.0, 81.5)];
    refine_corners(&img, &mut c, 5, CALIB_SUBPIX_CRITERIA).unwrap();
    assert!(
        (c[0].x - 90.5).abs() < 0.1 && (c[0].y - 80.5).abs() < 0.1,
        "{c:?}"
    );
}

#[test]
fn monotony_rejects_a_folded_row() {
    let b = BoardSize { cols: 3, rows: 3 };
    let mut c: Vec<Point2<f64>> = (0..9)
        .map(|k| Point2::new((k % 3) as f64, (k / 3) as f64))
        .collect();
    assert!(order::monotone(&c, b));
    c[1] = Point2::new(2.5, 0.0);
    assert!(!order::monotone(&c, b));
}

/// A `cols × rows` board (square side `sq` pixels, white margin of half a square, grey
/// surroundings) turned by `angle` radians about `(cx, cy)` in a `w × h` image, 2×2 samples
/// per pixel.
fn placed_board(
    (cols, rows): (usize, usize),
    sq: f64,
    (cx, cy): (f64, f64),
    angle: f64,
    (w, h): (u32, u32),
) -> GrayImage {
    let (s, c) = angle.sin_cos();
    let (hw, hh) = ((cols + 1) as f64 * sq * 0.5, (rows + 1) as f64 * sq * 0.5);
    GrayImage::from_fn(w, h, move |x, y| {
        let mut sum = 0.0;
        for (ox, oy) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
            let (dx, dy) = (x as f64 + ox - cx, y as f64 + oy - cy);
            let u = (c * dx + s * dy + hw) / sq;
            let v = (-s * dx + c * dy + hh) / sq;
            let board = u >= 0.0 && v >= 0.0 && u < (cols + 1) as f64 && v < (rows + 1) as f64;
            let margin = u >= -0.5 && v >= -0.5 && u < cols as f64 + 1.5 && v < rows as f64 + 1.5;
            sum += if board && (u.floor() as i64 + v.floor() as i64) % 2 == 0 {
                30.0
            } else if margin {
                220.0
            } else {
                110.0
            };
        }
        image::Luma([(sum / 4.0) as u8])
    })
}

/// Largest distance between corresponding corners, pixels.
fn worst_distance(a: &[Point2<f64>], b: &[Point2<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max)
}

/// Whether the coarse search (factor 2, verified at factor 1) keeps a board on `img`; panics
/// when it keeps one that the normal search (factor 1) does not find, or finds elsewhere.
fn coarse_agrees(img: &GrayImage, b: BoardSize, label: &str) -> bool {
    let params = ChessboardParams::default();
    let fine = response::working_image(img, 1);
    let normal = find_at(img, &fine, b, &params, 1, None).unwrap().corners();
    let halved = fine.halved(1).unwrap();
    let Answer::Board(coarse) = find_at(img, &halved, b, &params, 2, Some((1, &fine))).unwrap()
    else {
        return false;
    };
    let normal = normal.unwrap_or_else(|| panic!("{label} {b}: only the coarse search found it"));
    let worst = worst_distance(&coarse, &normal);
    assert!(worst < 0.05, "{label} {b}: corners {worst} px apart");
    true
}

#[test]
fn coarse_search_answers_as_the_normal_search_or_defers() {
    // 720x540 images (coarse working image 360x270), 48-pixel squares. Whenever the coarse
    // search keeps a board, the normal search finds the same one (`coarse_agrees`).
    let (w, h) = (720u32, 540u32);
    let sizes = [(9, 6), (8, 6), (9, 5), (10, 7)];
    // Whole 9x6 boards well inside, at 3 angles: kept.
    for angle in [0.0, 0.12, -0.3] {
        for centre in [(360.3, 270.6), (300.0, 240.0), (420.0, 300.0)] {
            let img = placed_board((9, 6), 48.0, centre, angle, (w, h));
            let label = format!("9x6 at {centre:?} turned {angle}");
            assert!(
                coarse_agrees(&img, BoardSize { cols: 9, rows: 6 }, &label),
                "{label}"
            );
            for (cols, rows) in &sizes[1..] {
                coarse_agrees(
                    &img,
                    BoardSize {
                        cols: *cols,
                        rows: *rows,
                    },
                    &label,
                );
            }
        }
    }
    // A 10x7 pattern running off each edge, its outer corners d pixels inside the image:
    // where the coarse search cannot see them (d below about 7) but the normal one can, a
    // 9x6 (or 9x7, 10x6) sub-board is all the coarse search finds; the normal search sees
    // the larger pattern (or the corners inside OpenCV's border) and does not find it.
    let (x_span, y_span) = (9.0 * 48.0, 6.0 * 48.0);
    let mut kept = 0;
    for d in [2.0, 4.0, 5.5, 7.0, 9.0, 14.0, 30.0] {
        let (mx, my) = (w as f64 - 1.0 - d, h as f64 - 1.0 - d);
        for (x0, y0) in [
            (d, 120.0),
            (mx - x_span, 120.0),
            (140.0, d),
            (140.0, my - y_span),
            (d, d),
        ] {
            for angle in [0.0, 0.04] {
                let centre = (x0 + x_span / 2.0, y0 + y_span / 2.0);
                let img = placed_board((10, 7), 48.0, centre, angle, (w, h));
                let label = format!("10x7 corner 0 at ({x0}, {y0}) turned {angle}");
                for (cols, rows) in [(9, 6), (10, 6), (9, 7), (10, 7)] {
                    kept += usize::from(coarse_agrees(&img, BoardSize { cols, rows }, &label));
                }
            }
        }
    }
    assert!(kept > 0, "the coarse search kept no 10x7 board");
    // Random placements (fixed seed): patterns of several sizes, squares 36-66 px, turned up to
    // 0.6 rad, anywhere from well inside to across the edges.
    let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    for case in 0..40 {
        let pattern = [(9, 6), (10, 7), (11, 8), (9, 5)][(rnd() * 4.0) as usize % 4];
        let sq = 36.0 + rnd() * 30.0;
        let centre = (360.0 + (rnd() - 0.5) * 420.0, 270.0 + (rnd() - 0.5) * 320.0);
        let angle = (rnd() - 0.5) * 1.2;
        let img = placed_board(pattern, sq, centre, angle, (w, h));
        let label =
            format!("case {case}: {pattern:?}, {sq:.1} px squares at {centre:?} turned {angle:.2}");
        for (cols, rows) in [(9, 6), (8, 6), (10, 7)] {
            coarse_agrees(&img, BoardSize { cols, rows }, &label);
        }
    }
}

#[test]
fn coarse_search_on_and_off_give_the_same_corners() {
    // The same board found with and without the coarse search (0 turns it off).
    let img = placed_board((9, 6), 48.0, (360.3, 270.6), 0.12, (720, 540));
    let b = BoardSize { cols: 9, rows: 6 };
    let off = ChessboardParams {
        coarse_min_side: 0,
        ..ChessboardParams::default()
    };
    let with = find_chessboard(&img, b, &ChessboardParams::default())
        .unwrap()
        .unwrap();
    let without = find_chessboard(&img, b, &off).unwrap().unwrap();
    let worst = worst_distance(&with, &without);
    assert!(worst < 0.05, "{worst} px");
}

proptest! {
    #![proptest_config(crate::test_seed::config(64))]
    #[test]
    fn random_small_images_never_panic(w in 1u32..80, h in 1u32..80, seed in any::<u64>()) {
        let mut s = seed | 1;
        let img = GrayImage::from_fn(w, h, |_, _| {
            s ^= s << 13; s ^= s >> 7; s ^= s << 17;
            image::Luma([(s & 0xff) as u8])
        });
        let r = find_chessboard(&img, BoardSize { cols: 3, rows: 3 }, &ChessboardParams::default());
        if let Ok(Some(c)) = r {
            prop_assert_eq!(c.len(), 9);
            prop_assert!(c.iter().all(|p| p.x.is_finite() && p.y.is_finite()));
        }
    }
}

/// Row-major corners of a `cols`×`rows` grid with spacing `dx`, `dy` (pixels), sheared by
/// `shear` px of x per row.
fn grid_corners(cols: usize, rows: usize, dx: f64, dy: f64, shear: f64) -> Vec<Point2<f64>> {
    (0..rows)
        .flat_map(|r| {
            (0..cols).map(move |k| {
                Point2::new(
                    50.0 + k as f64 * dx + r as f64 * shear,
                    40.0 + r as f64 * dy,
                )
            })
        })
        .collect()
}

#[test]
fn adaptive_windows_keep_the_tutorial_window_on_large_squares() {
    let board = BoardSize { cols: 9, rows: 6 };
    let w = adaptive_half_windows(&grid_corners(9, 6, 60.0, 45.0, 0.0), board);
    assert_eq!(w, vec![CALIB_SUBPIX_HALF_WINDOW; 54]);
}

#[test]
fn adaptive_windows_are_a_quarter_of_the_nearest_corner_distance() {
    let board = BoardSize { cols: 4, rows: 3 };
    // 24 px squares: a quarter is 6 px; 10 px squares: 2.5, clamped to the 4 px floor.
    assert_eq!(
        adaptive_half_windows(&grid_corners(4, 3, 24.0, 24.0, 0.0), board),
        vec![6; 12]
    );
    assert_eq!(
        adaptive_half_windows(&grid_corners(4, 3, 10.0, 10.0, 0.0), board),
        vec![MIN_SUBPIX_HALF_WINDOW; 12]
    );
    // Rows 30 px apart, columns 20 px: the nearer neighbour sets it (20 / 4 = 5).
    assert_eq!(
        adaptive_half_windows(&grid_corners(4, 3, 20.0, 30.0, 0.0), board),
        vec![5; 12]
    );
}

#[test]
fn adaptive_windows_see_diagonal_neighbours_on_sheared_squares() {
    let board = BoardSize { cols: 4, rows: 3 };
    // 40 px rows and columns, but each row shifted 36 px: the corner one row down and one
    // column left is sqrt(4² + 40²) ≈ 40.2 px away, 28.4 after the 1/√2 scaling → 7.
    let w = adaptive_half_windows(&grid_corners(4, 3, 40.0, 40.0, 36.0), board);
    assert_eq!(w[0], 10, "corner 0 has no down-left neighbour");
    assert_eq!(w[1], 7);
    assert_eq!(w[5], 7);
}

#[test]
fn adaptive_windows_of_a_wrong_count_or_nan_keep_the_tutorial_window() {
    let board = BoardSize { cols: 4, rows: 3 };
    let mut c = grid_corners(4, 3, 10.0, 10.0, 0.0);
    c.pop();
    assert_eq!(adaptive_half_windows(&c, board), vec![11; 11]);
    let mut c = grid_corners(4, 3, 10.0, 10.0, 0.0);
    for p in &mut c {
        p.x = f64::NAN;
    }
    assert_eq!(adaptive_half_windows(&c, board), vec![11; 12]);
}

#[test]
fn adaptive_refinement_is_closer_than_the_tutorial_window_on_small_squares() {
    // 14 px squares, blurred: the 11 px window reaches the next grid lines. The edges lie
    // half-way between pixel centres (x0, y0 at .5), so the true corners are exact.
    let (cols, rows, sq, x0, y0) = (6usize, 5usize, 14.0, 30.5, 25.5);
    let img = board_image(cols, rows, sq, x0, y0, 150, 130);
    let img = imageproc::filter::gaussian_blur_f32(&img, 1.0);
    let board = BoardSize { cols, rows };
    let truth: Vec<Point2<f64>> = (0..rows)
        .flat_map(|r| (0..cols).map(move |k| Point2::new(x0 + k as f64 * sq, y0 + r as f64 * sq)))
        .collect();
    let start: Vec<Point2<f64>> = truth
        .iter()
        .map(|p| p + nalgebra::Vector2::new(0.7, -0.6))
        .collect();
    let err = |c: &[Point2<f64>]| {
        c.iter()
            .zip(&truth)
            .map(|(a, b)| (a - b).norm())
            .sum::<f64>()
            / c.len() as f64
    };
    let mut fixed = start.clone();
    refine_corners(
        &img,
        &mut fixed,
        CALIB_SUBPIX_HALF_WINDOW,
        CALIB_SUBPIX_CRITERIA,
    )
    .unwrap();
    let mut adaptive = start.clone();
    let halves =
        refine_corners_adaptive(&img, &mut adaptive, board, CALIB_SUBPIX_CRITERIA).unwrap();
    assert!(halves.iter().all(|&h| h == 4), "{halves:?}");
    let (e_fixed, e_adaptive) = (err(&fixed), err(&adaptive));
    assert!(e_adaptive < 0.05, "adaptive {e_adaptive} px");
    assert!(
        e_adaptive < e_fixed,
        "adaptive {e_adaptive} px, fixed {e_fixed} px"
    );
}

#[test]
fn turned_step_follows_arcs_and_shrinking_steps() {
    let close = |a: (f32, f32), b: (f32, f32)| (a.0 - b.0).abs() < 1e-3 && (a.1 - b.1).abs() < 1e-3;
    // Equal steps along a circle: the next step is turned by the same angle again.
    let p = |k: f32| (100.0 * (0.3 * k).cos(), 100.0 * (0.3 * k).sin());
    let step = |k: f32| (p(k + 1.0).0 - p(k).0, p(k + 1.0).1 - p(k).1);
    assert!(close(grid::turned_step(step(1.0), step(0.0)), step(2.0)));
    // Steps shrinking geometrically along a line (a tilted board): the ratio carries on.
    assert!(close(grid::turned_step((6.0, 0.0), (9.0, 0.0)), (4.0, 0.0)));
    // Both at once: turned by 90° and halved.
    assert!(close(
        grid::turned_step((0.0, 4.0), (8.0, 0.0)),
        (-2.0, 0.0)
    ));
    // A length ratio beyond 3, or no step before: the last step repeated.
    assert_eq!(grid::turned_step((10.0, 0.0), (3.0, 0.0)), (10.0, 0.0));
    assert_eq!(grid::turned_step((3.0, 0.0), (10.0, 0.0)), (3.0, 0.0));
    assert_eq!(grid::turned_step((3.0, 1.0), (0.0, 0.0)), (3.0, 1.0));
    assert_eq!(grid::turned_step((3.0, 1.0), (f32::NAN, 0.0)), (3.0, 1.0));
}

/// `img` blurred along x by a box of `len` pixels (a horizontal camera motion).
fn motion_blurred(img: &GrayImage, len: u32) -> GrayImage {
    let (w, h) = img.dimensions();
    let half = len as i64 / 2;
    GrayImage::from_fn(w, h, |x, y| {
        let (mut sum, mut n) = (0u32, 0u32);
        for dx in -half..=half {
            let xx = (x as i64 + dx).clamp(0, w as i64 - 1) as u32;
            sum += u32::from(img.get_pixel(xx, y)[0]);
            n += 1;
        }
        image::Luma([(sum / n) as u8])
    })
}

/// A board smeared by motion over about a third of its square (as the T265 set's
/// `big_fisheye_10`, which OpenCV finds): the coarse search sees it, the normal resolution's
/// corner tests do not, and the board is returned, near the true corners, rather than lost.
#[test]
fn a_motion_blurred_board_is_found() {
    let (cols, rows, sq) = (9usize, 6usize, 36.0);
    let (cx, cy) = (640.0, 480.0);
    let sharp = placed_board((cols, rows), sq, (cx, cy), 0.0, (1280, 960));
    let (hw, hh) = ((cols + 1) as f64 * sq * 0.5, (rows + 1) as f64 * sq * 0.5);
    let truth: Vec<Point2<f64>> = (0..rows)
        .flat_map(|r| {
            (0..cols).map(move |k| {
                Point2::new(cx + (k + 1) as f64 * sq - hw, cy + (r + 1) as f64 * sq - hh)
            })
        })
        .collect();
    let board = BoardSize { cols, rows };
    let params = ChessboardParams::default();
    // 17 px (half a square): the normal resolution's tests fail on most corners; without the
    // coarse answer this board was lost.
    for len in [9, 13, 17, 25] {
        let img = motion_blurred(&sharp, len);
        let found = find_chessboard(&img, board, &params)
            .unwrap()
            .unwrap_or_else(|| panic!("blur {len} px: board not found"));
        // The corner order may start at either end of the symmetric board; match as sets.
        let worst = found
            .iter()
            .map(|p| {
                truth
                    .iter()
                    .map(|t| (p - t).norm())
                    .fold(f64::MAX, f64::min)
            })
            .fold(0.0, f64::max);
        assert!(
            worst < 1.0,
            "blur {len} px: a corner {worst} px from the truth"
        );
    }
}
