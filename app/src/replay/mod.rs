//! Reviewing a recording after a game: the recording read for its timeline and figures, where
//! the replay server is in it, seeks sent one at a time (a scrub sends the newest position when
//! the last seek landed), and A/B re-runs with another config in the background.

mod ab;
mod side;
mod timeline;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use omicam::record::Recording;

pub use ab::{AbResult, AbRun, ClassDifference};
pub use side::SideBySide;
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
    /// The part marked for export (first and last frame; either may be open).
    pub range: (Option<u64>, Option<u64>),
    /// Where a marked part is saved as a recording of its own.
    pub cut_to: String,
    /// Show A (the frame as the robot saw it, masks remade) beside B (the live re-run).
    pub beside: bool,
    /// Venue profiles found beside the recording: name and file.
    pub profiles: Vec<(String, PathBuf)>,
    /// The name B is saved under as a venue profile.
    pub profile_name: String,
    /// Other robots in the app that take edits: their index and name (kept up by the app).
    pub targets: Vec<(usize, String)>,
    /// B's sections to put in force on another robot: its index and the TOML (the app sends it).
    pub send_b: Option<(usize, String)>,
}

/// A robot's directory for a recording in it: the parent of `recordings/`, else the file's own.
fn robot_dir(recording: &Path) -> PathBuf {
    let dir = recording.parent().unwrap_or(Path::new("."));
    match dir.file_name() {
        Some(n) if n == "recordings" => dir.parent().unwrap_or(Path::new(".")).to_path_buf(),
        _ => dir.to_path_buf(),
    }
}

/// Venue profiles in the robot directory of `recording`, by name.
pub(crate) fn profiles_near(recording: &Path) -> Vec<(String, PathBuf)> {
    let Ok(entries) = std::fs::read_dir(robot_dir(recording).join("profiles")) else { return Vec::new() };
    let mut out: Vec<(String, PathBuf)> = entries
        .filter_map(Result::ok)
        .filter_map(|e| {
            let path = e.path();
            let name = path.file_name()?.to_str()?.strip_suffix(".toml")?.to_string();
            Some((name, path))
        })
        .collect();
    out.sort();
    out
}

/// Converts frames `part` (or all) of `recording` to a Rerun file; says what it converted.
fn export_part(recording: &Recording, part: Option<(u64, u64)>, to: &Path) -> Result<String, String> {
    let Some((a, b)) = part else {
        export_whole(recording, to)?;
        return Ok("the whole recording".into());
    };
    omicam::record::with_part(recording, a, b, |part| export_whole(part, to)).map(|_| format!("frames {a} to {b}"))
}

/// One recording to a Rerun file: drawn with Rerun's SDK (the `rerun` feature), else converted
/// by the `rerun` command.
fn export_whole(recording: &Recording, to: &Path) -> Result<(), String> {
    #[cfg(feature = "rerun")]
    return omicam::record::export_drawn(recording, to, |_, _| {}).map(|_| ());
    #[cfg(not(feature = "rerun"))]
    omicam::record::export_rrd(recording.path(), to).map(|_| ())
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
            range: (None, None),
            cut_to: dir.join(format!("{stem}-part.mcap")).display().to_string(),
            beside: false,
            profiles: profiles_near(path),
            profile_name: String::new(),
            targets: Vec::new(),
            send_b: None,
        }
    }

    /// Reads the venue profiles beside the recording again (after saving one).
    pub fn refresh_profiles(&mut self) {
        self.profiles = profiles_near(&self.path);
    }

    /// The marked part as first and last frame numbers (an open end is the recording's end).
    pub fn marked(&self) -> Option<(u64, u64)> {
        let (a, b) = self.range;
        if a.is_none() && b.is_none() {
            return None;
        }
        let first = self.timeline.points.first().map_or(0, |p| p.frame_number);
        let last = self.timeline.points.last().map_or(0, |p| p.frame_number);
        let (a, b) = (a.unwrap_or(first), b.unwrap_or(last));
        Some((a.min(b), a.max(b)))
    }

    /// Where the robot this recording came from keeps its venue profiles: `profiles/` beside its
    /// config, which is the parent of its `recordings/` directory.
    pub fn profiles_dir(&self) -> PathBuf {
        robot_dir(&self.path).join("profiles")
    }

    /// B from `text`, a whole config or a venue profile (only `[vision]` and `[stream]`), which
    /// then replaces those sections of the config recorded as in force at frame `n`.
    pub fn b_from(&self, text: &str, origin: &str, n: u64) -> Result<String, String> {
        let table: toml::Table = toml::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
        if !table.keys().all(|k| omicam::profiles::SECTIONS.contains(&k.as_str())) {
            return Ok(text.to_string());
        }
        let base = self.recording.config_at(n).ok_or("the recording holds no config")?;
        let mut editor = omicam::config_edit::ConfigEditor::new(&base.toml, None).map_err(|e| e.to_string())?;
        editor.replace_sections(text, origin).map_err(|e| e.to_string())?;
        Ok(editor.text())
    }

    /// Writes the marked part (or the whole) to `to` as a recording of its own.
    pub fn cut(&self, to: &Path) -> Result<String, String> {
        let (a, b) = self.marked().ok_or("mark the part's start or end first (I and O)")?;
        let s = omicam::record::cut(&self.recording, a, b, to).map_err(|e| e.to_string())?;
        Ok(format!(
            "frames {a} to {b} ({} frames, {:.1} MB) written to {}",
            s.frames,
            s.bytes as f64 / 1e6,
            to.display()
        ))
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

    /// Starts converting the recording (the marked part, when one is) to a Rerun file at `to`
    /// on a thread of its own.
    pub fn export_rrd(&mut self, to: &Path) {
        let (tx, rx) = std::sync::mpsc::channel();
        let (recording, to, part) = (self.recording.clone(), to.to_path_buf(), self.marked());
        std::thread::spawn(move || {
            let outcome = match export_part(&recording, part, &to) {
                Ok(what) => {
                    (false, format!("wrote {what} to {} (open it with `rerun {}`)", to.display(), to.display()))
                }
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
