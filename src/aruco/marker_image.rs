//! Printable markers: a PNG-ready image identical to OpenCV's `generateImageMarker`, and an SVG
//! whose black square is an exact physical size.

use super::dictionary::Dictionary;
use super::error::DictionaryError;
use image::GrayImage;
use rayon::prelude::*;
use std::fmt::Write as _;

/// Default white margin around an SVG marker, cells. The detector finds a marker by the contour of
/// its black border, so the border must be surrounded by white; one cell is the usual minimum.
pub const DEFAULT_QUIET_ZONE_CELLS: u32 = 1;

/// Cell (row, col) of the tiny marker image of `cells = n + 2·border` per side: white when inside
/// the data area and the marker's bit is 1, black elsewhere (the border).
pub(super) fn tiny_white(
    dict: &Dictionary,
    code: u64,
    border: usize,
    row: usize,
    col: usize,
) -> bool {
    let n = dict.marker_size();
    let (Some(r), Some(c)) = (row.checked_sub(border), col.checked_sub(border)) else {
        return false;
    };
    r < n && c < n && code & (1u64 << (n * n - 1 - (r * n + c))) != 0
}

/// The black cells of a marker (border included) as horizontal runs (row, first column,
/// length), row by row: one SVG path each, for a single marker and for a board.
pub(super) fn black_runs(
    dict: &Dictionary,
    code: u64,
    border: usize,
) -> Vec<(usize, usize, usize)> {
    let cells = dict.marker_size() + 2 * border;
    let mut runs = Vec::new();
    for row in 0..cells {
        let mut col = 0;
        while col < cells {
            if tiny_white(dict, code, border, row, col) {
                col += 1;
                continue;
            }
            let start = col;
            while col < cells && !tiny_white(dict, code, border, row, col) {
                col += 1;
            }
            runs.push((row, start, col - start));
        }
    }
    runs
}

fn check(dict: &Dictionary, id: usize, border_bits: u32) -> Result<(u64, usize), DictionaryError> {
    let code = dict.bits(id)?.cells();
    if border_bits == 0 {
        return Err(DictionaryError::BorderTooThin { border_bits });
    }
    let cells = dict.marker_size() + 2 * border_bits as usize;
    Ok((code, cells))
}

/// Marker `id` as a `side_pixels`² image (0 black, 255 white) with a black border of
/// `border_bits` cells, pixel for pixel what `cv2.aruco.generateImageMarker(dict, id,
/// side_pixels, borderBits=border_bits)` returns.
///
/// OpenCV draws one pixel per cell and enlarges it with `resize(INTER_NEAREST)`, whose source
/// index for output pixel `x` is `min(floor(x · (1 / (side / cells))), cells − 1)` in double
/// precision (note the reciprocal of the scale, not `cells / side`: the two differ in the last
/// bit for some sizes, e.g. 34 px of a 6-cell marker). When `side_pixels` is not a multiple of the
/// cell count the cells are therefore 1 pixel uneven, exactly as in OpenCV.
pub fn marker_image(
    dict: &Dictionary,
    id: usize,
    side_pixels: u32,
    border_bits: u32,
) -> Result<GrayImage, DictionaryError> {
    let (code, cells) = check(dict, id, border_bits)?;
    if (side_pixels as usize) < cells {
        return Err(DictionaryError::SideTooSmall {
            side_pixels,
            cells: cells as u32,
        });
    }
    let side = side_pixels as usize;
    let inv_scale = 1.0 / (side as f64 / cells as f64);
    let index: Vec<usize> = (0..side)
        .map(|x| ((x as f64 * inv_scale).floor() as usize).min(cells - 1))
        .collect();
    let border = border_bits as usize;
    let mut data = vec![0u8; side * side];
    data.par_chunks_mut(side).enumerate().for_each(|(y, row)| {
        let sy = index[y];
        for (px, &sx) in row.iter_mut().zip(&index) {
            if tiny_white(dict, code, border, sy, sx) {
                *px = 255;
            }
        }
    });
    GrayImage::from_raw(side_pixels, side_pixels, data).ok_or(DictionaryError::SideTooSmall {
        side_pixels,
        cells: cells as u32,
    })
}

/// A number for SVG: at most 6 decimals, no trailing zeros.
pub(super) fn num(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

pub(super) fn xml_escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Marker `id` as an SVG to print at 100 %: the black square (data cells plus the black border of
/// `border_bits` cells) is exactly `side_mm` millimetres wide, surrounded by a white quiet zone of
/// `quiet_zone_cells` cells ([`DEFAULT_QUIET_ZONE_CELLS`] is a sensible value), with a label
/// below such as `DICT_4X4_50 id 7 · 50 mm`.
///
/// The width and height attributes are in mm, the viewBox in cells (origin at the top-left of the
/// quiet zone), and each horizontal run of black cells is one `<path>` with `crispEdges`. The
/// document width is `side_mm · (cells + 2·quiet) / cells`.
pub fn marker_svg(
    dict: &Dictionary,
    id: usize,
    side_mm: f64,
    border_bits: u32,
    quiet_zone_cells: u32,
) -> Result<String, DictionaryError> {
    let (code, cells) = check(dict, id, border_bits)?;
    if !(side_mm.is_finite() && side_mm > 0.0) {
        return Err(DictionaryError::BadSideMm { side_mm });
    }
    let border = border_bits as usize;
    let quiet = quiet_zone_cells as usize;
    let cell_mm = side_mm / cells as f64;
    let width_cells = (cells + 2 * quiet) as f64;
    let label = format!("{} id {id} · {} mm", dict.label(), num(side_mm));
    // Font size in cells: at most 0.6 cell, smaller when the label would not fit the width
    // (about 0.6 em per character in a sans-serif font).
    let chars = label.chars().count() as f64;
    let font = (0.6f64).min(0.92 * width_cells / (0.6 * chars));
    let strip = font * 1.8;
    let height_cells = width_cells + strip;
    let baseline = width_cells + font * 1.25;

    let mut svg = String::new();
    let _ = writeln!(svg, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}mm" height="{}mm" viewBox="0 0 {} {}" preserveAspectRatio="none">"#,
        num(cell_mm * width_cells),
        num(cell_mm * height_cells),
        num(width_cells),
        num(height_cells),
    );
    let _ = writeln!(
        svg,
        "<!-- {}: black square {} mm = {cells} cells of {} mm ({} data cells, {border}-cell black border), {quiet}-cell white quiet zone. Print at 100 % (no fit to page). -->",
        xml_escape(&format!("{} id {id}", dict.label())),
        num(side_mm),
        num(cell_mm),
        dict.marker_size(),
    );
    let _ = writeln!(
        svg,
        r##"<rect width="{}" height="{}" fill="#fff"/>"##,
        num(width_cells),
        num(height_cells)
    );
    let _ = writeln!(svg, r##"<g fill="#000" shape-rendering="crispEdges">"##);
    for (row, start, run) in black_runs(dict, code, border) {
        let _ = writeln!(
            svg,
            r#"<path d="M{} {}h{run}v1h-{run}z"/>"#,
            start + quiet,
            row + quiet
        );
    }
    let _ = writeln!(svg, "</g>");
    let _ = writeln!(
        svg,
        r##"<text x="{}" y="{}" font-family="sans-serif" font-size="{}" text-anchor="middle" fill="#000">{}</text>"##,
        num(width_cells / 2.0),
        num(baseline),
        num(font),
        xml_escape(&label)
    );
    let _ = writeln!(svg, "</svg>");
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn d4() -> &'static Dictionary {
        Dictionary::predefined("4x4_50").unwrap()
    }

    #[test]
    fn one_pixel_per_cell_is_the_tiny_marker() {
        // DICT_4X4_50 id 0 rows 1011/0101/0011/0010 inside a black border.
        let img = marker_image(d4(), 0, 6, 1).unwrap();
        let rows: Vec<String> = (0..6)
            .map(|y| {
                (0..6)
                    .map(|x| {
                        if img.get_pixel(x, y).0[0] == 255 {
                            '1'
                        } else {
                            '0'
                        }
                    })
                    .collect()
            })
            .collect();
        assert_eq!(
            rows,
            ["000000", "010110", "001010", "000110", "000100", "000000"]
        );
    }

    #[test]
    fn multiple_of_the_cell_count_gives_even_cells() {
        let img = marker_image(d4(), 0, 60, 1).unwrap();
        for y in 0..60 {
            for x in 0..60 {
                let tiny = marker_image(d4(), 0, 6, 1).unwrap();
                assert_eq!(img.get_pixel(x, y), tiny.get_pixel(x / 10, y / 10));
            }
        }
    }

    #[test]
    fn too_small_or_borderless_is_an_error() {
        assert!(matches!(
            marker_image(d4(), 0, 7, 2),
            Err(DictionaryError::SideTooSmall { cells: 8, .. })
        ));
        assert!(matches!(
            marker_image(d4(), 0, 100, 0),
            Err(DictionaryError::BorderTooThin { .. })
        ));
        assert!(matches!(
            marker_image(d4(), 50, 100, 1),
            Err(DictionaryError::IdOutOfRange { count: 50, .. })
        ));
    }

    #[test]
    fn svg_width_is_black_square_plus_quiet_zone() {
        let svg = marker_svg(d4(), 7, 60.0, 1, 1).unwrap();
        // 6 cells of 10 mm plus 1 white cell each side.
        assert!(svg.contains(r#"width="80mm""#), "{svg}");
        assert!(svg.contains(r#"viewBox="0 0 8 "#), "{svg}");
        assert!(svg.contains("DICT_4X4_50 id 7 · 60 mm"), "{svg}");
    }

    #[test]
    fn svg_runs_cover_exactly_the_black_cells() {
        let svg = marker_svg(d4(), 3, 50.0, 2, 0).unwrap();
        let img = marker_image(d4(), 3, 8, 2).unwrap();
        let black = img.pixels().filter(|p| p.0[0] == 0).count();
        let covered: usize = svg
            .lines()
            .filter_map(|l| l.strip_prefix("<path d=\"M"))
            .map(|l| {
                let h = l.split('h').nth(1).unwrap();
                h.split('v').next().unwrap().parse::<usize>().unwrap()
            })
            .sum();
        assert_eq!(covered, black);
    }

    #[test]
    fn svg_rejects_non_positive_size() {
        assert!(marker_svg(d4(), 0, 0.0, 1, 1).is_err());
        assert!(marker_svg(d4(), 0, f64::NAN, 1, 1).is_err());
    }
}
