//! Obstacles from free floor: along each ray, how far the floor (carpet, lines, the ball) runs
//! before something else begins, compared with how far it would run on an empty field at the
//! current pose (to the board wall or a goal). Rays cut short by much more than the rest are
//! clustered into obstacles with a bearing, distance and width.
//!
//! This is the 2020 system's suspicious-ray idea done as intended: its cut-off was 1.5 x IQR
//! instead of Q3 + 1.5 x IQR and its quartile indices were off by one. Here quartiles are
//! interpolated ([`quartiles`]) over the rays that roughly reach the empty-field floor, the
//! cut-off is Q3 + 1.5 IQR of those with a floor in centimetres, and
//! dark robots (not carpet), white robots (a "line" far too long to be one) and hands all cut the
//! floor short the same way, so no separate blob stage is needed.

use super::observe::{ObserveConfig, RayTable};
use crate::coords::{Pose, bearing_deg};
use crate::field::FieldModel;
use crate::frame::{Mask, RgbImage};
use crate::vision::ColourSpace;

/// How the floor is told apart and obstacles are kept.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleConfig {
    /// HSV box (deg, %, %) of the carpet.
    pub floor_hsv_min: [f64; 3],
    /// Upper corner of that box.
    pub floor_hsv_max: [f64; 3],
    /// Non-floor must run this far along the ray (cm on the floor) to end the floor: thinner
    /// is a mark or a shadow line, not something standing there.
    pub min_run_cm: f64,
    /// A ray cut short by less than this (cm) is never suspicious.
    pub min_shortfall_cm: f64,
    /// Fewest adjacent suspicious rays that make an obstacle.
    pub min_rays: usize,
    /// Adjacent suspicious rays whose floor ends differ by more than this (cm) are two obstacles.
    pub split_cm: f64,
    /// Most obstacles reported, nearest first.
    pub max_obstacles: usize,
}

impl Default for ObstacleConfig {
    fn default() -> Self {
        ObstacleConfig {
            floor_hsv_min: [70.0, 25.0, 8.0],
            floor_hsv_max: [180.0, 100.0, 100.0],
            min_run_cm: 5.0,
            min_shortfall_cm: 12.0,
            min_rays: 2,
            split_cm: 20.0,
            max_obstacles: 8,
        }
    }
}

impl ObstacleConfig {
    /// Whether a pixel is carpet, by the HSV box (the definition [`FloorTable`] tabulates).
    pub fn is_floor(&self, rgb: [u8; 3]) -> bool {
        let [h, s, v] = ColourSpace::Hsv.from_rgb(rgb);
        (0..3).all(|k| [h, s, v][k] >= self.floor_hsv_min[k] && [h, s, v][k] <= self.floor_hsv_max[k])
    }
}

/// The carpet test as a bit per cell of a 6-bit-per-channel RGB cube (32 KiB, evaluated at each
/// cell's centre): the obstacle walk tests tens of thousands of pixels a frame, and an HSV
/// conversion per pixel made it cost more than the pose solve.
#[derive(Debug, Clone)]
pub struct FloorTable {
    bits: Vec<u64>,
}

impl FloorTable {
    /// Tabulates `cfg`'s carpet colour.
    pub fn new(cfg: &ObstacleConfig) -> Self {
        let mut bits = vec![0u64; (1 << 18) / 64];
        for idx in 0..1usize << 18 {
            let centre = |shift: usize| (((idx >> shift) & 63) as u8) << 2 | 2;
            if cfg.is_floor([centre(12), centre(6), centre(0)]) {
                bits[idx >> 6] |= 1 << (idx & 63);
            }
        }
        FloorTable { bits }
    }

    /// Whether a pixel is carpet.
    #[inline]
    pub fn contains(&self, rgb: [u8; 3]) -> bool {
        let idx = usize::from(rgb[0] >> 2) << 12 | usize::from(rgb[1] >> 2) << 6 | usize::from(rgb[2] >> 2);
        self.bits[idx >> 6] >> (idx & 63) & 1 == 1
    }
}

/// One ray's free floor: observed in the image and expected on an empty field.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FreeRay {
    /// Robot-relative bearing, degrees counter-clockwise from ahead.
    pub bearing_deg: f64,
    /// Floor seen before something else, cm (capped at the usable range).
    pub observed_cm: f64,
    /// Floor an empty field would show at the pose, cm (same cap).
    pub expected_cm: f64,
    /// Cut short beyond the cut-off.
    pub suspicious: bool,
}

/// An obstacle on the floor.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Obstacle {
    /// Bearing of its middle, degrees.
    pub bearing_deg: f64,
    /// Distance to its near face, cm.
    pub distance_cm: f64,
    /// Width across the view, cm.
    pub width_cm: f64,
    /// Its centre, robot-relative (near face plus half the width), cm.
    pub robot_xy_cm: [f64; 2],
    /// The same on the field.
    pub field_xy_cm: [f64; 2],
    /// Rays it covers.
    pub rays: usize,
}

/// First and third quartile with linear interpolation between order statistics.
pub fn quartiles(values: &[f64]) -> Option<(f64, f64)> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let pos = p * (v.len() - 1) as f64;
        let (i, frac) = (pos.floor() as usize, pos.fract());
        v[i] + (v[(i + 1).min(v.len() - 1)] - v[i]) * frac
    };
    Some((q(0.25), q(0.75)))
}

/// Floor seen along each ray of `table`: where the first run of non-floor pixels (or of "line"
/// longer than `observe.max_run_cm`, a white robot) begins. Pixels of `floor_masks` (the ball)
/// count as floor. Capped at `observe.max_distance_cm` and the mirror's edge.
pub fn free_floor(
    view: &RgbImage,
    line: Option<&Mask>,
    floor_masks: &[&Mask],
    table: &RayTable,
    observe: &ObserveConfig,
    cfg: &ObstacleConfig,
    floor: &FloorTable,
) -> Vec<f64> {
    let cap = observe.max_distance_cm.min(observe.dewarp.distance_cm(observe.end_px));
    let size_ok = |m: &Mask| m.width == view.width && m.height == view.height;
    let line = line.filter(|m| size_ok(m));
    let floor_masks: Vec<&Mask> = floor_masks.iter().copied().filter(|m| size_ok(m)).collect();
    (0..table.len())
        .map(|ray| {
            let mut other: Option<f32> = None;
            let mut line_start: Option<f32> = None;
            for &(idx, r) in table.samples(ray) {
                let i = idx as usize;
                if floor_masks.iter().any(|m| m.data[i] != 0) {
                    other = None;
                    line_start = None;
                    continue;
                }
                if line.is_some_and(|m| m.data[i] != 0) {
                    other = None;
                    let r0 = *line_start.get_or_insert(r);
                    let run = observe.dewarp.distance_cm(f64::from(r)) - observe.dewarp.distance_cm(f64::from(r0));
                    if run > observe.max_run_cm {
                        return observe.dewarp.distance_cm(f64::from(r0)).min(cap);
                    }
                    continue;
                }
                line_start = None;
                let px = [view.data[i * 3], view.data[i * 3 + 1], view.data[i * 3 + 2]];
                if floor.contains(px) {
                    other = None;
                    continue;
                }
                let r0 = *other.get_or_insert(r);
                let start = observe.dewarp.distance_cm(f64::from(r0));
                if observe.dewarp.distance_cm(f64::from(r)) - start >= cfg.min_run_cm {
                    return start.min(cap);
                }
            }
            // Something at the mirror's edge still ends the floor.
            other.map_or(cap, |r0| observe.dewarp.distance_cm(f64::from(r0)).min(cap))
        })
        .collect()
}

/// Floor an empty field shows from `pose` along robot bearing `bearing_deg`: up to the board
/// wall or a goal's box, whichever comes first.
pub fn expected_floor(field: &FieldModel, pose: Pose, bearing_deg: f64) -> f64 {
    let dir = (pose.heading_deg + bearing_deg).to_radians();
    let (dy, dx) = dir.sin_cos();
    let (px, py) = (pose.x_cm, pose.y_cm);
    let [hx, hy] = field.half_board();
    let exit = |p: f64, d: f64, h: f64| {
        if d > 1e-12 {
            (h - p) / d
        } else if d < -1e-12 {
            (-h - p) / d
        } else {
            f64::INFINITY
        }
    };
    let mut t = exit(px, dx, hx).min(exit(py, dy, hy)).max(0.0);
    for g in &field.goals {
        let x_far = g.mouth_x_cm + g.outward() * (g.depth_cm + g.wall_cm);
        let (x0, x1) = (g.mouth_x_cm.min(x_far), g.mouth_x_cm.max(x_far));
        let half = g.width_cm / 2.0 + g.wall_cm;
        if let Some(entry) = slab_entry([px, py], [dx, dy], [x0, -half], [x1, half]) {
            t = t.min(entry);
        }
    }
    t
}

/// Distance along a ray to where it enters an axis-aligned box (0 if it starts inside).
fn slab_entry(p: [f64; 2], d: [f64; 2], lo: [f64; 2], hi: [f64; 2]) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..2 {
        if d[k].abs() < 1e-12 {
            if p[k] < lo[k] || p[k] > hi[k] {
                return None;
            }
        } else {
            let (a, b) = ((lo[k] - p[k]) / d[k], (hi[k] - p[k]) / d[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    (t0 <= t1).then_some(t0)
}

/// Compares observed and expected floor per ray and clusters the suspicious rays.
pub fn detect(
    observed: &[f64],
    field: &FieldModel,
    pose: Pose,
    cap_cm: f64,
    cfg: &ObstacleConfig,
) -> (Vec<FreeRay>, Vec<Obstacle>) {
    let n = observed.len();
    let step = 360.0 / n.max(1) as f64;
    let mut rays: Vec<FreeRay> = observed
        .iter()
        .enumerate()
        .map(|(i, &o)| {
            let bearing = i as f64 * step;
            let bearing = if bearing > 180.0 { bearing - 360.0 } else { bearing };
            FreeRay {
                bearing_deg: bearing,
                observed_cm: o,
                expected_cm: expected_floor(field, pose, bearing).min(cap_cm),
                suspicious: false,
            }
        })
        .collect();
    let shortfall: Vec<f64> = rays.iter().map(|r| r.expected_cm - r.observed_cm).collect();
    // The quartiles describe the rays that reach about where they should (their spread is pose
    // and mirror error); taken over every ray, a hand covering a third of the view would raise
    // the cut-off above every obstacle.
    let clear: Vec<f64> = shortfall.iter().copied().filter(|s| s.abs() < cfg.min_shortfall_cm).collect();
    let cutoff =
        quartiles(&clear).map_or(cfg.min_shortfall_cm, |(q1, q3)| q3 + 1.5 * (q3 - q1)).max(cfg.min_shortfall_cm);
    for (r, s) in rays.iter_mut().zip(&shortfall) {
        r.suspicious = *s > cutoff;
    }
    // Runs of suspicious rays around the circle, starting after a clear ray so none is split
    // across the wrap.
    let Some(first_clear) = rays.iter().position(|r| !r.suspicious) else {
        return (rays, Vec::new());
    };
    let mut clusters: Vec<Vec<usize>> = Vec::new();
    let mut current: Vec<usize> = Vec::new();
    for k in 1..=n {
        let i = (first_clear + k) % n;
        let continues =
            current.last().is_some_and(|&j| (rays[j].observed_cm - rays[i].observed_cm).abs() <= cfg.split_cm);
        if rays[i].suspicious && (current.is_empty() || continues) {
            current.push(i);
            continue;
        }
        if !current.is_empty() {
            clusters.push(std::mem::take(&mut current));
        }
        if rays[i].suspicious {
            current.push(i);
        }
    }
    if !current.is_empty() {
        clusters.push(current);
    }
    let mut obstacles: Vec<Obstacle> = clusters
        .into_iter()
        .filter(|c| c.len() >= cfg.min_rays)
        .map(|c| {
            let near = c.iter().map(|&i| rays[i].observed_cm).fold(f64::INFINITY, f64::min);
            let (mut sx, mut sy) = (0.0, 0.0);
            for &i in &c {
                let (s, co) = rays[i].bearing_deg.to_radians().sin_cos();
                sx += co;
                sy += s;
            }
            let bearing = bearing_deg(sx, sy);
            let span = (c.len() as f64 * step).to_radians();
            let width = 2.0 * near * (span / 2.0).tan();
            let centre = near + width / 2.0;
            let (s, co) = bearing.to_radians().sin_cos();
            let robot_xy = [co * centre, s * centre];
            Obstacle {
                bearing_deg: bearing,
                distance_cm: near,
                width_cm: width,
                robot_xy_cm: robot_xy,
                field_xy_cm: pose.field_from_robot(robot_xy),
                rays: c.len(),
            }
        })
        .collect();
    obstacles.sort_by(|a, b| a.distance_cm.total_cmp(&b.distance_cm));
    obstacles.truncate(cfg.max_obstacles);
    (rays, obstacles)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_floor_table_agrees_with_the_hsv_box_away_from_its_edges() {
        let cfg = ObstacleConfig::default();
        let table = FloorTable::new(&cfg);
        let (mut agree, mut total) = (0, 0);
        for r in (0..=255u8).step_by(5) {
            for g in (0..=255u8).step_by(5) {
                for b in (0..=255u8).step_by(5) {
                    total += 1;
                    agree += usize::from(table.contains([r, g, b]) == cfg.is_floor([r, g, b]));
                }
            }
        }
        // Cells straddling the box's faces may differ; they are a thin shell of the cube.
        assert!(agree as f64 >= 0.97 * total as f64, "{agree} of {total}");
        assert!(table.contains([38, 135, 62]) && !table.contains([200, 200, 205]) && !table.contains([30, 30, 36]));
        assert!(!table.contains([120, 40, 40]) && !table.contains([236, 236, 230]));
    }

    #[test]
    fn quartiles_interpolate_like_the_textbook() {
        // numpy.percentile([1..8], [25, 75]) = 2.75, 6.25.
        let v: Vec<f64> = (1..=8).map(f64::from).collect();
        assert_eq!(quartiles(&v), Some((2.75, 6.25)));
        assert_eq!(quartiles(&[5.0]), Some((5.0, 5.0)));
        assert_eq!(quartiles(&[]), None);
    }

    #[test]
    fn expected_floor_reaches_the_walls_and_stops_at_goals() {
        let field = FieldModel::preset("international").unwrap();
        let [hx, hy] = field.half_board();
        let centre = Pose::default();
        assert!((expected_floor(&field, centre, 90.0) - hy).abs() < 1e-9);
        // Straight at the blue goal (+x): its mouth, not the wall behind it.
        let goal = field.goals.iter().find(|g| g.mouth_x_cm > 0.0).unwrap();
        assert!((expected_floor(&field, centre, 0.0) - goal.mouth_x_cm).abs() < 1e-9);
        // Facing +y, bearing 180 looks along -y.
        let p = Pose { x_cm: 10.0, y_cm: 20.0, heading_deg: 90.0 };
        assert!((expected_floor(&field, p, 180.0) - (hy + 20.0)).abs() < 1e-9);
        assert!(expected_floor(&field, p, 45.0) < hx);
    }

    #[test]
    fn a_cluster_of_short_rays_is_one_obstacle_at_its_bearing() {
        let field = FieldModel::preset("international").unwrap();
        let pose = Pose::default();
        let cap = 150.0;
        let n = 72;
        let mut observed: Vec<f64> =
            (0..n).map(|i| expected_floor(&field, pose, f64::from(i) * 5.0).min(cap)).collect();
        // Rays 10-13 (50-65 degrees) stop at 40 cm; ray 40 alone at 30 cm (noise, one ray).
        for o in &mut observed[10..=13] {
            *o = 40.0;
        }
        observed[40] = 30.0;
        let (rays, obstacles) = detect(&observed, &field, pose, cap, &ObstacleConfig::default());
        assert_eq!(rays.iter().filter(|r| r.suspicious).count(), 5);
        assert_eq!(obstacles.len(), 1, "{obstacles:?}");
        let o = obstacles[0];
        assert_eq!(o.rays, 4);
        assert!((o.bearing_deg - 57.5).abs() < 1e-6 && (o.distance_cm - 40.0).abs() < 1e-9);
        assert!(o.width_cm > 10.0 && o.width_cm < 16.0, "{}", o.width_cm);
        // Wrapping around ray 0 stays one cluster.
        let mut wrap = observed.clone();
        wrap[10..=13]
            .iter_mut()
            .enumerate()
            .for_each(|(k, o)| *o = expected_floor(&field, pose, 50.0 + 5.0 * k as f64).min(cap));
        wrap[70] = 60.0;
        wrap[71] = 60.0;
        wrap[0] = 60.0;
        let (_, obstacles) = detect(&wrap, &field, pose, cap, &ObstacleConfig::default());
        assert_eq!(obstacles.len(), 1);
        assert!(obstacles[0].bearing_deg.abs() < 5.1 && obstacles[0].rays == 3, "{obstacles:?}");
    }
}
