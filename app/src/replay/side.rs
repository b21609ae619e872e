//! A beside B: the frame on screen as the robot saw it (A), masks included. A recording keeps
//! A's detections but not its masks, so A's frame is made again here from the recorded picture
//! and the config recorded as in force at that frame; the step is a pure function of both, so it
//! is what the robot had. A thread of its own does it, the newest frame asked winning.

use std::sync::mpsc;
use std::sync::{Arc, Mutex};

use egui::Color32;
use omicam::core::PublishedFrame;
use omicam::net::{EncodeCache, StreamParams, encode_frame};
use omicam::record::{Recording, Restep};

use crate::clock::ClockSync;
use crate::connection::DecodedFrame;

/// What A's view asks for: a recorded frame, with these masks.
#[derive(Debug, Clone, PartialEq)]
struct Ask {
    frame: u64,
    masks: Vec<u32>,
}

/// Makes A's frames for the view beside B's.
pub struct SideBySide {
    asks: mpsc::Sender<Ask>,
    done: Arc<Mutex<Option<Result<DecodedFrame, String>>>>,
    last: Option<Ask>,
}

impl SideBySide {
    /// Starts the thread for `recording`; masks are drawn in `colours` (class id, colour).
    pub fn start(recording: Arc<Recording>, colours: Vec<(u32, Color32)>, repaint: impl Fn() + Send + 'static) -> Self {
        let (asks, rx) = mpsc::channel::<Ask>();
        let done = Arc::new(Mutex::new(None));
        let out = done.clone();
        let work = move || {
            let mut restep = Restep::default();
            while let Ok(mut ask) = rx.recv() {
                // Scrubbing asks faster than frames are made: only the newest matters.
                while let Ok(newer) = rx.try_recv() {
                    ask = newer;
                }
                let made = a_frame(&recording, &ask, &colours, &mut restep);
                *out.lock().unwrap_or_else(|p| p.into_inner()) = Some(made);
                repaint();
            }
        };
        if let Err(e) = std::thread::Builder::new().name("omicontrol-a-frame".into()).spawn(work) {
            *done.lock().unwrap_or_else(|p| p.into_inner()) = Some(Err(format!("cannot start A's thread: {e}")));
        }
        Self { asks, done, last: None }
    }

    /// Asks for recorded frame `frame` with the masks of classes `masks` (once per change).
    pub fn ask(&mut self, frame: u64, masks: &[u32]) {
        let ask = Ask { frame, masks: masks.to_vec() };
        if self.last.as_ref() != Some(&ask) {
            let _ = self.asks.send(ask.clone());
            self.last = Some(ask);
        }
    }

    /// A's newest frame, once made (or why it could not be).
    pub fn take(&self) -> Option<Result<DecodedFrame, String>> {
        self.done.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
}

/// Recorded frame `ask.frame` stepped again with the config in force then.
fn a_frame(
    recording: &Recording,
    ask: &Ask,
    colours: &[(u32, Color32)],
    restep: &mut Restep,
) -> Result<DecodedFrame, String> {
    let n = ask.frame;
    let rf = recording
        .frames
        .get(recording.position_of_frame(n))
        .filter(|f| f.frame_number == n)
        .ok_or_else(|| format!("frame {n} is not in the recording"))?;
    let (frame, _) = restep.step(recording, rf)?;
    let view = frame.vision.view.clone();
    let published = PublishedFrame::offline(frame);
    // The view's own pixels, not a JPEG of them: nothing goes over a network here.
    let params =
        StreamParams { jpeg_quality: 90, scale: 1.0, max_fps: 0.0, mask_classes: ask.masks.clone(), send_jpeg: false };
    let mut msg = encode_frame(&published, &params, &EncodeCache::default());
    msg.detections.clone_from(&rf.frame.as_ref().map_or_else(Vec::new, |f| f.detections.clone()));
    if let Some(f) = &rf.frame {
        msg.localisation.clone_from(&f.localisation);
    }
    let mut d = crate::connection::decode_frame(msg, colours, &ClockSync::default())?;
    d.image = egui::ColorImage::from_rgb([view.width as usize, view.height as usize], &view.data);
    d.rgb = Arc::new(view);
    Ok(d)
}
