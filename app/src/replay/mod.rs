//! Reviewing a recording after a game: the recording read for its timeline and figures, where
//! the replay server is in it, seeks sent one at a time (a scrub sends the newest position when
//! the last seek landed), and A/B re-runs with another config in the background.

mod ab;
mod timeline;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use omicam::record::Recording;

pub use ab::{AbResult, AbRun, ClassDifference};
pub use timeline::{FramePoint, Marker, MarkerKind, Timeline, clock, decimate, parse_clock};

/// An open recording under review.
pub struct Review {
    /// The file.
    pub path: PathBuf,
    /// The recording, indexed (shared with the replay server's source).
    pub recording: Arc<Recording>,
    /// Its figures and markers.
    pub timeline: Timeline,
    /// Said once on opening: a cut tail, frames without pictures.
    pub notice: Option<String>,
    /// The A/B re-run in progress or done.
    pub ab: Option<AbRun>,
    /// Kinds of marker shown and jumped between.
    pub shown: std::collections::BTreeSet<MarkerKind>,
    /// Also jump between frames where A and B differ.
    pub jump_differences: bool,
    /// The time typed into "go to".
    pub typed_time: String,
    /// Where a B config file is typed.
    pub b_file: String,
    /// Where B is saved.
    pub save_b_to: String,
    /// Where the plots' range is exported.
    pub csv_to: String,
    /// The last export or save, and whether it failed.
    pub message: Option<(bool, String)>,
    /// The plots under the views are open.
    pub plots: bool,
    /// Where the Rerun file is exported.
    pub rrd_to: String,
    /// An export to Rerun in progress: its outcome arrives here.
    pub exporting: Option<std::sync::mpsc::Receiver<(bool, String)>>,
}

impl Review {
    /// Reviews `recording`, read from `path`.
    pub fn new(path: &Path, recording: Arc<Recording>) -> Self {
        let timeline = Timeline::of(&recording);
        let mut notes = Vec::new();
        if let Some(t) = &recording.tail {
            notes.push(format!(
                "the recording's end was cut ({}): {} bytes after the last complete chunk are missing; the {} frames before it open",
                t.reason,
                t.bytes_dropped,
                recording.frames.len()
            ));
        }
        let without = timeline.points.iter().filter(|p| !p.has_image).count();
        if without > 0 {
            notes.push(format!(
                "{without} of {} frames have no picture and are skipped when playing",
                timeline.points.len()
            ));
        }
        let stem = path.file_stem().map_or_else(|| "recording".into(), |s| s.to_string_lossy().to_string());
        let dir = path.parent().unwrap_or(Path::new("."));
        Self {
            path: path.to_path_buf(),
            recording,
            timeline,
            notice: (!notes.is_empty()).then(|| notes.join("; ")),
            ab: None,
            shown: MarkerKind::ALL
                .into_iter()
                .filter(|k| !matches!(k, MarkerKind::BallSeen | MarkerKind::BallUnseen))
                .collect(),
            jump_differences: false,
            typed_time: String::new(),
            b_file: String::new(),
            save_b_to: dir.join(format!("{stem}-b.toml")).display().to_string(),
            csv_to: dir.join(format!("{stem}.csv")).display().to_string(),
            message: None,
            plots: true,
            rrd_to: dir.join(format!("{stem}.rrd")).display().to_string(),
            exporting: None,
        }
    }

    /// The next (or previous) frame to jump to from `n`: a shown marker, or with
    /// `jump_differences` a frame where A and B differ, whichever comes first.
    pub fn next_stop(&self, n: u64, forward: bool) -> Option<u64> {
        let marker = self.timeline.next_marker(n, forward, |k| self.shown.contains(&k)).map(|m| m.frame_number);
        let diff = if self.jump_differences {
            self.ab.as_ref().and_then(AbRun::result).and_then(|r| {
                let d = &r.differing;
                if forward { d.iter().copied().find(|&f| f > n) } else { d.iter().rev().copied().find(|&f| f < n) }
            })
        } else {
            None
        };
        match (marker, diff) {
            (Some(a), Some(b)) => Some(if forward { a.min(b) } else { a.max(b) }),
            (a, b) => a.or(b),
        }
    }

    /// Where the frame `n` picture goes: beside the recording.
    pub fn png_path(&self, n: u64) -> String {
        let stem = self.path.file_stem().map_or_else(|| "recording".into(), |s| s.to_string_lossy().to_string());
        self.path.with_file_name(format!("{stem}-frame{n}.png")).display().to_string()
    }

    /// Starts converting the recording to a Rerun file at `to` on a thread of its own.
    pub fn export_rrd(&mut self, to: &Path) {
        let (tx, rx) = std::sync::mpsc::channel();
        let (from, to) = (self.path.clone(), to.to_path_buf());
        std::thread::spawn(move || {
            let outcome = match omicam::record::export_rrd(&from, &to) {
                Ok(_) => (false, format!("wrote {} (open it with `rerun {}`)", to.display(), to.display())),
                Err(e) => (true, e),
            };
            let _ = tx.send(outcome);
        });
        self.exporting = Some(rx);
        self.message = Some((false, "converting to a Rerun file…".into()));
    }

    /// Takes the outcome of an export, once it is done.
    pub fn poll_export(&mut self) {
        if let Some(rx) = &self.exporting
            && let Ok(outcome) = rx.try_recv()
        {
            self.message = Some(outcome);
            self.exporting = None;
        }
    }

    /// Writes the figures of frames `from..=to` as CSV to `path` (atomically).
    pub fn export_csv(&self, path: &Path, from: u64, to: u64) -> std::io::Result<usize> {
        let t = &self.timeline;
        let b = self.ab.as_ref().and_then(AbRun::result);
        let mut out = String::from(
            "frame,time_s,status,x_cm,y_cm,heading_deg,sigma_x_cm,sigma_y_cm,sigma_heading_deg,ball_distance_cm,ball_bearing_deg,cost,inliers",
        );
        for s in &t.stage_names {
            out.push_str(&format!(",{s}_ms"));
        }
        if b.is_some() {
            out.push_str(",b_x_cm,b_y_cm,b_heading_deg,b_ball_distance_cm,b_cost");
        }
        out.push('\n');
        let num = |v: Option<f64>| v.filter(|v| v.is_finite()).map_or(String::new(), |v| format!("{v:.3}"));
        let mut rows = 0;
        for p in t.points.iter().filter(|p| p.frame_number >= from && p.frame_number <= to) {
            let status = format!("{:?}", p.status).to_lowercase();
            out.push_str(&format!("{},{:.6},{status}", p.frame_number, p.time_s));
            for v in [p.pose.map(|q| q[0]), p.pose.map(|q| q[1]), p.pose.map(|q| q[2])] {
                out.push_str(&format!(",{}", num(v)));
            }
            for v in p.sigma {
                out.push_str(&format!(",{}", num(Some(v))));
            }
            out.push_str(&format!(",{},{}", num(p.ball.map(|b| b[0])), num(p.ball.map(|b| b[1]))));
            out.push_str(&format!(",{},{}", num(Some(p.cost)), p.inliers));
            for v in &p.stages_ms {
                out.push_str(&format!(",{}", num(Some(*v))));
            }
            if let Some(b) = b {
                let q = b.timeline.point(p.frame_number);
                let pose = q.and_then(|q| q.pose);
                for v in [pose.map(|q| q[0]), pose.map(|q| q[1]), pose.map(|q| q[2])] {
                    out.push_str(&format!(",{}", num(v)));
                }
                out.push_str(&format!(",{},{}", num(q.and_then(|q| q.ball).map(|b| b[0])), num(q.map(|q| q.cost))));
            }
            out.push('\n');
            rows += 1;
        }
        omicam::atomic_file::write(path, out.as_bytes())?;
        Ok(rows)
    }
}
