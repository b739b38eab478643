//! Annotated images for `--annotate`: marker outlines, ids, corner 0, and pose axes.

use image::{DynamicImage, Rgb, RgbImage};
use imageproc::drawing::{draw_filled_rect_mut, draw_hollow_circle_mut, draw_line_segment_mut};
use imageproc::rect::Rect;
use nalgebra::Vector3;
use overcam::aruco::Detection;
use overcam::camera::{project_points, CameraModel};
use overcam::pose::PoseSolution;

const OUTLINE: Rgb<u8> = Rgb([0, 255, 0]);
const CORNER0: Rgb<u8> = Rgb([255, 0, 0]);
const TEXT: Rgb<u8> = Rgb([255, 255, 0]);
const REJECTED: Rgb<u8> = Rgb([160, 0, 160]);
const AXES: [Rgb<u8>; 3] = [Rgb([255, 0, 0]), Rgb([0, 255, 0]), Rgb([0, 96, 255])];

/// The image in colour with every marker drawn; `pose_of(i)` gives marker i's camera, side
/// (metres) and pose when it has one, for its axes (x red, y green, z blue, half a side long).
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
        }
        let cx = m.corners.iter().map(|p| p.x).sum::<f64>() / 4.0;
        let cy = m.corners.iter().map(|p| p.y).sum::<f64>() / 4.0;
        draw_text(
            &mut out,
            &m.id.to_string(),
            cx as i32,
            cy as i32,
            scale as u32 * 2,
            TEXT,
        );
    }
    out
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
