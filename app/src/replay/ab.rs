//! A/B: the recording re-run with config B through the server's offline re-run (the one
//! `omicam replay` runs), on a thread of its own with progress, then compared frame by frame
//! with what the robot recorded (A).

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};

use omicam::config::Config;
use omicam::record::{Comparison, Recording, differences, rerun};
use omicam_protocol::pb;

use super::Timeline;

/// Per class: frames where only B, only A, or both but differently detect it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClassDifference {
    /// The class's name.
    pub class: String,
    /// Frames where B sees it (its best candidate) and A does not.
    pub b_only: u64,
    /// Frames where A sees it and B does not.
    pub a_only: u64,
    /// Frames whose detections of it differ in any way.
    pub differing: u64,
}

/// What a finished A/B run found.
#[derive(Debug)]
pub struct AbResult {
    /// The offline re-run's own summary (what `omicam replay --json` prints).
    pub comparison: Comparison,
    /// B's figures and markers, read back from the re-run's recording.
    pub timeline: Timeline,
    /// Frames where A and B differ (detections or pose), in order.
    pub differing: Vec<u64>,
    /// Per class, in class order.
    pub by_class: Vec<ClassDifference>,
    /// B's recording (removed when the run is dropped).
    pub out: PathBuf,
    /// B itself, as TOML.
    pub config_toml: String,
}

/// A re-run in progress or done.
pub struct AbRun {
    /// What B is ("the edited config", a file name).
    pub label: String,
    done: Arc<AtomicU64>,
    total: Arc<AtomicU64>,
    outcome: Arc<OnceLock<Result<AbResult, String>>>,
    out: PathBuf,
}

impl Drop for AbRun {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.out);
    }
}

impl AbRun {
    /// Starts re-running `recording` with the config `config_toml` (B).
    pub fn start(recording: Arc<Recording>, config_toml: String, label: String) -> Self {
        static RUNS: AtomicU64 = AtomicU64::new(0);
        let n = RUNS.fetch_add(1, Ordering::Relaxed);
        let out = std::env::temp_dir().join(format!("omicontrol-ab-{}-{n}.mcap", std::process::id()));
        let _ = std::fs::remove_file(&out);
        let done = Arc::new(AtomicU64::new(0));
        let total = Arc::new(AtomicU64::new(recording.frames.len() as u64));
        let outcome = Arc::new(OnceLock::new());
        let (d, t, o, path) = (done.clone(), total.clone(), outcome.clone(), out.clone());
        let work = move || {
            let result = run(&recording, &config_toml, &path, &d, &t);
            let _ = o.set(result);
        };
        if let Err(e) = std::thread::Builder::new().name("omicontrol-ab".into()).spawn(work) {
            let _ = outcome.set(Err(format!("cannot start the re-run: {e}")));
        }
        Self { label, done, total, outcome, out }
    }

    /// Frames re-run so far and in all.
    pub fn progress(&self) -> (u64, u64) {
        (self.done.load(Ordering::Relaxed), self.total.load(Ordering::Relaxed))
    }

    /// Whether it is still running.
    pub fn running(&self) -> bool {
        self.outcome.get().is_none()
    }

    /// The result, once done.
    pub fn result(&self) -> Option<&AbResult> {
        self.outcome.get().and_then(|r| r.as_ref().ok())
    }

    /// Why it failed, if it did.
    pub fn error(&self) -> Option<&str> {
        self.outcome.get().and_then(|r| r.as_ref().err()).map(String::as_str)
    }
}

fn run(
    recording: &Recording,
    config_toml: &str,
    out: &std::path::Path,
    done: &AtomicU64,
    total: &AtomicU64,
) -> Result<AbResult, String> {
    let config = Config::from_toml_str(config_toml, "config B").map_err(|e| e.to_string())?;
    let classes: Vec<String> = config.vision.classes.iter().map(|c| c.name.clone()).collect();
    let comparison = rerun(recording, Some(config), Some(out), |d, t| {
        done.store(d, Ordering::Relaxed);
        total.store(t, Ordering::Relaxed);
    })
    .map_err(|e| e.to_string())?;
    let b = Recording::open(out).map_err(|e| e.to_string())?;
    let timeline = Timeline::of(&b);
    let mut differing = Vec::new();
    let mut by_class: Vec<ClassDifference> =
        classes.iter().map(|c| ClassDifference { class: c.clone(), b_only: 0, a_only: 0, differing: 0 }).collect();
    let sees =
        |f: &pb::Frame, id: usize| f.detections.iter().any(|d| d.class_id as usize == id && d.rank == 0 && d.visible);
    for bf in &b.frames {
        let Some(bm) = &bf.frame else { continue };
        let i = recording.position_of_frame(bf.frame_number);
        let Some(am) =
            recording.frames.get(i).filter(|f| f.frame_number == bf.frame_number).and_then(|f| f.frame.as_ref())
        else {
            continue;
        };
        let (classes_differing, pose) = differences(am, bm, &classes);
        if !classes_differing.is_empty() || pose.is_some() {
            differing.push(bf.frame_number);
        }
        for (id, row) in by_class.iter_mut().enumerate() {
            let (a, b) = (sees(am, id), sees(bm, id));
            row.b_only += u64::from(b && !a);
            row.a_only += u64::from(a && !b);
            row.differing += u64::from(classes_differing.contains(&row.class));
        }
    }
    Ok(AbResult {
        comparison,
        timeline,
        differing,
        by_class,
        out: out.to_path_buf(),
        config_toml: config_toml.to_string(),
    })
}
