//! Line points: where each ray from the mirror centre crosses a painted line in the line mask.

use crate::coords;
use crate::frame::{Mask, RgbImage};
use crate::vision::DewarpModel;

/// How observations are taken.
#[derive(Debug, Clone, PartialEq)]
pub struct ObserveConfig {
    /// Rays, evenly spaced; ray 0 points straight ahead.
    pub rays: usize,
    /// Mirror centre in mask pixels.
    pub centre_px: [f64; 2],
    /// Rays start here (the robot mask's edge), pixels.
    pub start_px: f64,
    /// Rays end here (the mirror's edge), pixels.
    pub end_px: f64,
    /// Points farther than this are dropped: the mirror model is least reliable far out.
    pub max_distance_cm: f64,
    /// Pixel radius to ground distance.
    pub dewarp: DewarpModel,
    /// Runs longer than this along the ray (cm on the floor) are not lines but white robots,
    /// walls or glare: a 2 cm line crossed at 20 degrees is 6 cm long.
    pub max_run_cm: f64,
}

/// One line crossing, robot-relative.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinePoint {
    /// Ray index.
    pub ray: usize,
    /// Robot-relative position, cm (+x ahead, +y left).
    pub xy_cm: [f64; 2],
    /// Pixel radius of the crossing's centre.
    pub radius_px: f64,
}

/// The pixels each ray crosses, precomputed for one mask size: observing is then a walk over
/// mask bytes (0.75 ms -> 0.1 ms for 64 rays on a 791x711 crop).
#[derive(Debug, Clone)]
pub struct RayTable {
    size: [u32; 2],
    /// Per ray: (pixel index, radius) of successive distinct pixels.
    rays: Vec<Vec<(u32, f32)>>,
}

impl RayTable {
    /// Samples every ray of `cfg` at half-pixel steps over a `width` x `height` mask.
    pub fn new(cfg: &ObserveConfig, width: u32, height: u32) -> Self {
        let (w, h) = (i64::from(width), i64::from(height));
        let step = 0.5;
        let rays = (0..cfg.rays)
            .map(|ray| {
                let bearing = std::f64::consts::TAU * ray as f64 / cfg.rays as f64;
                let (dx, dy) = coords::image_from_robot_direction(bearing.cos(), bearing.sin(), 1.0);
                let mut out: Vec<(u32, f32)> = Vec::new();
                let mut r = cfg.start_px;
                while r <= cfg.end_px {
                    let (x, y) =
                        ((cfg.centre_px[0] + dx * r).round() as i64, (cfg.centre_px[1] + dy * r).round() as i64);
                    if x >= 0 && y >= 0 && x < w && y < h {
                        let idx = (y * w + x) as u32;
                        if out.last().is_none_or(|&(i, _)| i != idx) {
                            out.push((idx, r as f32));
                        }
                    }
                    r += step;
                }
                out
            })
            .collect();
        RayTable { size: [width, height], rays }
    }

    /// Rays in the table.
    pub fn len(&self) -> usize {
        self.rays.len()
    }

    /// Whether the table has no rays.
    pub fn is_empty(&self) -> bool {
        self.rays.is_empty()
    }

    /// The (pixel index, radius px) samples of one ray, outward.
    pub fn samples(&self, ray: usize) -> &[(u32, f32)] {
        &self.rays[ray]
    }

    /// Line crossings in `mask` (which must be this table's size), as [`observe`] finds them.
    ///
    /// With `green` (the view and a test of the carpet's colour), a crossing counts only if there
    /// is carpet within [`GREEN_REACH`] pixels past the edge beyond both ends of its run (NUbots'
    /// green-white-green test): the edge of a white robot or wall has no carpet behind it.
    pub fn observe(
        &self,
        mask: &Mask,
        cfg: &ObserveConfig,
        green: Option<(&RgbImage, &IsFloor<'_>)>,
    ) -> Option<Vec<LinePoint>> {
        if [mask.width, mask.height] != self.size {
            return None;
        }
        let green = green.filter(|(v, _)| [v.width, v.height] == self.size);
        let mut out = Vec::new();
        for (ray, samples) in self.rays.iter().enumerate() {
            let bearing = std::f64::consts::TAU * ray as f64 / cfg.rays as f64;
            let (f, l) = (bearing.cos(), bearing.sin());
            let is_green = |k: Option<usize>| match (green, k.and_then(|k| samples.get(k))) {
                (None, _) => true,
                (Some((view, is_floor)), Some(&(idx, _))) => {
                    let i = idx as usize * 3;
                    is_floor([view.data[i], view.data[i + 1], view.data[i + 2]])
                }
                (Some(_), None) => false,
            };
            let mut run: Option<usize> = None;
            for k in 0..=samples.len() {
                let on = samples.get(k).is_some_and(|&(idx, _)| mask.data[idx as usize] != 0);
                match (on, run) {
                    (true, None) => run = Some(k),
                    (false, Some(k0)) => {
                        run = None;
                        let (r0, r1) = (samples[k0].1, samples[k - 1].1);
                        let mid = 0.5 * f64::from(r0 + r1);
                        let d = cfg.dewarp.distance_cm(mid);
                        let run_cm =
                            cfg.dewarp.distance_cm(f64::from(r1) + 0.5) - cfg.dewarp.distance_cm(f64::from(r0) - 0.5);
                        // A JPEG's subsampled chroma and a soft lens blend the line into the
                        // carpet for a few pixels: the carpet is looked for a little way out.
                        // Looked at last: most runs a ray crosses fail the cheap tests first.
                        let reach = GREEN_GAP..GREEN_GAP + GREEN_REACH;
                        if d.is_finite()
                            && d > 0.0
                            && d <= cfg.max_distance_cm
                            && run_cm <= cfg.max_run_cm
                            && reach.clone().any(|g| is_green(k0.checked_sub(g)))
                            && reach.clone().any(|g| is_green(Some(k - 1 + g)))
                        {
                            out.push(LinePoint { ray, xy_cm: [f * d, l * d], radius_px: mid });
                        }
                    }
                    _ => {}
                }
            }
        }
        Some(out)
    }
}

/// A test of whether a pixel is carpet.
pub type IsFloor<'a> = dyn Fn([u8; 3]) -> bool + 'a;

/// Pixels beyond a line's run where the green-white-green test starts looking for carpet (past
/// the anti-aliased edge).
const GREEN_GAP: usize = 2;

/// How many pixels from there it looks: a JPEG's 4:2:0 chroma spreads a white line's greyness
/// two to four pixels into the carpet, and a white robot's body is far wider than this.
const GREEN_REACH: usize = 4;

/// Every line crossing along every ray (the centre of each run of line pixels, not only the
/// first), dewarped to the floor.
pub fn observe(mask: &Mask, cfg: &ObserveConfig) -> Vec<LinePoint> {
    let mut out = Vec::new();
    let (w, h) = (mask.width as i64, mask.height as i64);
    let at = |x: f64, y: f64| {
        let (xi, yi) = (x.round() as i64, y.round() as i64);
        xi >= 0 && yi >= 0 && xi < w && yi < h && mask.data[(yi * w + xi) as usize] != 0
    };
    let step = 0.5;
    for ray in 0..cfg.rays {
        let bearing = std::f64::consts::TAU * ray as f64 / cfg.rays as f64;
        let (f, l) = (bearing.cos(), bearing.sin());
        let (dx, dy) = coords::image_from_robot_direction(f, l, 1.0);
        let mut run_start: Option<f64> = None;
        let mut r = cfg.start_px;
        while r <= cfg.end_px + step {
            let inside = r <= cfg.end_px && at(cfg.centre_px[0] + dx * r, cfg.centre_px[1] + dy * r);
            match (inside, run_start) {
                (true, None) => run_start = Some(r),
                (false, Some(r0)) => {
                    let mid = 0.5 * (r0 + r - step);
                    let d = cfg.dewarp.distance_cm(mid);
                    let run_cm = cfg.dewarp.distance_cm(r - step + 0.5) - cfg.dewarp.distance_cm(r0 - 0.5);
                    if d.is_finite() && d > 0.0 && d <= cfg.max_distance_cm && run_cm <= cfg.max_run_cm {
                        out.push(LinePoint { ray, xy_cm: [f * d, l * d], radius_px: mid });
                    }
                    run_start = None;
                }
                _ => {}
            }
            r += step;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 16 rays over a 201 px frame centred at (100, 100), one pixel per centimetre.
    fn one_px_per_cm() -> ObserveConfig {
        ObserveConfig {
            rays: 16,
            centre_px: [100.0, 100.0],
            start_px: 10.0,
            end_px: 95.0,
            max_distance_cm: 1e9,
            dewarp: DewarpModel::Polynomial { coefficients: vec![0.0, 1.0] },
            max_run_cm: 20.0,
        }
    }

    #[test]
    fn every_crossing_is_found_and_the_table_agrees_with_the_direct_walk() {
        // Two rings of "line" around the centre: every ray crosses both.
        let (w, h) = (201u32, 201u32);
        let mut mask = Mask::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let r = (f64::from(x) - 100.0).hypot(f64::from(y) - 100.0);
                if (40.0..=50.0).contains(&r) || (70.0..=72.0).contains(&r) {
                    mask.data[(y * w + x) as usize] = 255;
                }
            }
        }
        let cfg = one_px_per_cm();
        let direct = observe(&mask, &cfg);
        assert_eq!(direct.len(), 32);
        for p in &direct {
            let d = p.xy_cm[0].hypot(p.xy_cm[1]);
            assert!((d - 45.0).abs() < 1.0 || (d - 71.0).abs() < 1.0, "{d}");
        }
        let table = RayTable::new(&cfg, w, h).observe(&mask, &cfg, None).unwrap();
        assert_eq!(table.len(), direct.len());
        for (a, b) in table.iter().zip(&direct) {
            assert_eq!(a.ray, b.ray);
            assert!((a.radius_px - b.radius_px).abs() < 0.6, "{a:?} vs {b:?}");
        }
        assert!(RayTable::new(&cfg, 10, 10).observe(&mask, &cfg, None).is_none());
        // The 11 cm wide inner ring is no line (a white robot's width): dropped; the 3 cm one stays.
        let narrow = ObserveConfig { max_run_cm: 6.0, ..cfg.clone() };
        let kept = observe(&mask, &narrow);
        assert_eq!(kept.len(), 16);
        assert!(kept.iter().all(|p| (p.xy_cm[0].hypot(p.xy_cm[1]) - 71.0).abs() < 1.0));
        assert_eq!(RayTable::new(&narrow, w, h).observe(&mask, &narrow, None).unwrap().len(), 16);
        // Green-white-green: carpet outside the outer ring only, so only the inner ring (carpet
        // on both sides) survives.
        let mut view = RgbImage::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let r = (f64::from(x) - 100.0).hypot(f64::from(y) - 100.0);
                let i = ((y * w + x) * 3) as usize;
                let px = if r < 60.0 { [38, 135, 62] } else { [200, 200, 200] };
                view.data[i..i + 3].copy_from_slice(&px);
            }
        }
        let floor = super::super::FloorTable::new(&super::super::ObstacleConfig::default());
        let gwg = RayTable::new(&cfg, w, h).observe(&mask, &cfg, Some((&view, &|p| floor.contains(p)))).unwrap();
        assert_eq!(gwg.len(), 16);
        assert!(gwg.iter().all(|p| (p.xy_cm[0].hypot(p.xy_cm[1]) - 45.0).abs() < 1.0));
    }

    #[test]
    fn a_line_blended_into_the_carpet_still_counts_and_a_white_body_does_not() {
        // A 3 px line at 70-72 px, each side blended to grey for 3 px (a JPEG's chroma), carpet
        // beyond; then the same line against a grey body 20 px deep (a white robot).
        let (w, h) = (201u32, 201u32);
        let cfg = one_px_per_cm();
        let floor = super::super::FloorTable::new(&super::super::ObstacleConfig::default());
        let found = |body_px: f64| {
            let mut mask = Mask::new(w, h);
            let mut view = RgbImage::new(w, h);
            for y in 0..h {
                for x in 0..w {
                    let r = (f64::from(x) - 100.0).hypot(f64::from(y) - 100.0);
                    let k = (y * w + x) as usize;
                    if (70.0..=72.0).contains(&r) {
                        mask.data[k] = 255;
                    }
                    let grey = (67.0..70.0).contains(&r) || (72.0..72.0 + body_px).contains(&r);
                    let px = if (70.0..=72.0).contains(&r) || grey { [170, 175, 170] } else { [38, 135, 62] };
                    view.data[k * 3..k * 3 + 3].copy_from_slice(&px);
                }
            }
            RayTable::new(&cfg, w, h).observe(&mask, &cfg, Some((&view, &|p| floor.contains(p)))).map_or(0, |v| v.len())
        };
        assert_eq!(found(3.0), 16, "carpet within reach past the blend on both sides");
        assert_eq!(found(20.0), 0, "no carpet behind a white body");
    }
}
