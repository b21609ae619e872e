//! Finding the mirror's circle in an image: the edge where the mirror's picture meets the dark
//! surround, found along rays from a first guess and fitted by least squares with outliers
//! dropped.

use crate::frame::RgbImage;

/// A fitted mirror circle, in image pixels.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CircleFit {
    /// Centre.
    pub centre: [f64; 2],
    /// Radius.
    pub radius: f64,
    /// RMS distance of the kept edge points from the circle.
    pub rms_px: f64,
    /// Edge points kept (rays where the edge lies inside the image).
    pub edges: usize,
}

/// Luma of the pixel nearest `(x, y)`; pixel centres are at whole coordinates, as everywhere
/// in the project (the renderer, blob centroids, the mirror centre).
fn luma(img: &RgbImage, x: f64, y: f64) -> Option<f64> {
    let (x, y) = ((x + 0.5).floor(), (y + 0.5).floor());
    if x < 0.0 || y < 0.0 || x >= f64::from(img.width) || y >= f64::from(img.height) {
        return None;
    }
    let p = img.pixel(x as u32, y as u32);
    Some(0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2]))
}

/// The outermost radius along one ray where the picture rises clearly above the dark level of
/// the ray's outer end; `None` if the ray leaves the image before the mirror ends.
fn edge_on_ray(img: &RgbImage, centre: [f64; 2], angle: f64, max_r: f64) -> Option<[f64; 2]> {
    let (s, c) = angle.sin_cos();
    let at = |r: f64| luma(img, centre[0] + c * r, centre[1] + s * r);
    // Walk in from the far end: the surround must be seen (inside the image) for an edge.
    let outer: Vec<f64> = (0..8).map_while(|i| at(max_r - f64::from(i))).collect();
    if outer.len() < 8 {
        return None;
    }
    let dark = outer.iter().copied().fold(f64::INFINITY, f64::min);
    let mut r = max_r;
    while r > max_r * 0.3 {
        // Three samples in a row above the dark level: not one noisy pixel.
        let bright = (0..3).all(|k| at(r - f64::from(k)).is_some_and(|l| l > dark + 18.0));
        if bright {
            return Some([centre[0] + c * r, centre[1] + s * r]);
        }
        r -= 0.5;
    }
    None
}

/// Least-squares circle through points (Kåsa: linear in centre and `r² - |c|²`).
fn kasa(points: &[[f64; 2]]) -> Option<([f64; 2], f64)> {
    let n = points.len() as f64;
    let (mx, my) = (points.iter().map(|p| p[0]).sum::<f64>() / n, points.iter().map(|p| p[1]).sum::<f64>() / n);
    let (mut suu, mut svv, mut suv, mut suuu, mut svvv, mut suvv, mut svuu) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for p in points {
        let (u, v) = (p[0] - mx, p[1] - my);
        suu += u * u;
        svv += v * v;
        suv += u * v;
        suuu += u * u * u;
        svvv += v * v * v;
        suvv += u * v * v;
        svuu += v * u * u;
    }
    let det = suu * svv - suv * suv;
    if det.abs() < 1e-9 {
        return None;
    }
    let (b1, b2) = (0.5 * (suuu + suvv), 0.5 * (svvv + svuu));
    let uc = (b1 * svv - b2 * suv) / det;
    let vc = (suu * b2 - suv * b1) / det;
    let r = (uc * uc + vc * vc + (suu + svv) / n).sqrt();
    Some(([uc + mx, vc + my], r))
}

/// Fits the mirror circle from `rays` rays out of `guess` (image pixels) searched up to
/// `max_radius` px; needs edges on at least a quarter of the rays.
pub fn fit_mirror_circle(img: &RgbImage, guess: [f64; 2], max_radius: f64, rays: usize) -> Option<CircleFit> {
    let rays = rays.max(12);
    let mut edges: Vec<[f64; 2]> = (0..rays)
        .filter_map(|i| edge_on_ray(img, guess, std::f64::consts::TAU * i as f64 / rays as f64, max_radius))
        .collect();
    if edges.len() < rays / 4 {
        return None;
    }
    // Drop edges far from the circle (a dark object at the mirror's rim) and refit.
    let mut fit = kasa(&edges)?;
    for _ in 0..3 {
        let mut d: Vec<f64> = edges.iter().map(|p| ((p[0] - fit.0[0]).hypot(p[1] - fit.0[1]) - fit.1).abs()).collect();
        let mut sorted = d.clone();
        sorted.sort_by(f64::total_cmp);
        let cut = (3.0 * sorted[sorted.len() / 2]).max(1.0);
        let kept: Vec<[f64; 2]> = edges.iter().zip(&d).filter(|(_, d)| **d <= cut).map(|(p, _)| *p).collect();
        if kept.len() < rays / 4 || kept.len() == edges.len() {
            break;
        }
        edges = kept;
        fit = kasa(&edges)?;
        d.clear();
    }
    let rms = (edges.iter().map(|p| ((p[0] - fit.0[0]).hypot(p[1] - fit.0[1]) - fit.1).powi(2)).sum::<f64>()
        / edges.len() as f64)
        .sqrt();
    Some(CircleFit { centre: fit.0, radius: fit.1, rms_px: rms, edges: edges.len() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drawn_disc_is_found_from_a_poor_guess() {
        let (w, h) = (400u32, 300u32);
        let (cx, cy, r) = (210.3, 148.7, 120.0);
        let mut img = RgbImage::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let d = (f64::from(x) - cx).hypot(f64::from(y) - cy);
                let i = ((y * w + x) * 3) as usize;
                let v = if d <= r { 90 + ((x * 7 + y * 3) % 60) as u8 } else { 4 };
                img.data[i..i + 3].copy_from_slice(&[v / 2, v, v / 3]);
            }
        }
        let fit = fit_mirror_circle(&img, [195.0, 160.0], 150.0, 180).expect("a circle");
        assert!((fit.centre[0] - cx).abs() < 0.3 && (fit.centre[1] - cy).abs() < 0.3, "{fit:?}");
        assert!((fit.radius - r).abs() < 0.6, "{fit:?}");
        assert!(fit.rms_px < 1.0);
    }

    #[test]
    fn a_black_image_has_no_circle() {
        let img = RgbImage::new(200, 200);
        assert_eq!(fit_mirror_circle(&img, [100.0, 100.0], 90.0, 90), None);
    }
}
