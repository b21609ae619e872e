//! A recording as the replay view reads it: one row of figures per recorded frame (what the
//! robot saw and believed) and the moments worth jumping to, from the recorded events plus
//! what the app finds itself (config changes, the ball seen and unseen, gaps). Pure data.

use omicam::record::{Recording, kind};
use omicam_protocol::pb;

/// What a marker on the timeline stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum MarkerKind {
    /// The localiser lost the robot.
    Lost,
    /// It found itself again.
    Relocalised,
    /// The pose jumped more than 20 cm in a frame.
    Jump,
    /// A new config took effect.
    Config,
    /// The ball came into view.
    BallSeen,
    /// The ball went out of view.
    BallUnseen,
    /// The camera stopped (or came back).
    Camera,
    /// Frames missing from the recording.
    Gap,
    /// Recording started or stopped, a config saved.
    Other,
}

impl MarkerKind {
    /// Every kind, in legend order.
    pub const ALL: [MarkerKind; 9] = [
        MarkerKind::Lost,
        MarkerKind::Relocalised,
        MarkerKind::Jump,
        MarkerKind::Config,
        MarkerKind::BallSeen,
        MarkerKind::BallUnseen,
        MarkerKind::Camera,
        MarkerKind::Gap,
        MarkerKind::Other,
    ];

    /// Its name in the legend and filters.
    pub fn name(self) -> &'static str {
        match self {
            MarkerKind::Lost => "lost",
            MarkerKind::Relocalised => "relocalised",
            MarkerKind::Jump => "jump > 20 cm",
            MarkerKind::Config => "config change",
            MarkerKind::BallSeen => "ball seen",
            MarkerKind::BallUnseen => "ball unseen",
            MarkerKind::Camera => "camera",
            MarkerKind::Gap => "gap",
            MarkerKind::Other => "other",
        }
    }

    fn of_event(kind_name: &str) -> MarkerKind {
        match kind_name {
            kind::LOST => MarkerKind::Lost,
            kind::RELOCALISED => MarkerKind::Relocalised,
            kind::JUMP => MarkerKind::Jump,
            kind::CONFIG_CHANGED => MarkerKind::Config,
            kind::CAMERA_LOST | kind::CAMERA_BACK => MarkerKind::Camera,
            _ => MarkerKind::Other,
        }
    }
}

/// One moment on the timeline.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// What happened.
    pub kind: MarkerKind,
    /// The frame it happened on.
    pub frame_number: u64,
    /// Seconds from the recording's start.
    pub time_s: f64,
    /// What the recording or the app says about it.
    pub text: String,
}

/// One recorded frame's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePoint {
    /// The robot's frame number.
    pub frame_number: u64,
    /// Seconds from the recording's start.
    pub time_s: f64,
    /// The fused pose (x, y cm; heading deg), when the robot had one.
    pub pose: Option<[f64; 3]>,
    /// Its standard deviations.
    pub sigma: [f64; 3],
    /// Tracking, lost or relocalised.
    pub status: pb::LocaliserStatus,
    /// The ball's distance (cm) and bearing (deg), when seen.
    pub ball: Option<[f64; 2]>,
    /// Mean robust cost per point of the fix.
    pub cost: f64,
    /// Line points on lines.
    pub inliers: u32,
    /// Per-stage time, ms, in [`Timeline::stage_names`] order (NaN where absent).
    pub stages_ms: Vec<f64>,
    /// Whether the recording kept this frame's picture.
    pub has_image: bool,
}

/// A whole recording's figures and markers.
#[derive(Debug, Clone, Default)]
pub struct Timeline {
    /// Per frame, in frame order.
    pub points: Vec<FramePoint>,
    /// Every marker, in time order.
    pub markers: Vec<Marker>,
    /// The first frame's capture time, µs since the epoch.
    pub start_us: u64,
    /// Seconds from the first frame to the last.
    pub duration_s: f64,
    /// The stages timed, in the order the figures hold them.
    pub stage_names: Vec<String>,
}

/// A gap is this many recorded frame periods without a frame.
const GAP_PERIODS: f64 = 3.0;

impl Timeline {
    /// Reads a recording's frames, events and configs.
    pub fn of(recording: &Recording) -> Timeline {
        let start_us = recording.frames.first().map_or(0, |f| f.capture_us);
        let secs = |us: u64| us.saturating_sub(start_us) as f64 / 1e6;
        let ball_class = recording
            .configs
            .first()
            .and_then(|c| omicam::record::config_from_record(c).ok())
            .and_then(|c| c.class_with_role(omicam::vision::ClassRole::Ball))
            .map(|i| i as u32);
        let mut stage_names: Vec<String> = Vec::new();
        for f in recording.frames.iter().filter_map(|f| f.frame.as_ref()).take(50) {
            for s in f.stats.iter().flat_map(|s| &s.stages) {
                if !stage_names.contains(&s.stage) {
                    stage_names.push(s.stage.clone());
                }
            }
        }
        let mut points = Vec::with_capacity(recording.frames.len());
        let mut markers = Vec::new();
        let mut ball_was = None;
        for rf in &recording.frames {
            let Some(f) = &rf.frame else { continue };
            let loc = f.localisation.as_ref();
            let ball =
                ball_class.and_then(|id| f.detections.iter().find(|d| d.class_id == id && d.rank == 0 && d.visible));
            let time_s = secs(rf.capture_us);
            let seen = ball.is_some();
            if ball_was.is_some_and(|was| was != seen) {
                let (kind, text) = if seen {
                    (MarkerKind::BallSeen, "the ball came into view")
                } else {
                    (MarkerKind::BallUnseen, "the ball went out of view")
                };
                markers.push(Marker { kind, frame_number: rf.frame_number, time_s, text: text.into() });
            }
            ball_was = Some(seen);
            let mut stages_ms = vec![f64::NAN; stage_names.len()];
            for s in f.stats.iter().flat_map(|s| &s.stages) {
                if let Some(i) = stage_names.iter().position(|n| *n == s.stage) {
                    stages_ms[i] = f64::from(s.elapsed_us) / 1000.0;
                }
            }
            points.push(FramePoint {
                frame_number: rf.frame_number,
                time_s,
                pose: loc
                    .and_then(|l| l.pose)
                    .map(|p| [f64::from(p.x_cm), f64::from(p.y_cm), f64::from(p.heading_deg)]),
                sigma: loc.map_or([0.0; 3], |l| {
                    [f64::from(l.sigma_x_cm), f64::from(l.sigma_y_cm), f64::from(l.sigma_heading_deg)]
                }),
                status: loc
                    .and_then(|l| pb::LocaliserStatus::try_from(l.status).ok())
                    .unwrap_or(pb::LocaliserStatus::Unspecified),
                ball: ball.map(|d| [f64::from(d.distance_cm), f64::from(d.bearing_deg)]),
                cost: loc.map_or(0.0, |l| f64::from(l.cost)),
                inliers: loc.map_or(0, |l| l.inliers),
                stages_ms,
                has_image: rf.image.is_some(),
            });
        }
        // Gaps: several frame periods (the median spacing) with nothing recorded.
        let mut spacing: Vec<f64> = points.windows(2).map(|w| w[1].time_s - w[0].time_s).collect();
        spacing.sort_by(f64::total_cmp);
        if let Some(&median) = spacing.get(spacing.len() / 2)
            && median > 0.0
        {
            for w in points.windows(2) {
                let dt = w[1].time_s - w[0].time_s;
                if dt > GAP_PERIODS * median {
                    markers.push(Marker {
                        kind: MarkerKind::Gap,
                        frame_number: w[1].frame_number,
                        time_s: w[0].time_s,
                        text: format!(
                            "{:.2} s with no frame (frames {} to {})",
                            dt, w[0].frame_number, w[1].frame_number
                        ),
                    });
                }
            }
        }
        for e in &recording.events {
            markers.push(Marker {
                kind: MarkerKind::of_event(&e.kind),
                frame_number: e.frame_number,
                time_s: secs(e.time_us),
                text: if e.message.is_empty() {
                    e.kind.replace('_', " ")
                } else {
                    format!("{}: {}", e.kind.replace('_', " "), e.message)
                },
            });
        }
        for c in recording.configs.iter().skip(1) {
            let time_s = points
                .iter()
                .find(|p| p.frame_number >= c.effective_frame)
                .map_or_else(|| secs(start_us), |p| p.time_s);
            markers.push(Marker {
                kind: MarkerKind::Config,
                frame_number: c.effective_frame,
                time_s,
                text: format!("config generation {} in force", c.generation),
            });
        }
        markers.sort_by(|a, b| a.time_s.total_cmp(&b.time_s).then(a.frame_number.cmp(&b.frame_number)));
        let duration_s = points.last().map_or(0.0, |p| p.time_s);
        Timeline { points, markers, start_us, duration_s, stage_names }
    }

    /// The figures of frame `n`.
    pub fn point(&self, n: u64) -> Option<&FramePoint> {
        self.points.binary_search_by_key(&n, |p| p.frame_number).ok().map(|i| &self.points[i])
    }

    /// The frame nearest `time_s` seconds from the start.
    pub fn frame_at(&self, time_s: f64) -> Option<u64> {
        let i = self.points.partition_point(|p| p.time_s < time_s);
        let candidates = [i.checked_sub(1), Some(i)];
        candidates
            .into_iter()
            .flatten()
            .filter_map(|i| self.points.get(i))
            .min_by(|a, b| (a.time_s - time_s).abs().total_cmp(&(b.time_s - time_s).abs()))
            .map(|p| p.frame_number)
    }

    /// The first marker after frame `n` (or the last before it, `forward` false) of a kind
    /// `shown` accepts.
    pub fn next_marker(&self, n: u64, forward: bool, shown: impl Fn(MarkerKind) -> bool) -> Option<&Marker> {
        if forward {
            self.markers.iter().filter(|m| shown(m.kind)).find(|m| m.frame_number > n)
        } else {
            self.markers.iter().rev().filter(|m| shown(m.kind)).find(|m| m.frame_number < n)
        }
    }
}

/// At most about `max` points of a series for drawing: each bucket of consecutive points keeps
/// its lowest and highest (in time order), so a one-frame spike stays visible on a 45-minute
/// plot that would otherwise draw 160,000 points a frame.
pub fn decimate(points: Vec<[f64; 2]>, max: usize) -> Vec<[f64; 2]> {
    let buckets = (max / 2).max(1);
    if points.len() <= max.max(2) {
        return points;
    }
    let size = points.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets);
    for chunk in points.chunks(size) {
        let lo = chunk.iter().enumerate().min_by(|a, b| a.1[1].total_cmp(&b.1[1])).map_or(0, |(i, _)| i);
        let hi = chunk.iter().enumerate().max_by(|a, b| a.1[1].total_cmp(&b.1[1])).map_or(0, |(i, _)| i);
        let (first, second) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[first]);
        if second != first {
            out.push(chunk[second]);
        }
    }
    out
}

/// A time from the start as a game clock, `mm:ss.s`.
pub fn clock(time_s: f64) -> String {
    let t = time_s.max(0.0);
    let minutes = (t / 60.0).floor();
    format!("{:02}:{:04.1}", minutes as u64, t - minutes * 60.0)
}

pub use omicam::record::parse_clock;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_spikes_and_order_and_leaves_short_series_alone() {
        let short: Vec<[f64; 2]> = (0..10).map(|i| [f64::from(i), 0.0]).collect();
        assert_eq!(decimate(short.clone(), 100), short);
        let mut long: Vec<[f64; 2]> = (0..100_000).map(|i| [f64::from(i), 1.0]).collect();
        long[54_321][1] = 50.0;
        long[7][1] = -3.0;
        let d = decimate(long, 2000);
        assert!(d.len() <= 2000, "{}", d.len());
        assert!(d.windows(2).all(|w| w[0][0] < w[1][0]), "in time order");
        assert!(d.contains(&[54_321.0, 50.0]) && d.contains(&[7.0, -3.0]), "spikes kept");
    }

    #[test]
    fn clocks_print_and_parse_back() {
        assert_eq!(clock(0.0), "00:00.0");
        assert_eq!(clock(75.25), "01:15.2");
        assert_eq!(clock(3599.9), "59:59.9");
        assert_eq!(parse_clock("01:15.2"), Some(75.2));
        assert_eq!(parse_clock(" 42.5 "), Some(42.5));
        assert_eq!(parse_clock("2:00"), Some(120.0));
        assert_eq!(parse_clock("-3"), None);
        assert_eq!(parse_clock("one minute"), None);
    }

    fn point(n: u64, t: f64) -> FramePoint {
        FramePoint {
            frame_number: n,
            time_s: t,
            pose: None,
            sigma: [0.0; 3],
            status: pb::LocaliserStatus::Tracking,
            ball: None,
            cost: 0.0,
            inliers: 0,
            stages_ms: Vec::new(),
            has_image: true,
        }
    }

    #[test]
    fn markers_are_found_forward_and_back_by_kind_and_frames_by_time() {
        let marker = |kind, n: u64| Marker { kind, frame_number: n, time_s: n as f64 / 10.0, text: String::new() };
        let t = Timeline {
            points: (1..=100).map(|n| point(n, n as f64 / 10.0)).collect(),
            markers: vec![marker(MarkerKind::Lost, 20), marker(MarkerKind::Jump, 30), marker(MarkerKind::Lost, 60)],
            ..Default::default()
        };
        let lost = |k| k == MarkerKind::Lost;
        assert_eq!(t.next_marker(0, true, lost).map(|m| m.frame_number), Some(20));
        assert_eq!(t.next_marker(20, true, lost).map(|m| m.frame_number), Some(60));
        assert_eq!(t.next_marker(20, true, |_| true).map(|m| m.frame_number), Some(30));
        assert_eq!(t.next_marker(60, false, lost).map(|m| m.frame_number), Some(20));
        assert!(t.next_marker(60, true, lost).is_none());
        assert_eq!(t.frame_at(4.26), Some(43));
        assert_eq!(t.frame_at(99.0), Some(100));
        assert_eq!(t.point(43).map(|p| p.time_s), Some(4.3));
    }
}
