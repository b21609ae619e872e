//! The moments a reviewer jumps to, found as frames are recorded: the localiser losing itself
//! or relocalising, a pose jumping further in one frame than a robot can move.

use omicam_protocol::pb;

/// A fused pose moving further than this between consecutive frames is a kidnap-like jump.
pub const JUMP_CM: f32 = 20.0;

/// Kinds of event, as written in `EventRecord.kind`.
pub mod kind {
    /// The localiser has no pose.
    pub const LOST: &str = "lost";
    /// The localiser found itself again (a global search replaced the track).
    pub const RELOCALISED: &str = "relocalised";
    /// The fused pose moved more than [`super::JUMP_CM`] in one frame.
    pub const JUMP: &str = "jump";
    /// This recording began.
    pub const RECORDING_STARTED: &str = "recording_started";
    /// This recording ended.
    pub const RECORDING_STOPPED: &str = "recording_stopped";
    /// The camera stopped delivering frames.
    pub const CAMERA_LOST: &str = "camera_lost";
    /// The camera delivers again.
    pub const CAMERA_BACK: &str = "camera_back";
    /// The running config was written to its file.
    pub const CONFIG_SAVED: &str = "config_saved";
    /// A new config was put in force.
    pub const CONFIG_CHANGED: &str = "config_changed";
    /// A pipeline step panicked; the server rebuilt it (and went back to the last good config).
    pub const STEP_FAILED: &str = "step_failed";
}

/// Follows the localisation frame to frame.
#[derive(Debug, Default)]
pub struct EventDetector {
    status: Option<i32>,
    pose: Option<(f32, f32)>,
}

impl EventDetector {
    /// The events this frame starts.
    pub fn frame(&mut self, frame: &pb::Frame) -> Vec<pb::EventRecord> {
        let mut out = Vec::new();
        let Some(loc) = frame.localisation.as_ref() else { return out };
        let event = |kind: &str, message: String| pb::EventRecord {
            kind: kind.into(),
            frame_number: frame.frame_number,
            time_us: frame.capture_timestamp_us,
            message,
        };
        if self.status != Some(loc.status) {
            if loc.status == pb::LocaliserStatus::Lost as i32 {
                out.push(event(kind::LOST, format!("lost after {} of {} line points fitted", loc.inliers, loc.points)));
            } else if loc.status == pb::LocaliserStatus::Relocalised as i32 {
                out.push(event(kind::RELOCALISED, format!("relocalised by {}", loc.method)));
            }
        }
        self.status = Some(loc.status);
        let pose = loc.pose.map(|p| (p.x_cm, p.y_cm));
        if let (Some(a), Some(b)) = (self.pose, pose) {
            let d = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
            if d > JUMP_CM {
                out.push(event(
                    kind::JUMP,
                    format!("pose jumped {d:.0} cm, ({:.0}, {:.0}) to ({:.0}, {:.0})", a.0, a.1, b.0, b.1),
                ));
            }
        }
        self.pose = pose;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(n: u64, status: pb::LocaliserStatus, xy: Option<(f32, f32)>) -> pb::Frame {
        pb::Frame {
            frame_number: n,
            localisation: Some(pb::Localisation {
                status: status as i32,
                pose: xy.map(|(x_cm, y_cm)| pb::Pose { x_cm, y_cm, heading_deg: 0.0 }),
                ..Default::default()
            }),
            ..Default::default()
        }
    }

    #[test]
    fn reports_each_change_of_status_once_and_jumps_over_20_cm() {
        use pb::LocaliserStatus::*;
        let mut d = EventDetector::default();
        let frames = [
            frame(1, Tracking, Some((0.0, 0.0))),
            frame(2, Tracking, Some((15.0, 0.0))),
            frame(3, Lost, None),
            frame(4, Lost, None),
            frame(5, Relocalised, Some((100.0, 0.0))),
            frame(6, Tracking, Some((100.0, 25.0))),
        ];
        let kinds: Vec<(u64, String)> =
            frames.iter().flat_map(|f| d.frame(f)).map(|e| (e.frame_number, e.kind)).collect();
        let want = [(3, kind::LOST), (5, kind::RELOCALISED), (6, kind::JUMP)];
        assert_eq!(kinds, want.map(|(n, k)| (n, k.to_string())));
    }
}
