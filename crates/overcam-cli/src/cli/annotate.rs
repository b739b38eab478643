//! Annotated images for `--annotate`: marker outlines, ids, corner 0, pose axes, rejected
//! candidates, and a legend of the colours.
//!
//! Colours: axes as OpenCV's `drawFrameAxes` (x red, y green, z blue); the outline orange and
//! corner 0 white, so that neither can be taken for an axis; rejected candidates magenta; ids
//! in yellow on a dark box beside the marker (to its right, or its left at the image edge),
//! never over it.

use image::{DynamicImage, Rgb, RgbImage};
use imageproc::drawing::{draw_filled_rect_mut, draw_hollow_circle_mut, draw_line_segment_mut};
use imageproc::rect::Rect;
use nalgebra::Vector3;
use overcam::aruco::Detection;
use overcam::camera::{project_points, CameraModel};
use overcam::pose::PoseSolution;

const OUTLINE: Rgb<u8> = Rgb([255, 150, 0]);
const CORNER0: Rgb<u8> = Rgb([255, 255, 255]);
const TEXT: Rgb<u8> = Rgb([255, 255, 0]);
const REJECTED: Rgb<u8> = Rgb([255, 0, 255]);
/// x, y, z: OpenCV's drawFrameAxes colours.
const AXES: [Rgb<u8>; 3] = [Rgb([255, 0, 0]), Rgb([0, 255, 0]), Rgb([0, 0, 255])];

/// The image in colour with every marker drawn; `pose_of(i)` gives marker i's camera, side
/// (metres) and pose when it has one, for its axes (half a side long).
pub fn draw_detection<'a>(
    img: &DynamicImage,
    detection: &Detection,
    pose_of: &dyn Fn(usize) -> Option<(&'a CameraModel, f64, &'a PoseSolution)>,
) -> RgbImage {
    let mut out = img.to_rgb8();
    let scale = (out.width().max(out.height()) / 640).max(1) as i32;
    for quad in &detection.rejected {
        for i in 0..4 {
            let (a, b) = (quad[i], quad[(i + 1) % 4]);
            draw_line_segment_mut(
                &mut out,
                (a.x as f32, a.y as f32),
                (b.x as f32, b.y as f32),
                REJECTED,
            );
        }
    }
    let mut posed = false;
    for (i, m) in detection.markers.iter().enumerate() {
        for k in 0..4 {
            let (a, b) = (m.corners[k], m.corners[(k + 1) % 4]);
            thick_line(&mut out, (a.x, a.y), (b.x, b.y), OUTLINE, scale);
        }
        let c0 = m.corners[0];
        let r = 2 * scale;
        draw_filled_rect_mut(
            &mut out,
            Rect::at(c0.x.round() as i32 - r, c0.y.round() as i32 - r)
                .of_size(2 * r as u32 + 1, 2 * r as u32 + 1),
            CORNER0,
        );
        if let Some((model, side, pose)) = pose_of(i) {
            draw_axes(&mut out, model, side, pose, scale);
            posed = true;
        }
        let label = m.id.to_string();
        let (x, y) = label_place(&out, &m.corners, &label, scale as u32 * 2);
        draw_text(&mut out, &label, x, y, scale as u32 * 2, TEXT);
    }
    draw_legend(
        &mut out,
        !detection.markers.is_empty(),
        posed,
        !detection.rejected.is_empty(),
        scale as u32,
    );
    out
}

/// Where a marker's id label goes (its centre, pixels): right of the marker's bounding box,
/// or left of it when that would leave the image, at the height of the marker's centre.
fn label_place(
    out: &RgbImage,
    corners: &[nalgebra::Point2<f64>; 4],
    text: &str,
    scale: u32,
) -> (i32, i32) {
    let (min_x, max_x) = corners
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.x), b.max(p.x))
        });
    let cy = corners.iter().map(|p| p.y).sum::<f64>() / 4.0;
    let half = (text.chars().count() as u32 * 8 * scale / 2 + 2 * scale) as f64;
    let gap = 3.0 * f64::from(scale);
    let right = max_x + gap + half;
    let x = if right + half < f64::from(out.width()) {
        right
    } else {
        min_x - gap - half
    };
    (x.round() as i32, cy.round() as i32)
}

/// A legend in the top-left corner naming the colours drawn.
fn draw_legend(out: &mut RgbImage, markers: bool, axes: bool, rejected: bool, scale: u32) {
    let mut rows: Vec<(&[Rgb<u8>], &str)> = Vec::new();
    if markers {
        rows.push((&[OUTLINE], "marker"));
        rows.push((&[CORNER0], "corner 0"));
    }
    if axes {
        rows.push((&AXES, "axes x y z"));
    }
    if rejected {
        rows.push((&[REJECTED], "rejected"));
    }
    if rows.is_empty() {
        return;
    }
    let s = scale as i32;
    let line_h = 12 * s;
    let width = (16 + 3 * 6 + 8 * 11) * s;
    draw_filled_rect_mut(
        out,
        Rect::at(0, 0).of_size(width as u32, (rows.len() as i32 * line_h + 4 * s) as u32),
        Rgb([0, 0, 0]),
    );
    for (k, (colours, name)) in rows.iter().enumerate() {
        let y = 2 * s + k as i32 * line_h;
        for (j, c) in colours.iter().enumerate() {
            draw_filled_rect_mut(
                out,
                Rect::at(3 * s + j as i32 * 6 * s, y + 2 * s).of_size(5 * scale, 6 * scale),
                *c,
            );
        }
        let text_w = name.chars().count() as i32 * 8 * s;
        draw_text(
            out,
            name,
            (3 + 3 * 6 + 2) * s + text_w / 2,
            y + 5 * s,
            scale,
            TEXT,
        );
    }
}

fn draw_axes(out: &mut RgbImage, model: &CameraModel, side: f64, pose: &PoseSolution, scale: i32) {
    let l = side / 2.0;
    let pts = [
        Vector3::zeros(),
        Vector3::new(l, 0.0, 0.0),
        Vector3::new(0.0, l, 0.0),
        Vector3::new(0.0, 0.0, l),
    ];
    let Ok(px) = project_points(model, &pose.rvec, &pose.tvec, &pts) else {
        return;
    };
    for (axis, colour) in AXES.iter().enumerate() {
        thick_line(
            out,
            (px[0].x, px[0].y),
            (px[axis + 1].x, px[axis + 1].y),
            *colour,
            scale,
        );
    }
    draw_hollow_circle_mut(out, (px[0].x as i32, px[0].y as i32), 2 * scale, AXES[2]);
}

fn thick_line(out: &mut RgbImage, a: (f64, f64), b: (f64, f64), colour: Rgb<u8>, width: i32) {
    for d in 0..width {
        let o = (d - width / 2) as f32;
        draw_line_segment_mut(
            out,
            (a.0 as f32 + o, a.1 as f32),
            (b.0 as f32 + o, b.1 as f32),
            colour,
        );
        draw_line_segment_mut(
            out,
            (a.0 as f32, a.1 as f32 + o),
            (b.0 as f32, b.1 as f32 + o),
            colour,
        );
    }
}

/// 8x8 bitmap text (font8x8), centred at (cx, cy), each font pixel `scale` pixels, on a dark
/// box so it reads on any background.
fn draw_text(out: &mut RgbImage, text: &str, cx: i32, cy: i32, scale: u32, colour: Rgb<u8>) {
    use font8x8::UnicodeFonts;
    let s = scale as i32;
    let w = text.chars().count() as i32 * 8 * s;
    let (x0, y0) = (cx - w / 2, cy - 4 * s);
    draw_filled_rect_mut(
        out,
        Rect::at(x0 - s, y0 - s).of_size((w + 2 * s) as u32, (10 * s) as u32),
        Rgb([0, 0, 0]),
    );
    for (k, ch) in text.chars().enumerate() {
        let Some(glyph) = font8x8::BASIC_FONTS.get(ch) else {
            continue;
        };
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) != 0 {
                    let x = x0 + (k as i32 * 8 + col) * s;
                    let y = y0 + row as i32 * s;
                    draw_filled_rect_mut(out, Rect::at(x, y).of_size(scale, scale), colour);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point2;
    use overcam::aruco::Marker;

    fn marker(id: u32, x0: f64, y0: f64, side: f64) -> Marker {
        Marker {
            id,
            corners: [
                Point2::new(x0, y0),
                Point2::new(x0 + side, y0),
                Point2::new(x0 + side, y0 + side),
                Point2::new(x0, y0 + side),
            ],
            hamming: 0,
            inverted: false,
        }
    }

    #[test]
    fn colours_follow_draw_frame_axes_and_labels_sit_beside_the_marker() {
        let grey =
            DynamicImage::ImageLuma8(image::GrayImage::from_pixel(400, 300, image::Luma([128])));
        let detection = Detection {
            markers: vec![marker(7, 150.0, 120.0, 60.0)],
            rejected: vec![[
                Point2::new(300.0, 200.0),
                Point2::new(340.0, 200.0),
                Point2::new(340.0, 240.0),
                Point2::new(300.0, 240.0),
            ]],
        };
        let model = CameraModel::new(
            overcam::camera::Intrinsics::new(500.0, 500.0, 200.0, 150.0, 0.0).unwrap(),
            overcam::camera::Distortion::none(),
        )
        .unwrap();
        // A marker facing the camera 1 m away, centred on the optical axis.
        let pose = PoseSolution {
            rvec: Vector3::zeros(),
            tvec: Vector3::new(0.0, 0.0, 1.0),
            reprojection_error_px: 0.0,
        };
        let out = draw_detection(&grey, &detection, &|_| Some((&model, 0.2, &pose)));
        // Axes 0.1 m long from (200, 150): x to (250, 150), y down the image to (200, 200)
        // (z points at the camera and projects onto the origin); drawFrameAxes' colours.
        assert_eq!(*out.get_pixel(240, 150), AXES[0]);
        assert_eq!(*out.get_pixel(200, 190), AXES[1]);
        for c in [OUTLINE, CORNER0] {
            assert!(!AXES.contains(&c), "{c:?} is an axis colour");
        }
        assert_eq!(*out.get_pixel(180, 120), OUTLINE, "top edge");
        assert_eq!(*out.get_pixel(150, 120), CORNER0, "corner 0");
        // The id label is to the right of the marker: the marker's centre (where the label
        // used to be) keeps its pixels, and text pixels appear right of x = 210.
        assert_eq!(*out.get_pixel(178, 152), Rgb([128, 128, 128]));
        let text_right = (214..260).any(|x| (140..160).any(|y| *out.get_pixel(x, y) == TEXT));
        assert!(text_right, "no label right of the marker");
        // The legend (top left) shows the rejected colour.
        let legend = (0..40).any(|x| (0..60).any(|y| *out.get_pixel(x, y) == REJECTED));
        assert!(legend, "no legend swatch for rejected candidates");
    }

    #[test]
    fn a_label_at_the_right_edge_goes_left_of_the_marker() {
        let img = RgbImage::new(200, 100);
        let m = marker(12, 160.0, 30.0, 35.0);
        let (x, _) = label_place(&img, &m.corners, "12", 2);
        assert!(x < 160, "label at x = {x}");
        let m = marker(12, 20.0, 30.0, 35.0);
        let (x, _) = label_place(&img, &m.corners, "12", 2);
        assert!(x > 55, "label at x = {x}");
    }
}
