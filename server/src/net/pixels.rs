//! Raw pixels of a processed frame for colour sampling (`GetPixels`): the colours the
//! classifier saw, which the JPEG stream only approximates.

use omicam_protocol::pb;

use crate::config::FieldProblem;
use crate::frame::RgbImage;

/// Most pixels one reply carries (192 KiB of RGB).
pub const MAX_PIXELS: u32 = 65_536;

/// The pixels of `rect` (crop pixels, clamped to `view`) of frame `frame_number`, subsampled
/// evenly to at most `max_pixels` (0 = [`MAX_PIXELS`]); problems name the field.
pub fn pixels_of(
    view: &RgbImage,
    frame_number: u64,
    rect: Option<&pb::Rect>,
    max_pixels: u32,
) -> Result<pb::Pixels, Vec<FieldProblem>> {
    let bad = |field: &str, reason: String| vec![FieldProblem { field: field.into(), reason }];
    let Some(r) = rect else { return Err(bad("rect", "expected a rectangle in crop pixels".into())) };
    if r.width == 0 || r.height == 0 {
        return Err(bad("rect", format!("expected a non-empty rectangle, got {}x{}", r.width, r.height)));
    }
    if r.x >= view.width || r.y >= view.height {
        return Err(bad(
            "rect",
            format!("corner ({}, {}) is outside the {}x{} crop", r.x, r.y, view.width, view.height),
        ));
    }
    let (w, h) = (r.width.min(view.width - r.x), r.height.min(view.height - r.y));
    let cap = if max_pixels == 0 { MAX_PIXELS } else { max_pixels.min(MAX_PIXELS) };
    let mut step = ((f64::from(w) * f64::from(h) / f64::from(cap)).sqrt().ceil() as u32).max(1);
    // A thin rectangle needs a larger step than the square-root estimate.
    while u64::from(w.div_ceil(step)) * u64::from(h.div_ceil(step)) > u64::from(cap) {
        step += 1;
    }
    let (columns, rows) = (w.div_ceil(step), h.div_ceil(step));
    let mut rgb = Vec::with_capacity((columns * rows * 3) as usize);
    for y in (r.y..r.y + h).step_by(step as usize) {
        for x in (r.x..r.x + w).step_by(step as usize) {
            rgb.extend_from_slice(&view.pixel(x, y));
        }
    }
    Ok(pb::Pixels {
        frame_number,
        rect: Some(pb::Rect { x: r.x, y: r.y, width: w, height: h }),
        step,
        columns,
        rows,
        rgb,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image() -> RgbImage {
        let mut img = RgbImage::new(50, 40);
        for y in 0..40u32 {
            for x in 0..50u32 {
                let i = ((y * 50 + x) * 3) as usize;
                img.data[i..i + 3].copy_from_slice(&[x as u8, y as u8, 7]);
            }
        }
        img
    }

    #[test]
    fn a_rectangle_comes_back_exact_and_clamped() {
        let p = pixels_of(&image(), 9, Some(&pb::Rect { x: 45, y: 38, width: 10, height: 10 }), 0).unwrap();
        assert_eq!((p.columns, p.rows, p.step, p.frame_number), (5, 2, 1, 9));
        assert_eq!(p.rect, Some(pb::Rect { x: 45, y: 38, width: 5, height: 2 }));
        assert_eq!(&p.rgb[..6], &[45, 38, 7, 46, 38, 7]);
        assert_eq!(p.rgb.len(), 5 * 2 * 3);
    }

    #[test]
    fn a_large_rectangle_is_subsampled_under_the_cap() {
        let p = pixels_of(&image(), 1, Some(&pb::Rect { x: 0, y: 0, width: 50, height: 40 }), 100).unwrap();
        assert!(p.columns * p.rows <= 100, "{}x{}", p.columns, p.rows);
        assert_eq!(p.step, 5);
        assert_eq!(&p.rgb[3..6], &[5, 0, 7], "every step-th pixel");
    }

    #[test]
    fn a_thin_rectangle_keeps_under_the_cap_too() {
        let p = pixels_of(&image(), 1, Some(&pb::Rect { x: 0, y: 5, width: 50, height: 1 }), 10).unwrap();
        assert!(p.columns * p.rows <= 10, "{}x{}", p.columns, p.rows);
    }

    #[test]
    fn bad_rectangles_are_refused_by_field() {
        for rect in [
            None,
            Some(pb::Rect { x: 0, y: 0, width: 0, height: 3 }),
            Some(pb::Rect { x: 50, y: 0, width: 1, height: 1 }),
        ] {
            let e = pixels_of(&image(), 1, rect.as_ref(), 0).unwrap_err();
            assert_eq!(e[0].field, "rect", "{:?}", e);
        }
    }
}
