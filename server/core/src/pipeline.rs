//! One frame's whole step: from the camera image and what else the robot reported since the last
//! frame to masks, detections and the localisation with all of its evidence.
//!
//! This is the one place where the vision meets the tracker. The server's frame loop, `omicam
//! localise`, `omicam calibrate-lines`, `omicam bench`, the scene tracker behind
//! `bench-localise`, the benches and the app's calibration call [`Pipeline::step`]; a replay
//! feeds it recorded [`FrameInput`]s and recorded config changes at the frames where they
//! happened, and gets the same [`ProcessedFrame`]s back, bit for bit but for the timings.

use std::sync::Arc;
use std::time::Instant;

use crate::config::Config;
use crate::coords::{OdometryDelta, Pose};
use crate::field::FieldModel;
use crate::frame::{CropRect, EncodedImage, RgbImage};
use crate::localise::{Motion, Step, Tracker, TrackerParams};
use crate::parallel::{Parallel, Serial};
use crate::vision::{ClassRole, ClassifyError, DewarpModel, StageTime, Vision, VisionOutput, VisionParams};

/// Everything one step takes: the picture and what the robot reported since the last one.
#[derive(Debug, Clone)]
pub struct FrameInput {
    /// The camera frame, decoded; shared, not copied, by what keeps it (the frame a paused robot
    /// holds, a recording's writer).
    pub image: Arc<RgbImage>,
    /// The camera's own compressed bytes of `image`, when it delivered compressed ones: not
    /// used by the step, carried for recordings (which keep them instead of re-encoding).
    pub encoded: Option<EncodedImage>,
    /// The part of `image` that was decoded when only a part was (a JPEG decoded for the crop
    /// alone, [`crate::jpeg::decode_region`]): outside it the pixels are black. `None`: all.
    pub decoded: Option<CropRect>,
    /// Sequential number from 1.
    pub frame_number: u64,
    /// Capture wall clock, µs since the Unix epoch.
    pub capture_us: u64,
    /// Odometry since the previous frame (the source's and the robot's, merged).
    pub odometry: Option<OdometryDelta>,
    /// Absolute IMU heading, degrees, if reported.
    pub imu_heading_deg: Option<f64>,
    /// Where a user placed the robot before this frame, if they did.
    pub placed: Option<Pose>,
    /// A user asked for the pose to be dropped and found again by the global search (applied
    /// before `placed`).
    pub relocalise: bool,
    /// The same picture as the previous step (a paused robot re-processing its held frame after
    /// an edit): it teaches the localiser nothing new, so the last localisation is kept unless
    /// the robot was placed or its localiser rebuilt.
    pub repeat: bool,
}

impl FrameInput {
    /// A fresh camera frame with nothing else reported.
    pub fn new(image: RgbImage, frame_number: u64, capture_us: u64) -> Self {
        Self::shared(Arc::new(image), frame_number, capture_us)
    }

    /// As [`FrameInput::new`], on a picture that something else holds too (a repeated frame's).
    pub fn shared(image: Arc<RgbImage>, frame_number: u64, capture_us: u64) -> Self {
        Self {
            image,
            encoded: None,
            decoded: None,
            frame_number,
            capture_us,
            odometry: None,
            imu_heading_deg: None,
            placed: None,
            relocalise: false,
            repeat: false,
        }
    }
}

/// Everything one step produced.
#[derive(Debug, Clone)]
pub struct ProcessedFrame {
    /// The input's frame number.
    pub frame_number: u64,
    /// The input's capture time, µs since the epoch.
    pub capture_us: u64,
    /// Camera frame size.
    pub source_size: [u32; 2],
    /// Mirror centre (crop pixels) and radius in force for this frame.
    pub mirror: [f64; 3],
    /// Masks, detections, the cropped view and per-stage timings (localisation included).
    pub vision: VisionOutput,
    /// Self-localisation with its evidence, when enabled.
    pub localisation: Option<Step>,
    /// Generation of the config that produced this frame.
    pub config_generation: u64,
    /// Time for the whole step, µs.
    pub total_us: u32,
}

/// Why a config cannot be put in force.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The classes do not compile.
    #[error("vision: {0}")]
    Vision(#[from] ClassifyError),
}

/// The parts of a config the tracker is built from: a change elsewhere (a threshold) keeps it.
/// Classes count by role, since that is how the localiser finds them.
#[derive(Debug, PartialEq)]
struct TrackerInputs {
    enabled: bool,
    field: String,
    tracker: TrackerParams,
    crop: CropRect,
    mirror: [f64; 4],
    dewarp: DewarpModel,
    roles: Vec<ClassRole>,
}

impl TrackerInputs {
    fn of(cfg: &Config, vision: &VisionParams, tracker: TrackerParams) -> Self {
        let v = vision;
        TrackerInputs {
            enabled: cfg.localisation.enabled,
            field: cfg.field_source(),
            tracker,
            crop: v.crop,
            mirror: [v.mirror_centre_px[0], v.mirror_centre_px[1], v.mirror_radius_px, v.robot_mask_radius_px],
            dewarp: v.dewarp.clone(),
            roles: v.classes.iter().map(|c| c.role).collect(),
        }
    }
}

/// The vision and the tracker compiled for one config, stepped frame by frame.
pub struct Pipeline {
    config: Arc<Config>,
    generation: u64,
    vision: Vision,
    tracker: Option<Tracker>,
    tracker_built_for: TrackerInputs,
    last_localisation: Option<Step>,
    field: Option<FieldModel>,
    parallel: Arc<dyn Parallel>,
}

impl Pipeline {
    /// Compiles a validated config (generation `generation`, as the config store counts).
    pub fn new(config: Arc<Config>, generation: u64) -> Result<Self, PipelineError> {
        Self::build(config, generation, None)
    }

    /// The pipeline with localisation off, for tools that need only masks and detections.
    pub fn vision_only(config: &Config) -> Result<Self, PipelineError> {
        let mut config = config.clone();
        config.localisation.enabled = false;
        Self::build(Arc::new(config), 1, None)
    }

    /// As [`Pipeline::new`], localising on `field` instead of the config's `localisation.field`
    /// (a synthetic scene's own field).
    pub fn with_field(config: Arc<Config>, generation: u64, field: FieldModel) -> Result<Self, PipelineError> {
        Self::build(config, generation, Some(field))
    }

    fn build(config: Arc<Config>, generation: u64, field: Option<FieldModel>) -> Result<Self, PipelineError> {
        let params = VisionParams::from(&config.vision);
        let vision = Vision::new(&params)?;
        let inputs = TrackerInputs::of(&config, &params, TrackerParams::from(&config.localisation));
        let tracker = build_tracker(&config, &params, &inputs.tracker, field.as_ref(), None);
        Ok(Self {
            config,
            generation,
            vision,
            tracker,
            tracker_built_for: inputs,
            last_localisation: None,
            field,
            parallel: Arc::new(Serial),
        })
    }

    /// Puts a config in force from the next step, rebuilding only the stages whose parameters
    /// changed (a threshold edit keeps the tracker and its pose). On an error the previous
    /// config stays in force.
    pub fn set_config(&mut self, config: Arc<Config>, generation: u64) -> Result<(), PipelineError> {
        let params = VisionParams::from(&config.vision);
        self.vision = self.vision.rebuilt(&params)?;
        let inputs = TrackerInputs::of(&config, &params, TrackerParams::from(&config.localisation));
        if inputs != self.tracker_built_for {
            self.tracker = build_tracker(&config, &params, &inputs.tracker, self.field.as_ref(), self.tracker.as_ref());
            self.tracker_built_for = inputs;
            self.last_localisation = None;
        }
        self.config = config;
        self.generation = generation;
        Ok(())
    }

    /// The config in force.
    pub fn config(&self) -> &Arc<Config> {
        &self.config
    }

    /// Its generation.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Whether a localiser runs (localisation enabled and its field loaded).
    pub fn localising(&self) -> bool {
        self.tracker.is_some()
    }

    /// What the localiser matches against, when localising.
    pub fn cost_model(&self) -> Option<crate::localise::CostModel> {
        self.tracker.as_ref().map(|t| t.localiser().cost_model())
    }

    /// The tracker, when localising.
    pub fn tracker(&self) -> Option<&Tracker> {
        self.tracker.as_ref()
    }

    /// Lends the pipeline threads to split its vision over (the caller's pool); results are the
    /// same as without.
    pub fn set_parallel(&mut self, parallel: Arc<dyn Parallel>) {
        self.parallel = parallel;
    }

    /// What the vision is split over.
    pub fn parallel(&self) -> Arc<dyn Parallel> {
        self.parallel.clone()
    }

    /// How many threads the vision is split over.
    pub fn threads(&self) -> usize {
        self.parallel.threads()
    }

    /// The input's picture with every pixel of this config's crop: itself, unless it was decoded
    /// for another crop (a frame decoded ahead of a crop edit, a held frame re-run after one);
    /// then decoded again from its bytes for this one.
    fn covering(&self, input: &FrameInput) -> Arc<RgbImage> {
        let crop = self.config.vision.crop.clamped(input.image.width, input.image.height);
        match (&input.decoded, &input.encoded) {
            (Some(done), Some(bytes)) if !done.contains(&crop) && bytes.format == crate::frame::ImageFormat::Jpeg => {
                // The bytes decoded once already; should they fail now, the part there is will do.
                crate::jpeg::decode_region(&bytes.bytes, crop).map_or_else(|_| input.image.clone(), Arc::new)
            }
            _ => input.image.clone(),
        }
    }

    /// Runs every stage on one frame.
    pub fn step(&mut self, input: &FrameInput) -> ProcessedFrame {
        let par = self.parallel.clone();
        let mut out = None;
        // On the pool, so the splits inside are cheap.
        par.install(&mut || out = Some(self.step_here(input, &*par)));
        out.unwrap_or_else(|| self.step_here(input, &Serial))
    }

    fn step_here(&mut self, input: &FrameInput, par: &dyn Parallel) -> ProcessedFrame {
        let started = Instant::now();
        let image = self.covering(input);
        let mut vision = self.vision.process_on(&image, par);
        let keep = input.repeat && input.placed.is_none() && !input.relocalise && self.last_localisation.is_some();
        let localisation = if keep {
            self.last_localisation.clone()
        } else {
            self.tracker.as_mut().map(|t| {
                if input.relocalise {
                    t.relocalise();
                }
                if let Some(pose) = input.placed {
                    t.set_pose(pose);
                }
                let motion = Motion { odometry: input.odometry, imu_heading_deg: input.imu_heading_deg };
                let step = t.step(&vision, &motion);
                vision.timings.push(StageTime { stage: "localise", elapsed_us: step.time_us as u32 });
                step
            })
        };
        self.last_localisation.clone_from(&localisation);
        let v = self.vision.params();
        ProcessedFrame {
            frame_number: input.frame_number,
            capture_us: input.capture_us,
            source_size: [input.image.width, input.image.height],
            mirror: [v.mirror_centre_px[0], v.mirror_centre_px[1], v.mirror_radius_px],
            vision,
            localisation,
            config_generation: self.generation,
            total_us: started.elapsed().as_micros() as u32,
        }
    }
}

/// Builds the tracker for a config (on `field` if given), keeping the pose of the previous one.
fn build_tracker(
    cfg: &Config,
    vision: &VisionParams,
    tracker: &TrackerParams,
    field: Option<&FieldModel>,
    old: Option<&Tracker>,
) -> Option<Tracker> {
    if !cfg.localisation.enabled {
        return None;
    }
    let field = match field {
        Some(f) => Ok(f.clone()),
        None => cfg.load_field(),
    };
    match field {
        Ok(field) => {
            let mut t = Tracker::new(field, vision, tracker);
            if let Some(old) = old {
                t.carry_over(old);
            }
            Some(t)
        }
        Err(e) => {
            tracing::error!("localisation.field: {e}; localisation is off");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::parallel::{InTurn, Parallel, Spawned};
    use crate::vision::{ClassDef, ClassTable};

    // Here rather than in `vision/`, which takes its parameters and never the config schema.

    /// A colour of class `k` alone, found on a grid of colours.
    fn colour_of(params: &VisionParams, k: usize) -> [u8; 3] {
        let defs: Vec<ClassDef> = params.classes.iter().map(|c| c.def.clone()).collect();
        let table = ClassTable::compile(&defs).expect("compiles");
        let grid = (0..=255u8).step_by(5);
        grid.clone()
            .flat_map(|r| grid.clone().flat_map(move |g| (0..=255u8).step_by(5).map(move |b| [r, g, b])))
            .find(|&c| table.classes_of(c) == 1 << k)
            .expect("a colour of the class alone")
    }

    #[test]
    fn the_vision_in_bands_gives_what_one_pass_gives_bit_for_bit() {
        let mut params = VisionParams::from(&Config::default().vision);
        // The pattern's ring of the ball's colour is no ball: the bands are compared, not the checks.
        params.checks.enabled = false;
        // A downscaled group beside the full-size one, and a class masking the robot beside
        // others that do not.
        params.classes[1].downscale = 0.5;
        params.classes[0].robot_mask = false;
        params.classes[0].min_area_px = 1;
        params.classes[0].max_candidates = 50;
        let crop = params.crop;
        let (w, h) = (crop.x + crop.width + 7, crop.y + crop.height + 5);
        let colours: Vec<[u8; 3]> = (0..params.classes.len()).map(|k| colour_of(&params, k)).collect();
        let mut frame = RgbImage::new(w, h);
        let [cx, cy] = [crop.x as f64 + params.mirror_centre_px[0], crop.y as f64 + params.mirror_centre_px[1]];
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                let d = dx.hypot(dy);
                // A ring and a disc across the middle row (where a two-band split cuts), a
                // stripe for each other class, and specks.
                let k = if (d - 0.5 * params.mirror_radius_px).abs() < 2.0
                    || (dx - 0.7 * params.mirror_radius_px).hypot(dy) < 12.0
                    || (x * 31 + y * 17) % 97 == 0
                {
                    Some(0)
                } else if (x as i64 - y as i64).rem_euclid(90) < 4 {
                    Some(1 + (x as usize / 90) % (params.classes.len() - 1))
                } else {
                    None
                };
                let i = (y * w + x) as usize * 3;
                frame.data[i..i + 3].copy_from_slice(&k.map_or([10, 90, 20], |k| colours[k]));
            }
        }
        for flips in [(false, false), (true, false), (false, true), (true, true)] {
            (params.flip_horizontal, params.flip_vertical) = flips;
            let mut vision = Vision::new(&params).expect("compiles");
            let one = vision.process(&frame);
            assert!(one.detections.iter().any(|d| d.class_id == 0 && d.area_px > 500), "{flips:?}: the ring");
            // In turn (one worker takes the others' segments, going up them) and on threads
            // racing for the chunks.
            let pars: [(&str, &dyn Parallel); 5] = [
                ("in turn", &InTurn(2)),
                ("in turn", &InTurn(3)),
                ("threads", &Spawned(2)),
                ("threads", &Spawned(3)),
                ("threads", &Spawned(4)),
            ];
            for (how, par) in pars {
                let threads = par.threads();
                for _ in 0..if how == "threads" { 5 } else { 1 } {
                    let split = vision.process_on(&frame, par);
                    assert!(split.view == one.view, "{flips:?} {how} {threads}: the view");
                    assert!(split.masks == one.masks, "{flips:?} {how} {threads}: the masks");
                    assert_eq!(split.detections, one.detections, "{flips:?} {how} {threads}: the detections");
                }
            }
        }
    }
}
