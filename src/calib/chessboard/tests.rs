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

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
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
