//! The per-frame vision pipeline: crop -> mirror/robot mask -> colour classes -> blobs ->
//! robot-relative positions. No I/O and no shared state: [`Vision`] is compiled from a
//! [`VisionParams`] (which `config.rs` makes from the validated TOML) and [`Vision::process`] is a function of (frame, compiled
//! parameters), so it runs the same in the server, tests, benches and replays.
//!
//! Classes that share a resolution and a robot-mask setting form a group that is classified in
//! one pass with one table.

mod band;
mod blobs;
mod box_ranges;
mod checks;
mod classify;
mod colour;
mod dewarp;
mod floor;
mod preprocess;

use std::time::{Duration, Instant};

pub use blobs::{Blob, find_blobs, merge_nearby};
pub use checks::{Candidate, CandidateChecks, Rejection, Surroundings, check_ball, check_goal, ellipse_axes};
pub use classify::{ClassDef, ClassTable, ClassifyError, ColourBox, MAX_BOXES, MAX_CLASSES};
pub use colour::ColourSpace;
pub use dewarp::DewarpModel;
pub use floor::{FloorColour, luma_chroma};
pub use preprocess::RowSpans;

use crate::coords;
use crate::frame::{CropRect, Downscale, Mask, RgbImage, scaled_dims, source_index};
use crate::parallel::{Parallel, Serial, balanced_cuts};

/// Fewest chunks of the crop's rows a thread's segment has: a split costs more than it saves
/// below it.
const MIN_SEGMENT_CHUNKS: usize = 4;

/// Blobs of a checked class looked at beyond those it reports.
const CHECKED_EXTRA: usize = 6;

/// One detected object candidate.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Class id (index into the config's classes).
    pub class_id: u32,
    /// Class name.
    pub class: String,
    /// Rank among the class's candidates, 0 = best.
    pub rank: u32,
    /// Pixels in the component (in crop pixels, scaled back for downscaled classes).
    pub area_px: u32,
    /// `[x, y, w, h]` in crop pixels.
    pub bbox: [u32; 4],
    /// Centroid in crop pixels.
    pub centroid_px: [f64; 2],
    /// Bearing in degrees counter-clockwise from the robot's front.
    pub bearing_deg: f64,
    /// Ground distance from the robot in cm, by the mirror model.
    pub distance_cm: f64,
    /// Robot-relative position in cm (x ahead, y left).
    pub robot_xy_cm: [f64; 2],
    /// Full lengths `[major, minor]` of the blob's moment ellipse, crop pixels.
    pub axes_px: [f64; 2],
}

/// A candidate the checks refused, with the reason.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Rejected {
    /// The candidate (its rank among the class's refused candidates).
    pub detection: Detection,
    /// Why it is not the object.
    pub reason: Rejection,
}

/// Time spent in one stage.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StageTime {
    /// Stage name.
    pub stage: &'static str,
    /// Microseconds.
    pub elapsed_us: u32,
}

/// Everything the pipeline produced for one frame.
#[derive(Debug, Clone)]
pub struct VisionOutput {
    /// The cropped view (what is streamed).
    pub view: RgbImage,
    /// One mask per class, in class order, at the class's resolution.
    pub masks: Vec<Mask>,
    /// Ranked candidates of every blob class that passed the checks.
    pub detections: Vec<Detection>,
    /// Candidates the checks refused, ranked per class, each with its reason.
    pub rejected: Vec<Rejected>,
    /// The carpet's colour learnt from this frame, if a floor was in view.
    pub floor: Option<FloorColour>,
    /// Per-stage timings.
    pub timings: Vec<StageTime>,
    /// The crop actually applied (clamped to the frame).
    pub crop: CropRect,
}

#[derive(Debug, Clone)]
struct Group {
    scale: f64,
    class_ids: Vec<usize>,
    table: ClassTable,
    /// For the crop size they were built for: pixels classified, and (when only some classes
    /// of the group mask the robot) the robot disc to clear from those classes.
    spans: Option<([u32; 2], RowSpans, Option<RowSpans>)>,
    /// For a downscaled group, which crop pixels its image samples, for that size.
    sampling: Option<Downscale>,
}

/// What a class is to the stages after the vision: localisation reads the `line` class, the
/// goals break the field's symmetry, line calibration fits to the `line` class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClassRole {
    /// The ball.
    Ball,
    /// The yellow goal.
    YellowGoal,
    /// The blue goal.
    BlueGoal,
    /// The field's white lines.
    Line,
    /// Anything else (robots, a test class).
    Other,
}

impl ClassRole {
    /// The role's name in the config file.
    pub fn name(self) -> &'static str {
        match self {
            ClassRole::Ball => "ball",
            ClassRole::YellowGoal => "yellow_goal",
            ClassRole::BlueGoal => "blue_goal",
            ClassRole::Line => "line",
            ClassRole::Other => "other",
        }
    }

    /// The role a class named `name` has when its role is not written out.
    pub fn implied_by(name: &str) -> ClassRole {
        match name {
            "ball" => ClassRole::Ball,
            "yellow_goal" => ClassRole::YellowGoal,
            "blue_goal" => ClassRole::BlueGoal,
            "line" => ClassRole::Line,
            _ => ClassRole::Other,
        }
    }
}

/// What the vision needs of one class (made from the config by `config.rs`).
#[derive(Debug, Clone, PartialEq)]
pub struct ClassParams {
    /// Unique name, as detections report it.
    pub name: String,
    /// What the class is to the stages after the vision.
    pub role: ClassRole,
    /// Its colours.
    pub def: ClassDef,
    /// Whether to find blobs (objects) of this class.
    pub blobs: bool,
    /// Smallest component that counts as an object, crop pixels.
    pub min_area_px: u32,
    /// Smallest moment-ellipse axis ratio (0 = off).
    pub min_roundness: f64,
    /// Merge components whose boxes are within this many crop pixels (0 = off).
    pub merge_within_px: f64,
    /// Ranked candidates to report.
    pub max_candidates: u32,
    /// Classify on the crop downscaled by this factor.
    pub downscale: f64,
    /// Ignore the robot's own body for this class.
    pub robot_mask: bool,
    /// Height above the floor of the point a blob's centroid shows, cm.
    pub height_cm: f64,
}

impl ClassParams {
    /// The fewest pixels a blob has in the class's own (downscaled) pixels, so that
    /// `min_area_px` always means crop pixels.
    pub fn min_area_own_px(&self) -> u32 {
        let s = self.downscale;
        ((f64::from(self.min_area_px) * s * s).round() as u32).max(1)
    }
}

/// What the vision needs: the crop, the mirror and its model, the classes.
#[derive(Debug, Clone, PartialEq)]
pub struct VisionParams {
    /// Region of the camera frame processed.
    pub crop: CropRect,
    /// Mirror the cropped view left-right.
    pub flip_horizontal: bool,
    /// Mirror the cropped view top-bottom.
    pub flip_vertical: bool,
    /// Mirror centre in crop pixels.
    pub mirror_centre_px: [f64; 2],
    /// Mirror radius in pixels.
    pub mirror_radius_px: f64,
    /// Radius of the robot's own body around the mirror centre.
    pub robot_mask_radius_px: f64,
    /// Pixel radius to ground distance.
    pub dewarp: DewarpModel,
    /// Height of the mirror's viewpoint above the floor, cm, for raised objects.
    pub camera_height_cm: Option<f64>,
    /// Classes in id order.
    pub classes: Vec<ClassParams>,
    /// Ball and goal candidate checks.
    pub checks: CandidateChecks,
}

impl VisionParams {
    /// Id of the class with this role (the first, if the config's validation was skipped).
    pub fn class_with_role(&self, role: ClassRole) -> Option<usize> {
        self.classes.iter().position(|c| c.role == role)
    }
}

/// The chunks the crop's rows are cut before into the threads' segments, keyed by the crop
/// size and the segment count.
type BandCuts = (([u32; 2], usize), Vec<usize>);

/// A config compiled for fast per-frame use.
#[derive(Debug, Clone)]
pub struct Vision {
    cfg: VisionParams,
    groups: Vec<Group>,
    /// Where the crop's chunks are cut into segments, for the crop size and segment count they
    /// were worked out for (the groups' spans, which weigh the rows, change only with them).
    cuts: Option<BandCuts>,
}

impl Vision {
    /// Compiles the vision's parameters (from a validated config).
    pub fn new(params: &VisionParams) -> Result<Self, ClassifyError> {
        Self::compile(params, None)
    }

    /// As [`Vision::new`], reusing this vision's colour tables for every group whose classes
    /// are unchanged, and within a group the cube cells of its unchanged classes: an edit of the
    /// mirror or the crop recompiles no table, a threshold edit only its class's share (a full
    /// compile is tens of milliseconds in the frame loop).
    pub fn rebuilt(&self, params: &VisionParams) -> Result<Self, ClassifyError> {
        Self::compile(params, Some(self))
    }

    fn compile(params: &VisionParams, previous: Option<&Vision>) -> Result<Self, ClassifyError> {
        let cfg = params.clone();
        let mut groups: Vec<Group> = Vec::new();
        for (id, c) in cfg.classes.iter().enumerate() {
            match groups.iter_mut().find(|g| g.scale == c.downscale) {
                Some(g) => g.class_ids.push(id),
                None => groups.push(Group {
                    scale: c.downscale,
                    class_ids: vec![id],
                    table: ClassTable::compile(&[])?,
                    spans: None,
                    sampling: None,
                }),
            }
        }
        for g in &mut groups {
            let defs: Vec<ClassDef> = g.class_ids.iter().map(|&i| cfg.classes[i].def.clone()).collect();
            let same = previous.and_then(|p| {
                p.groups.iter().find(|old| {
                    old.scale == g.scale
                        && old.class_ids.len() == defs.len()
                        && old.class_ids.iter().zip(&defs).all(|(&i, d)| p.cfg.classes[i].def == *d)
                })
            });
            g.table = match same {
                Some(old) => old.table.clone(),
                None => {
                    // The group at the same scale before: its unchanged classes' cube cells carry over.
                    let before =
                        previous.and_then(|p| p.groups.iter().find(|old| old.scale == g.scale).map(|old| (p, old)));
                    let old_defs: Vec<ClassDef> = before
                        .map(|(p, old)| old.class_ids.iter().map(|&i| p.cfg.classes[i].def.clone()).collect())
                        .unwrap_or_default();
                    ClassTable::compile_reusing(&defs, before.map(|(_, old)| (&old.table, old_defs.as_slice())))?
                }
            };
        }
        Ok(Self { cfg, groups, cuts: None })
    }

    /// The parameters it was compiled from.
    pub fn params(&self) -> &VisionParams {
        &self.cfg
    }

    /// Runs every stage on one camera frame.
    pub fn process(&mut self, frame: &RgbImage) -> VisionOutput {
        self.process_on(frame, &Serial)
    }

    /// As [`Vision::process`], the crop's rows taken a chunk at a time through the crop,
    /// downscales, classify and labelling by the threads of `par` as each is free (`band.rs`),
    /// and their bands' components joined after; the output is the same bit for bit.
    pub fn process_on(&mut self, frame: &RgbImage, par: &dyn Parallel) -> VisionOutput {
        let mut out = None;
        // The pool's other threads woken as the frame starts, so that they are up to take
        // their segments when the split comes, after the frame's allocations.
        par.awake(&mut || out = Some(self.process_here(frame, par)));
        out.unwrap_or_else(|| self.process_here(frame, &Serial))
    }

    fn process_here(&mut self, frame: &RgbImage, par: &dyn Parallel) -> VisionOutput {
        let started = Instant::now();
        let crop = self.cfg.crop.clamped(frame.width, frame.height);
        let h = crop.height as usize;
        for g in &mut self.groups {
            ensure_spans(g, &self.cfg, [crop.width, crop.height]);
        }
        let (cfg, groups) = (&self.cfg, &self.groups);
        let mut outputs = band::Outputs::new(groups, cfg.classes.len(), crop);
        let alloc_us = started.elapsed().as_micros() as u32;
        // A segment of about equal work a thread, each a few chunks at least.
        let n = par.threads().clamp(1, h.div_ceil(band::CHUNK_ROWS * MIN_SEGMENT_CHUNKS).max(1));
        if self.cuts.as_ref().is_none_or(|(key, _)| *key != ([crop.width, crop.height], n)) {
            let work = band::chunk_work(groups, crop.width, crop.height);
            self.cuts = Some((([crop.width, crop.height], n), balanced_cuts(&work, n)));
        }
        let cuts = self.cuts.as_ref().map_or(&[][..], |(_, c)| c.as_slice());
        let chunks = band::Chunks::new(outputs.split(groups), cuts);
        let f = band::Frame { cfg, groups, image: frame, crop };
        let workers = band::run_workers(0..chunks.segments(), &|me| band::work(&f, &chunks, me), par);
        drop(chunks);
        let (view, masks) = outputs.finish(workers.iter().map(|w| w.written).sum());
        let t_blobs = Instant::now();
        let mut labels: Vec<Vec<blobs::Band>> = (0..cfg.classes.len()).map(|_| Vec::new()).collect();
        let mut elapsed = [Duration::ZERO; 3];
        for w in workers {
            for (i, t) in w.elapsed.iter().enumerate() {
                elapsed[i] = elapsed[i].max(*t);
            }
            for (id, l) in w.labels.into_iter().enumerate() {
                labels[id].extend(l);
            }
        }
        let mut found: Vec<Vec<Blob>> = vec![Vec::new(); cfg.classes.len()];
        for (id, bands) in labels.into_iter().enumerate() {
            let class = &cfg.classes[id];
            if !class.blobs {
                continue;
            }
            let round_enough = |b: &Blob| class.min_roundness <= 0.0 || b.roundness() >= class.min_roundness;
            let accs = blobs::join(bands);
            let blobs =
                merge_nearby(blobs::blobs_of(&accs, class.min_area_own_px()), class.merge_within_px * class.downscale);
            found[id] = blobs.into_iter().filter(round_enough).take(self.candidates_looked_at(class)).collect();
        }
        let floor = self.learn_floor(&view);
        let (detections, rejected) = self.screened(&found, &view, &masks, floor.as_ref());
        // A stage's time is its slower band's, the allocations counted with the crop and what
        // joins the bands with the blobs.
        let us = |d: Duration| d.as_micros() as u32;
        let joined = us(t_blobs.elapsed());
        let timings = vec![
            StageTime { stage: "crop", elapsed_us: alloc_us + us(elapsed[0]) },
            StageTime { stage: "classify", elapsed_us: us(elapsed[1]) },
            StageTime { stage: "blobs", elapsed_us: us(elapsed[2]) + joined },
        ];
        VisionOutput { view, masks, detections, rejected, floor, timings, crop }
    }

    /// How many of a class's largest blobs are made detections: the checked classes look at
    /// more than they report, so that a cable larger than the ball does not push the ball out.
    fn candidates_looked_at(&self, class: &ClassParams) -> usize {
        let checked = self.cfg.checks.enabled
            && matches!(class.role, ClassRole::Ball | ClassRole::YellowGoal | ClassRole::BlueGoal);
        let n = class.max_candidates as usize;
        if checked { n + CHECKED_EXTRA } else { n }
    }

    /// The carpet of this frame, learnt from the ring just outside the robot's body (where the
    /// floor is nearest and least distorted).
    fn learn_floor(&self, view: &RgbImage) -> Option<FloorColour> {
        let (robot, mirror) = (self.cfg.robot_mask_radius_px.max(0.0), self.cfg.mirror_radius_px);
        FloorColour::learn(view, self.cfg.mirror_centre_px, robot + 4.0, robot + 0.55 * (mirror - robot))
    }

    /// The blobs as detections, each ball and goal candidate checked: those that pass ranked
    /// first to last per class, and those refused, with their reasons, ranked apart.
    fn screened(
        &self,
        found: &[Vec<Blob>],
        view: &RgbImage,
        masks: &[Mask],
        floor: Option<&FloorColour>,
    ) -> (Vec<Detection>, Vec<Rejected>) {
        let lines = self
            .cfg
            .class_with_role(ClassRole::Line)
            .filter(|&i| self.cfg.classes[i].downscale == 1.0)
            .and_then(|i| masks.get(i));
        let around = Surroundings {
            view,
            floor,
            lines,
            centre_px: self.cfg.mirror_centre_px,
            mirror_radius_px: self.cfg.mirror_radius_px,
            robot_radius_px: self.cfg.robot_mask_radius_px,
        };
        let (mut detections, mut rejected) = (Vec::new(), Vec::new());
        for (id, blobs) in found.iter().enumerate() {
            let class = &self.cfg.classes[id];
            let (mut kept, mut refused) = (0u32, 0u32);
            for b in blobs {
                let (mut d, candidate) = self.detection(id as u32, &class.name, b, class.downscale, &masks[id]);
                let checks = &self.cfg.checks;
                let reason = match class.role {
                    _ if !checks.enabled => None,
                    ClassRole::Ball => check_ball(&candidate, &around, checks),
                    ClassRole::YellowGoal | ClassRole::BlueGoal if kept > 0 => Some(Rejection::SecondGoal),
                    ClassRole::YellowGoal | ClassRole::BlueGoal => check_goal(&candidate, &around, checks),
                    ClassRole::Line | ClassRole::Other => None,
                };
                match reason {
                    None if kept >= class.max_candidates => {}
                    None => {
                        d.rank = kept;
                        kept += 1;
                        detections.push(d);
                    }
                    Some(reason) => {
                        d.rank = refused;
                        refused += 1;
                        rejected.push(Rejected { detection: d, reason });
                    }
                }
            }
        }
        (detections, rejected)
    }

    /// A blob as a detection (ranked 0) and as the checks see it.
    fn detection(&self, class_id: u32, class: &str, b: &Blob, scale: f64, mask: &Mask) -> (Detection, Candidate) {
        let centroid = [b.centroid[0] / scale, b.centroid[1] / scale];
        let dx = centroid[0] - self.cfg.mirror_centre_px[0];
        let dy = centroid[1] - self.cfg.mirror_centre_px[1];
        let (fwd, left, r) = coords::robot_direction_from_image(dx, dy);
        let floor_cm = self.cfg.dewarp.distance_cm(r);
        let params = &self.cfg.classes[class_id as usize];
        let height = params.height_cm;
        let is_goal = matches!(params.role, ClassRole::YellowGoal | ClassRole::BlueGoal);
        let raised = self.cfg.camera_height_cm.is_some_and(|h| h > 0.0) && height > 0.0;
        // A scan of the blob's box: only where a goal's far edge or a raised object's extent is
        // needed (goal boxes hold thousands of pixels).
        let radial = if is_goal || raised { radial_extent(mask, b, scale, self.cfg.mirror_centre_px) } else { [r, r] };
        let [near, far] = radial;
        let distance_cm = match self.cfg.camera_height_cm {
            // A goal's walls rise from the floor, so its centroid (high on the walls) dewarps
            // far too far; the blob's edge nearest the mirror centre is where the walls meet the
            // floor, a true floor point.
            _ if is_goal => {
                if near > self.cfg.robot_mask_radius_px + 1.0 {
                    self.cfg.dewarp.distance_cm(near)
                } else {
                    floor_cm
                }
            }
            Some(h) if h > 0.0 && height > 0.0 => {
                if near > self.cfg.robot_mask_radius_px + 1.0 {
                    self.cfg.dewarp.sphere_distance_cm(h, height, near, far)
                } else {
                    // Cut by the robot mask: its near edge is hidden, so use the centroid's ray
                    // at the object's height.
                    floor_cm * (h - height) / h
                }
            }
            _ => floor_cm,
        };
        let up = |v: u32| (f64::from(v) / scale).round() as u32;
        let axes_px = ellipse_axes(b.moments).map(|a| a / scale);
        let detection = Detection {
            class_id,
            class: class.to_string(),
            rank: 0,
            area_px: (f64::from(b.area_px) / (scale * scale)).round() as u32,
            bbox: [up(b.bbox[0]), up(b.bbox[1]), up(b.bbox[2]), up(b.bbox[3])],
            centroid_px: centroid,
            bearing_deg: coords::bearing_deg(fwd, left),
            distance_cm,
            robot_xy_cm: [fwd * distance_cm, left * distance_cm],
            axes_px,
        };
        let area_px = f64::from(detection.area_px);
        (detection, Candidate { centroid_px: centroid, axes_px, radial_px: radial, distance_cm, area_px })
    }
}

/// Smallest and largest distance (crop pixels) from the mirror centre of the mask pixels in a
/// blob's box, padded by half a pixel to the pixels' edges.
fn radial_extent(mask: &Mask, b: &Blob, scale: f64, centre: [f64; 2]) -> [f64; 2] {
    let [x0, y0, w, h] = b.bbox;
    // Squared distances compared, one square root each at the end: a blob's box holds
    // thousands of pixels.
    let (mut near, mut far) = (f64::INFINITY, 0.0f64);
    for y in y0..(y0 + h).min(mask.height) {
        let row = &mask.data[(y * mask.width) as usize..((y + 1) * mask.width) as usize];
        let cy = (f64::from(y) + 0.5) / scale - 0.5 - centre[1];
        for x in x0..(x0 + w).min(mask.width) {
            if row[x as usize] != 0 {
                let cx = (f64::from(x) + 0.5) / scale - 0.5 - centre[0];
                let r2 = cx * cx + cy * cy;
                near = near.min(r2);
                far = far.max(r2);
            }
        }
    }
    let pad = 0.5 / scale;
    if near > far { [0.0, 0.0] } else { [(near.sqrt() - pad).max(0.0), far.sqrt() + pad] }
}

/// Builds a group's spans: the pixels it classifies (inside the mirror; outside the robot if
/// every class of the group masks it) and, if only some do, the robot disc to clear.
/// Rebuilt when the crop size changes; a config change builds a new `Vision`.
fn ensure_spans(g: &mut Group, cfg: &VisionParams, view_size: [u32; 2]) {
    if g.spans.as_ref().is_none_or(|(size, _, _)| *size != view_size) {
        let masked: Vec<bool> = g.class_ids.iter().map(|&i| cfg.classes[i].robot_mask).collect();
        let (outer, robot) = (cfg.mirror_radius_px, cfg.robot_mask_radius_px);
        let all = masked.iter().all(|&m| m);
        let any = masked.iter().any(|&m| m);
        let spans = region(g.scale, view_size, cfg.mirror_centre_px, outer, if all { robot } else { -1.0 });
        // Pixels at exactly the robot radius count as robot (the annulus excludes d == inner).
        let clear =
            (any && !all).then(|| region(g.scale, view_size, cfg.mirror_centre_px, robot.min(outer) + 1e-9, -1.0));
        g.spans = Some((view_size, spans, clear));
    }
    let [w, h] = view_size;
    if g.scale != 1.0 && g.sampling.as_ref().is_none_or(|d| !d.is_for(w, h, g.scale)) {
        g.sampling = Some(Downscale::new(w, h, g.scale));
    }
}

/// Pixels of a crop of `view_size`, downscaled by `scale`, whose sampled crop pixel lies at a
/// distance d from `centre` with `inner < d < outer` (a negative `inner` means no hole).
fn region(scale: f64, view_size: [u32; 2], c: [f64; 2], outer: f64, inner: f64) -> RowSpans {
    if scale == 1.0 {
        return RowSpans::annulus(view_size[0], view_size[1], c, outer, inner);
    }
    let (w, h) = scaled_dims(view_size[0], view_size[1], scale);
    let r2_out = outer * outer;
    let r2_in = if inner < 0.0 { -1.0 } else { inner * inner };
    RowSpans::from_fn(w, h, |w, y| {
        let sy = source_index(y, scale, view_size[1]) as f64 - c[1];
        let mut spans = Vec::new();
        let mut open: Option<u32> = None;
        for x in 0..=w {
            let inside = x < w && {
                let sx = source_index(x, scale, view_size[0]) as f64 - c[0];
                let d2 = sx * sx + sy * sy;
                d2 < r2_out && d2 > r2_in
            };
            match (inside, open) {
                (true, None) => open = Some(x),
                (false, Some(x0)) => {
                    spans.push((x0, x));
                    open = None;
                }
                _ => {}
            }
        }
        spans
    })
}
