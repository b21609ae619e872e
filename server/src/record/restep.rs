//! A recorded frame's step made again: its picture through the pipeline with the config the
//! recording holds as in force at that frame. What a recording does not keep (masks, the
//! cropped view) comes back this way, exactly, since the step is a pure function of both.

use std::sync::Arc;

use super::{RecordedFrame, Recording, config_from_record};
use crate::config::Config;
use crate::core::{FrameInput, Pipeline, ProcessedFrame};

/// Re-steps recorded frames, keeping the pipeline while the recorded config stays the same.
#[derive(Default)]
pub struct Restep {
    pipeline: Option<(u64, Pipeline)>,
}

impl Restep {
    /// Frame `rf` of `recording` stepped again, and the config it ran with when that differs
    /// from the previous call's. A frame recorded without its picture cannot be.
    pub fn step(
        &mut self,
        recording: &Recording,
        rf: &RecordedFrame,
    ) -> Result<(ProcessedFrame, Option<Arc<Config>>), String> {
        let n = rf.frame_number;
        let at = rf.image.ok_or_else(|| format!("frame {n} was recorded without its picture"))?;
        let rec = recording.config_at(n).ok_or("the recording holds no config")?;
        let mut changed = None;
        if self.pipeline.as_ref().is_none_or(|(g, _)| *g != rec.generation) {
            let cfg = Arc::new(config_from_record(rec)?);
            let p = Pipeline::new(cfg.clone(), rec.generation).map_err(|e| e.to_string())?;
            self.pipeline = Some((rec.generation, p));
            changed = Some(cfg);
        }
        let encoded = recording.image(at).map_err(|e| e.to_string())?;
        let image = crate::source::decode_recorded(&encoded).map_err(|e| format!("frame {n}: {e}"))?;
        let Some((_, p)) = self.pipeline.as_mut() else { return Err("no pipeline".into()) };
        Ok((p.step(&FrameInput::new(image, n, rf.capture_us)), changed))
    }
}
