//! `/omicam/track`: every frame's pose, detections and obstacles as columns of integers, about a
//! second of frames per message, so a 45-minute game's poses and detections fit in a few MB.
//!
//! A whole `/omicam/frame` is ~600 bytes of floats and strings that zstd barely shrinks (a
//! chunk a second holds too little to learn from). Here each figure is rounded to a step finer
//! than anything the robot measures (0.1 mm, 0.01°, 0.01 px), smooth ones are stored as the
//! change from the frame before, and the columns compress to a few bytes a frame. Reading a
//! batch back gives each frame as a `pb::Frame` and its input, equal to the originals to within
//! half a step; the localiser's evidence (line points, rays, the optimiser's path) is not kept.

use omicam_protocol::pb;

/// A frame and its input, as one row of the track.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrackRow {
    /// The frame's result, without evidence.
    pub frame: pb::Frame,
    /// The rest of its input.
    pub input: pb::FrameInputRecord,
}

/// How one column is kept: its name, step, whether it is delta-coded (`keyed`: against the
/// previous row with the same key), and how a row gives and takes its value.
struct Spec<T> {
    name: &'static str,
    scale: f64,
    delta: bool,
    keyed: bool,
    get: fn(&T) -> f64,
    set: fn(&mut T, f64),
}

/// Which optional parts a row has.
mod has {
    pub const LOCALISATION: i64 = 1;
    pub const POSE: i64 = 1 << 1;
    pub const FIX: i64 = 1 << 2;
    pub const ESTIMATE: i64 = 1 << 3;
    pub const ODOMETRY: i64 = 1 << 4;
    pub const IMU: i64 = 1 << 5;
    pub const PLACED: i64 = 1 << 6;
    pub const REPEAT: i64 = 1 << 7;
    pub const IMAGE: i64 = 1 << 8;
    pub const RELOCALISE: i64 = 1 << 9;
    pub const CROP: i64 = 1 << 10;
    pub const STATS: i64 = 1 << 11;
}

/// A row's localisation, or an empty one: read per column per row, so never cloned.
fn loc(r: &TrackRow) -> &pb::Localisation {
    static NONE: std::sync::OnceLock<pb::Localisation> = std::sync::OnceLock::new();
    r.frame.localisation.as_ref().unwrap_or_else(|| NONE.get_or_init(pb::Localisation::default))
}

fn loc_mut(r: &mut TrackRow) -> &mut pb::Localisation {
    r.frame.localisation.get_or_insert_default()
}

fn pose_of(p: Option<&pb::Pose>, i: usize) -> f64 {
    p.map_or(0.0, |p| f64::from([p.x_cm, p.y_cm, p.heading_deg][i]))
}

fn set_pose(p: &mut Option<pb::Pose>, i: usize, v: f64) {
    let p = p.get_or_insert_default();
    *[&mut p.x_cm, &mut p.y_cm, &mut p.heading_deg][i] = v as f32;
}

/// The fix or the prediction.
#[derive(Clone, Copy)]
enum Which {
    Fix,
    Estimate,
}

/// Axis `i` of the fix or prediction less the fused pose's (both 0 where absent).
fn rel(r: &TrackRow, which: Which, i: usize) -> f64 {
    let l = r.frame.localisation.as_ref();
    let other = l.and_then(|l| match which {
        Which::Fix => l.fix.as_ref(),
        Which::Estimate => l.estimate.as_ref(),
    });
    pose_of(other, i) - pose_of(l.and_then(|l| l.pose.as_ref()), i)
}

/// Sets axis `i` of the fix or prediction from its difference to the pose (decoded before it).
fn set_rel(w: &mut TrackRow, which: Which, i: usize, v: f64) {
    let l = loc_mut(w);
    let base = pose_of(l.pose.as_ref(), i);
    let p = match which {
        Which::Fix => &mut l.fix,
        Which::Estimate => &mut l.estimate,
    };
    set_pose(p, i, base + v);
}

/// The frame columns; `flags` first, so a reader knows what each row has.
fn frame_specs() -> Vec<Spec<TrackRow>> {
    macro_rules! col {
        ($name:literal, $scale:expr, $delta:expr, |$r:ident| $get:expr, |$w:ident, $v:ident| $set:expr) => {
            Spec {
                name: $name,
                scale: $scale,
                delta: $delta,
                keyed: false,
                get: |$r: &TrackRow| $get,
                set: |$w: &mut TrackRow, $v: f64| $set,
            }
        };
    }
    vec![
        col!("frame_number", 1.0, true, |r| r.frame.frame_number as f64, |w, v| w.frame.frame_number = v as u64),
        col!("capture_us", 1.0, true, |r| r.frame.capture_timestamp_us as f64, |w, v| {
            w.frame.capture_timestamp_us = v as u64
        }),
        col!("config_generation", 1.0, true, |r| r.frame.config_generation as f64, |w, v| {
            w.frame.config_generation = v as u64
        }),
        col!("status", 1.0, false, |r| f64::from(loc(r).status), |w, v| loc_mut(w).status = v as i32),
        col!("x_cm", 0.01, true, |r| pose_of(loc(r).pose.as_ref(), 0), |w, v| set_pose(&mut loc_mut(w).pose, 0, v)),
        col!("y_cm", 0.01, true, |r| pose_of(loc(r).pose.as_ref(), 1), |w, v| set_pose(&mut loc_mut(w).pose, 1, v)),
        col!("heading_deg", 0.01, true, |r| pose_of(loc(r).pose.as_ref(), 2), |w, v| {
            set_pose(&mut loc_mut(w).pose, 2, v)
        }),
        col!("sigma_x_cm", 0.01, false, |r| f64::from(loc(r).sigma_x_cm), |w, v| loc_mut(w).sigma_x_cm = v as f32),
        col!("sigma_y_cm", 0.01, false, |r| f64::from(loc(r).sigma_y_cm), |w, v| loc_mut(w).sigma_y_cm = v as f32),
        col!("sigma_heading_deg", 0.01, false, |r| f64::from(loc(r).sigma_heading_deg), |w, v| {
            loc_mut(w).sigma_heading_deg = v as f32
        }),
        col!("cov_xy_cm2", 0.01, false, |r| f64::from(loc(r).cov_xy_cm2), |w, v| loc_mut(w).cov_xy_cm2 = v as f32),
        col!("cost", 1e-4, false, |r| f64::from(loc(r).cost), |w, v| loc_mut(w).cost = v as f32),
        col!("inliers", 1.0, false, |r| f64::from(loc(r).inliers), |w, v| loc_mut(w).inliers = v as u32),
        col!("points", 1.0, false, |r| f64::from(loc(r).points), |w, v| loc_mut(w).points = v as u32),
        col!("iterations", 1.0, false, |r| f64::from(loc(r).iterations), |w, v| loc_mut(w).iterations = v as u32),
        col!("solve_us", 10.0, false, |r| f64::from(loc(r).solve_us), |w, v| loc_mut(w).solve_us = v as u32),
        col!("step_us", 10.0, false, |r| f64::from(loc(r).step_us), |w, v| loc_mut(w).step_us = v as u32),
        // The solver's fix and the prediction sit within centimetres of the fused pose: kept as
        // the difference from it, they take a byte or two.
        col!("fix_x_from_pose_cm", 0.01, false, |r| rel(r, Which::Fix, 0), |w, v| set_rel(w, Which::Fix, 0, v)),
        col!("fix_y_from_pose_cm", 0.01, false, |r| rel(r, Which::Fix, 1), |w, v| set_rel(w, Which::Fix, 1, v)),
        col!("fix_heading_from_pose_deg", 0.01, false, |r| rel(r, Which::Fix, 2), |w, v| {
            set_rel(w, Which::Fix, 2, v)
        }),
        col!("estimate_x_from_pose_cm", 0.01, false, |r| rel(r, Which::Estimate, 0), |w, v| {
            set_rel(w, Which::Estimate, 0, v)
        }),
        col!("estimate_y_from_pose_cm", 0.01, false, |r| rel(r, Which::Estimate, 1), |w, v| {
            set_rel(w, Which::Estimate, 1, v)
        }),
        col!("estimate_heading_from_pose_deg", 0.01, false, |r| rel(r, Which::Estimate, 2), |w, v| {
            set_rel(w, Which::Estimate, 2, v)
        }),
        col!("bound_cm", 0.01, true, |r| f64::from(loc(r).bound_cm), |w, v| loc_mut(w).bound_cm = v as f32),
        col!("fps", 0.1, true, |r| r.frame.stats.as_ref().map_or(0.0, |s| f64::from(s.fps)), |w, v| {
            w.frame.stats.get_or_insert_default().fps = v as f32
        }),
        col!("width", 1.0, true, |r| f64::from(r.frame.width), |w, v| w.frame.width = v as u32),
        col!("height", 1.0, true, |r| f64::from(r.frame.height), |w, v| w.frame.height = v as u32),
        col!("source_width", 1.0, true, |r| f64::from(r.frame.source_width), |w, v| w.frame.source_width = v as u32),
        col!("source_height", 1.0, true, |r| f64::from(r.frame.source_height), |w, v| {
            w.frame.source_height = v as u32
        }),
        col!("crop_x", 1.0, true, |r| r.frame.crop.map_or(0.0, |c| f64::from(c.x)), |w, v| {
            w.frame.crop.get_or_insert_default().x = v as u32
        }),
        col!("crop_y", 1.0, true, |r| r.frame.crop.map_or(0.0, |c| f64::from(c.y)), |w, v| {
            w.frame.crop.get_or_insert_default().y = v as u32
        }),
        col!("crop_width", 1.0, true, |r| r.frame.crop.map_or(0.0, |c| f64::from(c.width)), |w, v| {
            w.frame.crop.get_or_insert_default().width = v as u32
        }),
        col!("crop_height", 1.0, true, |r| r.frame.crop.map_or(0.0, |c| f64::from(c.height)), |w, v| {
            w.frame.crop.get_or_insert_default().height = v as u32
        }),
        col!("mirror_centre_x", 0.01, true, |r| f64::from(r.frame.mirror_centre_x), |w, v| {
            w.frame.mirror_centre_x = v as f32
        }),
        col!("mirror_centre_y", 0.01, true, |r| f64::from(r.frame.mirror_centre_y), |w, v| {
            w.frame.mirror_centre_y = v as f32
        }),
        col!("mirror_radius_px", 0.01, true, |r| f64::from(r.frame.mirror_radius_px), |w, v| {
            w.frame.mirror_radius_px = v as f32
        }),
        col!("odometry_forward_cm", 0.01, false, |r| r.input.odometry.map_or(0.0, |o| o.forward_cm), |w, v| {
            w.input.odometry.get_or_insert_default().forward_cm = v
        }),
        col!("odometry_left_cm", 0.01, false, |r| r.input.odometry.map_or(0.0, |o| o.left_cm), |w, v| {
            w.input.odometry.get_or_insert_default().left_cm = v
        }),
        col!("odometry_turn_deg", 0.01, false, |r| r.input.odometry.map_or(0.0, |o| o.turn_deg), |w, v| {
            w.input.odometry.get_or_insert_default().turn_deg = v
        }),
        col!("imu_heading_deg", 0.01, true, |r| r.input.imu_heading_deg.unwrap_or(0.0), |w, v| {
            w.input.imu_heading_deg = Some(v)
        }),
        col!("placed_x_cm", 0.01, false, |r| r.input.placed.map_or(0.0, |p| p.x_cm), |w, v| {
            w.input.placed.get_or_insert_default().x_cm = v
        }),
        col!("placed_y_cm", 0.01, false, |r| r.input.placed.map_or(0.0, |p| p.y_cm), |w, v| {
            w.input.placed.get_or_insert_default().y_cm = v
        }),
        col!("placed_heading_deg", 0.01, false, |r| r.input.placed.map_or(0.0, |p| p.heading_deg), |w, v| {
            w.input.placed.get_or_insert_default().heading_deg = v
        }),
    ]
}

/// A detection's key: its class, rank and flags in one small number. Delta-coding each
/// column against the same key's previous row turns a ball seen frame after frame into changes
/// of a pixel or two.
fn detection_key(d: &pb::Detection) -> f64 {
    f64::from(d.class_id) * 256.0
        + f64::from(d.rank.min(63)) * 4.0
        + f64::from(u8::from(d.visible) | u8::from(d.has_field_position) << 1)
}

/// The detection columns; `key` first. Robot and field positions are not kept (see
/// [`derive_positions`]).
fn detection_specs() -> Vec<Spec<pb::Detection>> {
    macro_rules! col {
        ($name:literal, $scale:expr, |$r:ident| $get:expr, |$w:ident, $v:ident| $set:expr) => {
            Spec {
                name: $name,
                scale: $scale,
                delta: true,
                keyed: true,
                get: |$r: &pb::Detection| $get,
                set: |$w: &mut pb::Detection, $v: f64| $set,
            }
        };
    }
    vec![
        Spec {
            name: "key",
            scale: 1.0,
            delta: false,
            keyed: false,
            get: detection_key,
            set: |w, v| {
                let k = v as u32;
                (w.class_id, w.rank) = (k / 256, (k % 256) / 4);
                w.visible = k & 1 != 0;
                w.has_field_position = k & 2 != 0;
            },
        },
        col!("area_px", 1.0, |d| f64::from(d.area_px), |w, v| w.area_px = v as u32),
        col!("bbox_x", 1.0, |d| f64::from(d.bbox.unwrap_or_default().x), |w, v| w.bbox.get_or_insert_default().x =
            v as u32),
        col!("bbox_y", 1.0, |d| f64::from(d.bbox.unwrap_or_default().y), |w, v| w.bbox.get_or_insert_default().y =
            v as u32),
        col!("bbox_width", 1.0, |d| f64::from(d.bbox.unwrap_or_default().width), |w, v| {
            w.bbox.get_or_insert_default().width = v as u32
        }),
        col!("bbox_height", 1.0, |d| f64::from(d.bbox.unwrap_or_default().height), |w, v| {
            w.bbox.get_or_insert_default().height = v as u32
        }),
        col!("centroid_x_px", 0.1, |d| f64::from(d.centroid_x_px), |w, v| w.centroid_x_px = v as f32),
        col!("centroid_y_px", 0.1, |d| f64::from(d.centroid_y_px), |w, v| w.centroid_y_px = v as f32),
        col!("bearing_deg", 0.1, |d| f64::from(d.bearing_deg), |w, v| w.bearing_deg = v as f32),
        col!("distance_cm", 0.1, |d| f64::from(d.distance_cm), |w, v| w.distance_cm = v as f32),
    ]
}

/// An obstacle and its place among its frame's obstacles (its key: the same obstacle tends to
/// keep its place from frame to frame, so its columns are delta-coded against it).
#[derive(Debug, Clone, Default)]
struct Placed {
    index: u32,
    obstacle: pb::Obstacle,
}

/// The obstacle columns; `key` first (positions, again, follow from these and the pose).
fn obstacle_specs() -> Vec<Spec<Placed>> {
    macro_rules! col {
        ($name:literal, $scale:expr, |$r:ident| $get:expr, |$w:ident, $v:ident| $set:expr) => {
            Spec {
                name: $name,
                scale: $scale,
                delta: true,
                keyed: true,
                get: |p: &Placed| {
                    let $r = &p.obstacle;
                    $get
                },
                set: |p: &mut Placed, $v: f64| {
                    let $w = &mut p.obstacle;
                    $set
                },
            }
        };
    }
    vec![
        Spec {
            name: "key",
            scale: 1.0,
            delta: false,
            keyed: false,
            get: |p| f64::from(p.index),
            set: |p, v| p.index = v as u32,
        },
        col!("bearing_deg", 0.1, |o| f64::from(o.bearing_deg), |w, v| w.bearing_deg = v as f32),
        col!("distance_cm", 0.1, |o| f64::from(o.distance_cm), |w, v| w.distance_cm = v as f32),
        col!("width_cm", 0.1, |o| f64::from(o.width_cm), |w, v| w.width_cm = v as f32),
        col!("rays", 1.0, |o| f64::from(o.rays), |w, v| w.rays = v as u32),
    ]
}

/// Stage times are kept to this many µs (a stage's time varies by more from frame to frame).
const STAGE_STEP_US: u32 = 10;

/// A frame's robot- and field-relative positions from what the track keeps, as the robot
/// computed them: a detection at its distance along its bearing, an obstacle at the middle of
/// its width, each placed on the field by the frame's fused pose.
fn derive_positions(frame: &mut pb::Frame) {
    let pose = frame.localisation.as_ref().and_then(|l| l.pose);
    let along = |bearing_deg: f32, cm: f64| {
        let (s, c) = f64::from(bearing_deg).to_radians().sin_cos();
        [c * cm, s * cm]
    };
    let on_field = |xy: [f64; 2]| {
        pose.map(|p| {
            let pose =
                crate::coords::Pose { x_cm: p.x_cm.into(), y_cm: p.y_cm.into(), heading_deg: p.heading_deg.into() };
            pose.field_from_robot(xy)
        })
    };
    for d in &mut frame.detections {
        let xy = along(d.bearing_deg, d.distance_cm.into());
        (d.robot_x_cm, d.robot_y_cm) = (xy[0] as f32, xy[1] as f32);
        if d.has_field_position
            && let Some(f) = on_field(xy)
        {
            (d.field_x_cm, d.field_y_cm) = (f[0] as f32, f[1] as f32);
        }
    }
    if let Some(l) = frame.localisation.as_mut() {
        for o in &mut l.obstacles {
            let xy = along(o.bearing_deg, f64::from(o.distance_cm) + f64::from(o.width_cm) / 2.0);
            (o.robot_x_cm, o.robot_y_cm) = (xy[0] as f32, xy[1] as f32);
            if let Some(f) = on_field(xy) {
                (o.field_x_cm, o.field_y_cm) = (f[0] as f32, f[1] as f32);
            }
        }
    }
}

/// A figure as the integer kept (non-finite figures, which the robot does not send, as 0).
fn quantise(v: f64, scale: f64) -> i64 {
    let q = (v / scale).round();
    if q.is_finite() { q.clamp(i64::MIN as f64, i64::MAX as f64) as i64 } else { 0 }
}

/// The columns of `rows`; `key` (for keyed columns) is a row's key column value.
fn encode<T>(specs: &[Spec<T>], rows: &[T], key: fn(&T) -> f64) -> Vec<pb::TrackColumn> {
    specs
        .iter()
        .map(|s| {
            let mut last: std::collections::HashMap<i64, i64> = std::collections::HashMap::new();
            let mut prev = 0i64;
            let values = rows
                .iter()
                .map(|r| {
                    let q = quantise((s.get)(r), s.scale);
                    let before = if s.keyed { last.insert(quantise(key(r), 1.0), q).unwrap_or(0) } else { prev };
                    prev = q;
                    if s.delta { q.wrapping_sub(before) } else { q }
                })
                .collect();
            pb::TrackColumn { name: s.name.into(), scale: s.scale, delta: s.delta, keyed: s.keyed, values }
        })
        .collect()
}

/// Fills `rows` from the columns this build knows (by name; others are skipped, missing ones
/// left at zero), refusing a column of the wrong length. A keyed column needs the `key` column,
/// which is read first.
fn decode<T>(specs: &[Spec<T>], columns: &[pb::TrackColumn], rows: &mut [T], what: &str) -> Result<(), String> {
    let keys: Option<Vec<i64>> = columns.iter().find(|c| c.name == "key").map(|c| c.values.clone());
    // In this build's column order, whatever the file's: a column may build on an earlier one
    // (the fix on the pose, a keyed column on the key).
    for spec in specs {
        let Some(c) = columns.iter().find(|c| c.name == spec.name) else { continue };
        if c.values.len() != rows.len() {
            return Err(format!("{what} column `{}` has {} values for {} rows", c.name, c.values.len(), rows.len()));
        }
        let keys = match (&keys, c.keyed) {
            (_, false) => None,
            (Some(k), true) if k.len() == rows.len() => Some(k),
            _ => return Err(format!("{what} column `{}` is keyed, but the `key` column is missing or short", c.name)),
        };
        let scale = if c.scale.is_finite() && c.scale > 0.0 { c.scale } else { spec.scale };
        let mut last: std::collections::HashMap<i64, i64> = std::collections::HashMap::new();
        let mut acc = 0i64;
        for (i, (row, &v)) in rows.iter_mut().zip(&c.values).enumerate() {
            let value = match (c.delta, keys) {
                (false, _) => v,
                (true, None) => acc.wrapping_add(v),
                (true, Some(k)) => last.get(&k[i]).copied().unwrap_or(0).wrapping_add(v),
            };
            if let Some(k) = keys {
                last.insert(k[i], value);
            }
            acc = value;
            (spec.set)(row, value as f64 * scale);
        }
    }
    Ok(())
}

/// Builds batches of rows, frame by frame.
#[derive(Default)]
pub struct TrackWriter {
    rows: Vec<TrackRow>,
    detections: Vec<pb::Detection>,
    obstacles: Vec<Placed>,
    counts: Vec<(i64, i64)>,
    stages: Vec<String>,
    stage_us: Vec<u32>,
    words: Vec<String>,
    word_ids: Vec<[i64; 3]>,
}

impl TrackWriter {
    /// Adds a frame; its evidence is dropped.
    pub fn push(&mut self, mut frame: pb::Frame, input: &pb::FrameInputRecord) {
        let detections = std::mem::take(&mut frame.detections);
        let mut words = [0i64; 3];
        if let Some(l) = frame.localisation.as_mut() {
            let obstacles = std::mem::take(&mut l.obstacles);
            self.counts.push((detections.len() as i64, obstacles.len() as i64));
            self.obstacles
                .extend(obstacles.into_iter().enumerate().map(|(i, obstacle)| Placed { index: i as u32, obstacle }));
            l.line_points_cm.clear();
            l.rays.clear();
            l.path.clear();
            for (slot, w) in words.iter_mut().zip([&l.method, &l.update, &l.filter]) {
                *slot = self.word(w);
            }
        } else {
            self.counts.push((detections.len() as i64, 0));
        }
        self.word_ids.push(words);
        self.detections.extend(detections);
        // Stages in the batch's order; a stage this frame lacks reads 0.
        let timings = frame.stats.as_ref().map_or(&[][..], |s| &s.stages[..]);
        for t in timings {
            if !self.stages.contains(&t.stage) {
                // A new stage mid-batch: the frames before it did not run it.
                let n = self.stages.len();
                let old = std::mem::take(&mut self.stage_us);
                for r in 0..self.rows.len() {
                    self.stage_us.extend_from_slice(&old[r * n..(r + 1) * n]);
                    self.stage_us.push(0);
                }
                self.stages.push(t.stage.clone());
            }
        }
        let row: Vec<u32> =
            self.stages.iter().map(|s| timings.iter().find(|t| &t.stage == s).map_or(0, |t| t.elapsed_us)).collect();
        self.stage_us.extend(row);
        self.rows.push(TrackRow { frame, input: *input });
    }

    fn word(&mut self, w: &str) -> i64 {
        match self.words.iter().position(|x| x == w) {
            Some(i) => i as i64,
            None => {
                self.words.push(w.to_string());
                self.words.len() as i64 - 1
            }
        }
    }

    /// Frames waiting to be written.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether no frame waits.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The frames so far as one batch (`None` when there are none), starting a new batch.
    pub fn take(&mut self) -> Option<pb::TrackBatch> {
        if self.rows.is_empty() {
            return None;
        }
        let w = std::mem::take(self);
        let mut frames = encode(&frame_specs(), &w.rows, |_| 0.0);
        let flags = w.rows.iter().map(row_flags).collect();
        frames.insert(0, pb::TrackColumn { name: "flags".into(), scale: 1.0, values: flags, ..Default::default() });
        let count = |i: usize| w.counts.iter().map(|c| if i == 0 { c.0 } else { c.1 }).collect();
        frames.push(pb::TrackColumn { name: "detections".into(), scale: 1.0, values: count(0), ..Default::default() });
        frames.push(pb::TrackColumn { name: "obstacles".into(), scale: 1.0, values: count(1), ..Default::default() });
        for (i, name) in ["method_word", "update_word", "filter_word"].into_iter().enumerate() {
            let values = w.word_ids.iter().map(|ids| ids[i]).collect();
            frames.push(pb::TrackColumn { name: name.into(), scale: 1.0, values, ..Default::default() });
        }
        Some(pb::TrackBatch {
            frames,
            detections: encode(&detection_specs(), &w.detections, detection_key),
            obstacles: encode(&obstacle_specs(), &w.obstacles, |p| f64::from(p.index)),
            stages: w.stages,
            stage_us: w.stage_us.iter().map(|&us| (us + STAGE_STEP_US / 2) / STAGE_STEP_US).collect(),
            stage_step_us: STAGE_STEP_US,
            words: w.words,
        })
    }
}

fn row_flags(r: &TrackRow) -> i64 {
    let l = r.frame.localisation.as_ref();
    let i = &r.input;
    [
        (l.is_some(), has::LOCALISATION),
        (l.is_some_and(|l| l.pose.is_some()), has::POSE),
        (l.is_some_and(|l| l.fix.is_some()), has::FIX),
        (l.is_some_and(|l| l.estimate.is_some()), has::ESTIMATE),
        (i.odometry.is_some(), has::ODOMETRY),
        (i.imu_heading_deg.is_some(), has::IMU),
        (i.placed.is_some(), has::PLACED),
        (i.repeat, has::REPEAT),
        (i.has_image, has::IMAGE),
        (i.relocalise, has::RELOCALISE),
        (r.frame.crop.is_some(), has::CROP),
        (r.frame.stats.is_some(), has::STATS),
    ]
    .into_iter()
    .filter(|(on, _)| *on)
    .fold(0, |acc, (_, bit)| acc | bit)
}

/// The frames of a batch, in order; a damaged batch is refused with what is wrong.
pub fn read_batch(batch: &pb::TrackBatch) -> Result<Vec<TrackRow>, String> {
    let column = |cols: &[pb::TrackColumn], name: &str| cols.iter().find(|c| c.name == name).map(|c| c.values.clone());
    let n = batch.frames.first().map_or(0, |c| c.values.len());
    let mut rows = vec![TrackRow::default(); n];
    decode(&frame_specs(), &batch.frames, &mut rows, "frame")?;
    let flags = column(&batch.frames, "flags").unwrap_or_else(|| vec![0; n]);
    let dets = column(&batch.frames, "detections").unwrap_or_else(|| vec![0; n]);
    let obs = column(&batch.frames, "obstacles").unwrap_or_else(|| vec![0; n]);
    let words: Vec<Vec<i64>> = ["method_word", "update_word", "filter_word"]
        .iter()
        .map(|w| column(&batch.frames, w).unwrap_or_else(|| vec![0; n]))
        .collect();
    if [&flags, &dets, &obs].iter().chain(words.iter().collect::<Vec<_>>().iter()).any(|c| c.len() != n) {
        return Err(format!("a frame column does not have {n} values"));
    }
    let total = |c: &[i64]| c.iter().try_fold(0usize, |a, &k| usize::try_from(k).ok().map(|k| a + k));
    let (nd, no) = (total(&dets).ok_or("a negative detection count")?, total(&obs).ok_or("a negative obstacle count")?);
    let mut detections = vec![pb::Detection::default(); nd];
    decode(&detection_specs(), &batch.detections, &mut detections, "detection")?;
    let mut obstacles = vec![Placed::default(); no];
    decode(&obstacle_specs(), &batch.obstacles, &mut obstacles, "obstacle")?;
    let obstacles: Vec<pb::Obstacle> = obstacles.into_iter().map(|p| p.obstacle).collect();
    let step = batch.stage_step_us.max(1);
    let stages = batch.stages.len();
    if batch.stage_us.len() != n * stages {
        return Err(format!("{} stage times for {n} frames of {stages} stages", batch.stage_us.len()));
    }
    let (mut d, mut o) = (detections.into_iter(), obstacles.into_iter());
    for (k, row) in rows.iter_mut().enumerate() {
        let f = flags[k];
        let on = |bit: i64| f & bit != 0;
        row.frame.detections = d.by_ref().take(dets[k] as usize).collect();
        if on(has::LOCALISATION) {
            let l = row.frame.localisation.get_or_insert_default();
            l.obstacles = o.by_ref().take(obs[k] as usize).collect();
            let word = |i: usize| usize::try_from(words[i][k]).ok().and_then(|w| batch.words.get(w)).cloned();
            l.method = word(0).unwrap_or_default();
            l.update = word(1).unwrap_or_default();
            l.filter = word(2).unwrap_or_default();
            if !on(has::POSE) {
                l.pose = None;
            }
            if !on(has::FIX) {
                l.fix = None;
            }
            if !on(has::ESTIMATE) {
                l.estimate = None;
            }
        } else {
            row.frame.localisation = None;
        }
        if on(has::STATS) {
            let s = row.frame.stats.get_or_insert_default();
            s.stages = batch
                .stages
                .iter()
                .zip(&batch.stage_us[k * stages..(k + 1) * stages])
                .map(|(stage, &us)| pb::StageTiming { stage: stage.clone(), elapsed_us: us.saturating_mul(step) })
                .collect();
            s.cpu_temp_c = f32::NAN;
        } else {
            row.frame.stats = None;
        }
        if !on(has::CROP) {
            row.frame.crop = None;
        }
        derive_positions(&mut row.frame);
        let i = &mut row.input;
        i.frame_number = row.frame.frame_number;
        i.capture_timestamp_us = row.frame.capture_timestamp_us;
        if !on(has::ODOMETRY) {
            i.odometry = None;
        }
        if !on(has::IMU) {
            i.imu_heading_deg = None;
        }
        if !on(has::PLACED) {
            i.placed = None;
        }
        i.repeat = on(has::REPEAT);
        i.has_image = on(has::IMAGE);
        i.relocalise = on(has::RELOCALISE);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(n: u64, with_pose: bool) -> (pb::Frame, pb::FrameInputRecord) {
        let k = n as f32;
        let pose = pb::Pose { x_cm: -50.0 + k * 0.37, y_cm: 20.5 - k * 0.11, heading_deg: 179.9 - k };
        let det = |class: u32, rank: u32| {
            let (bearing, distance) = (-35.4 + k * 0.1 + class as f32, 67.33 + rank as f32);
            let (s, c) = f64::from(bearing).to_radians().sin_cos();
            let xy = [c * f64::from(distance), s * f64::from(distance)];
            let p = crate::coords::Pose {
                x_cm: pose.x_cm.into(),
                y_cm: pose.y_cm.into(),
                heading_deg: pose.heading_deg.into(),
            };
            let f = p.field_from_robot(xy);
            pb::Detection {
                class_id: class,
                visible: true,
                area_px: 120 + n as u32,
                bbox: Some(pb::Rect { x: 300 + class, y: 200, width: 14, height: 12 }),
                centroid_x_px: 307.25 + k * 0.5,
                centroid_y_px: 206.125,
                bearing_deg: bearing,
                distance_cm: distance,
                robot_x_cm: xy[0] as f32,
                robot_y_cm: xy[1] as f32,
                rank,
                has_field_position: with_pose,
                field_x_cm: if with_pose { f[0] as f32 } else { 0.0 },
                field_y_cm: if with_pose { f[1] as f32 } else { 0.0 },
                rejection: 0,
            }
        };
        let f = pb::Frame {
            frame_number: n,
            capture_timestamp_us: 1_765_800_000_000_000 + n * 16_667,
            width: 791,
            height: 711,
            crop: Some(pb::Rect { x: 248, y: 6, width: 791, height: 711 }),
            detections: vec![det(0, 0), det(0, 1), det(1, 0)],
            stats: Some(pb::Stats {
                fps: 59.97,
                stages: ["crop", "classify", "blobs", "localise", "frame_total"]
                    .iter()
                    .enumerate()
                    .map(|(i, s)| pb::StageTiming { stage: (*s).into(), elapsed_us: 100 * i as u32 + n as u32 })
                    .collect(),
                ..Default::default()
            }),
            source_width: 1280,
            source_height: 720,
            mirror_centre_x: 395.5,
            mirror_centre_y: 355.25,
            mirror_radius_px: 350.0,
            config_generation: 1 + n / 10,
            localisation: Some(pb::Localisation {
                pose: with_pose.then_some(pb::Pose {
                    x_cm: -50.0 + k * 0.37,
                    y_cm: 20.5 - k * 0.11,
                    heading_deg: 179.9 - k,
                }),
                sigma_x_cm: 0.41,
                sigma_y_cm: 0.77,
                sigma_heading_deg: 0.3,
                status: if with_pose { 1 } else { 2 },
                method: if with_pose { "lm".into() } else { "search".into() },
                iterations: 4,
                cost: 0.01234,
                inliers: 55,
                points: 60,
                solve_us: 180,
                step_us: 220,
                fix: with_pose.then_some(pb::Pose { x_cm: -50.01, y_cm: 20.49, heading_deg: 3.0 }),
                update: "accepted".into(),
                estimate: None,
                goal_pose: None,
                mirror_correction: None,
                candidates: Vec::new(),
                bound_cm: 50.0,
                line_points_cm: vec![1.0, 2.0],
                rays: vec![pb::RayObservation::default()],
                obstacles: vec![pb::Obstacle {
                    bearing_deg: 10.0,
                    distance_cm: 80.0,
                    width_cm: 20.0,
                    rays: 3,
                    ..Default::default()
                }],
                filter: "kalman".into(),
                path: vec![pb::Pose::default()],
                cov_xy_cm2: 0.02,
            }),
            ..Default::default()
        };
        let input = pb::FrameInputRecord {
            frame_number: n,
            capture_timestamp_us: f.capture_timestamp_us,
            odometry: Some(pb::MotionRecord { forward_cm: 0.8123, left_cm: -0.05, turn_deg: 1.5 }),
            imu_heading_deg: Some(12.3456),
            has_image: n.is_multiple_of(2),
            ..Default::default()
        };
        (f, input)
    }

    /// Within half a step, give or take an f32's rounding.
    fn close(a: f32, b: f32, step: f64) -> bool {
        f64::from((a - b).abs()) <= step / 2.0 + 1e-6 * f64::from(a.abs().max(1.0))
    }

    #[test]
    fn a_batch_reads_back_every_frame_to_within_half_a_step() {
        let mut w = TrackWriter::default();
        let frames: Vec<_> = (1..=60).map(|n| frame(n, n % 7 != 0)).collect();
        for (f, i) in &frames {
            w.push(f.clone(), i);
        }
        assert_eq!(w.len(), 60);
        let batch = w.take().expect("a batch");
        assert!(w.is_empty() && w.take().is_none());
        let rows = read_batch(&batch).expect("reads");
        assert_eq!(rows.len(), 60);
        for ((f, i), r) in frames.iter().zip(&rows) {
            let n = f.frame_number;
            assert_eq!(r.frame.frame_number, n);
            assert_eq!(r.frame.capture_timestamp_us, f.capture_timestamp_us);
            assert_eq!(r.frame.config_generation, f.config_generation);
            assert_eq!((r.frame.crop, r.frame.width, r.frame.source_height), (f.crop, f.width, f.source_height));
            let (a, b) = (f.localisation.as_ref().expect("loc"), r.frame.localisation.as_ref().expect("loc"));
            assert_eq!((a.status, &a.method, &a.update, &a.filter), (b.status, &b.method, &b.update, &b.filter));
            assert_eq!(a.pose.is_some(), b.pose.is_some(), "frame {n}");
            if let (Some(p), Some(q)) = (a.pose, b.pose) {
                assert!(close(p.x_cm, q.x_cm, 0.01) && close(p.y_cm, q.y_cm, 0.01), "{p:?} {q:?}");
                assert!(close(p.heading_deg, q.heading_deg, 0.01), "{p:?} {q:?}");
            }
            assert!(close(a.cost, b.cost, 1e-4) && a.inliers == b.inliers && a.points == b.points);
            let (fa, fb) = (a.fix.unwrap_or_default(), b.fix.unwrap_or_default());
            assert!(close(fa.x_cm, fb.x_cm, 0.01) && close(fa.heading_deg, fb.heading_deg, 0.01), "{fa:?} {fb:?}");
            assert!(close(a.sigma_y_cm, b.sigma_y_cm, 0.01) && a.fix.is_some() == b.fix.is_some());
            assert!(b.estimate.is_none() && b.line_points_cm.is_empty() && b.rays.is_empty(), "no evidence kept");
            assert_eq!(b.obstacles.len(), 1);
            assert!(close(b.obstacles[0].distance_cm, 80.0, 0.1) && b.obstacles[0].rays == 3);
            assert!((b.obstacles[0].robot_x_cm - 88.63).abs() < 0.05, "90 cm along 10 degrees: {:?}", b.obstacles[0]);
            assert_eq!(r.frame.detections.len(), 3);
            for (d, e) in f.detections.iter().zip(&r.frame.detections) {
                assert_eq!(
                    (d.class_id, d.rank, d.visible, d.has_field_position),
                    (e.class_id, e.rank, e.visible, e.has_field_position)
                );
                assert_eq!((d.bbox, d.area_px), (e.bbox, e.area_px));
                assert!(close(d.centroid_x_px, e.centroid_x_px, 0.1) && close(d.bearing_deg, e.bearing_deg, 0.1));
                assert!(close(d.distance_cm, e.distance_cm, 0.1), "{d:?} {e:?}");
                // Worked out from distance, bearing and pose: within a step's worth at 70 cm.
                for (a, b) in [(d.robot_x_cm, e.robot_x_cm), (d.robot_y_cm, e.robot_y_cm), (d.field_x_cm, e.field_x_cm)]
                {
                    assert!((a - b).abs() < 0.15, "{d:?} {e:?}");
                }
            }
            let (sa, sb) = (f.stats.as_ref().expect("stats"), r.frame.stats.as_ref().expect("stats"));
            assert_eq!(sa.stages.len(), sb.stages.len());
            for (x, y) in sa.stages.iter().zip(&sb.stages) {
                assert!(x.stage == y.stage && x.elapsed_us.abs_diff(y.elapsed_us) <= STAGE_STEP_US / 2, "{x:?} {y:?}");
            }
            assert!(close(sa.fps, sb.fps, 0.1));
            assert_eq!(
                (i.has_image, i.imu_heading_deg.is_some()),
                (r.input.has_image, r.input.imu_heading_deg.is_some())
            );
            let (o, p) = (i.odometry.expect("odometry"), r.input.odometry.expect("odometry"));
            assert!((o.forward_cm - p.forward_cm).abs() <= 0.005 + 1e-12 && (o.turn_deg - p.turn_deg).abs() <= 0.005);
        }
    }

    #[test]
    fn a_stage_that_starts_mid_batch_reads_zero_before_it_and_damage_is_refused() {
        let mut w = TrackWriter::default();
        let (mut a, i) = frame(1, true);
        a.stats.as_mut().expect("stats").stages.truncate(2);
        w.push(a, &i);
        let (b, i) = frame(2, true);
        w.push(b.clone(), &i);
        let batch = w.take().expect("batch");
        let rows = read_batch(&batch).expect("reads");
        let stages = |r: &TrackRow| r.frame.stats.as_ref().map(|s| s.stages.clone()).unwrap_or_default();
        let names = |v: Vec<pb::StageTiming>| v.into_iter().map(|t| t.stage).collect::<Vec<_>>();
        assert_eq!(names(stages(&rows[1])), names(b.stats.expect("stats").stages));
        assert_eq!(stages(&rows[0])[4].elapsed_us, 0);
        let mut cut = batch.clone();
        cut.frames[5].values.pop();
        let mut unkeyed = batch.clone();
        unkeyed.detections.retain(|c| c.name != "key");
        assert!(read_batch(&unkeyed).unwrap_err().contains("is keyed"));
        assert!(read_batch(&cut).unwrap_err().contains("has 1 values for 2 rows"));
        let mut lying = batch;
        lying.stage_us.pop();
        assert!(read_batch(&lying).is_err());
    }
}
