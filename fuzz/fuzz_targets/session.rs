//! A client session against an in-process server: the input is what a client sends after its
//! Hello (length-prefixed envelopes, decoded by the server's codec at the token holder's limit),
//! and each message is answered by the same dispatch the TCP connection uses, with the token,
//! against a running frame loop on a rendered still (2 fps), a config file, profiles, frame sets and
//! a recording directory. A panic anywhere, the frame thread included, is a crash.
//!
//! The runtime's clock is paused: a handler waiting up to 5 s for a frame returns as soon as the
//! runtime is idle, so one input costs microseconds, not seconds. Between inputs the config
//! (running and saved), the file and the directories go back to how they started, so a crash
//! reproduces from its input. Commands an input queued for the frame thread (a pose, odometry,
//! a capture) may still run after it, and the frame thread sees few of the configs an input puts
//! in force (they are undone within microseconds): accepted configs through the frame step are
//! the `config` target's job.
#![no_main]

use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

use bytes::BytesMut;
use libfuzzer_sys::fuzz_target;
use omicam::config::Config;
use omicam::config_edit::ConfigEditor;
use omicam::core::{ConfigStore, Core};
use omicam::net::StreamParams;
use omicam::net::handlers::{Authorised, Context, respond};
use omicam::source::ImageSource;
use omicam::world::{Renderer, Scene, Scratch};
use omicam_protocol::EnvelopeCodec;
use omicam_protocol::pb::{self, envelope::Body};
use tokio::sync::watch;
use tokio_util::codec::Decoder;

const SHIPPED: &str = include_str!("../../assets/omicam.toml");
const TOKEN: &str = "fuzz-token";

struct Harness {
    runtime: tokio::runtime::Runtime,
    core: Core,
    params: watch::Sender<StreamParams>,
    base: StreamParams,
    dir: PathBuf,
    config_path: PathBuf,
    generation: u64,
}

fn harness() -> &'static Mutex<Harness> {
    static H: OnceLock<Mutex<Harness>> = OnceLock::new();
    H.get_or_init(|| Mutex::new(Harness::start().expect("the fuzz server starts")))
}

impl Harness {
    fn start() -> Result<Self, String> {
        let dir = omicron_fuzz::scratch("session");
        std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
        let config_path = dir.join("omicam.toml");
        std::fs::write(&config_path, SHIPPED).map_err(|e| e.to_string())?;
        let cfg = Config::from_toml_str(SHIPPED, "assets/omicam.toml").map_err(|e| e.to_string())?;
        let editor = ConfigEditor::new(SHIPPED, Some(config_path.clone())).map_err(|e| e.to_string())?;
        let base = StreamParams::from_config(&cfg);
        let store = Arc::new(ConfigStore::with_editor(cfg, editor));
        // One rendered picture played as a still: rendering every frame under the fuzzer's
        // instrumentation would take most of the run.
        let still = dir.join("match-like.jpg");
        let scene = Scene::load("match-like").map_err(|e| e.to_string())?;
        let (picture, _) = Renderer::new(&scene, 1).render(scene.state(10), &mut Scratch::default());
        let jpeg = omicam::jpeg::default_codec().encode(&picture, 90).map_err(|e| e.to_string())?;
        std::fs::write(&still, jpeg).map_err(|e| e.to_string())?;
        let camera = ImageSource::open(&still, 2.0).map_err(|e| e.to_string())?;
        let core = Core::start(store, Box::new(camera)).map_err(|e| e.to_string())?;
        core.handle().recording.set_dir(dir.join("recordings"));
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .start_paused(true)
            .build()
            .map_err(|e| e.to_string())?;
        let generation = core.handle().config.generation();
        let (params, _) = watch::channel(base.clone());
        Ok(Self { runtime, core, params, base, dir, config_path, generation })
    }

    /// Puts everything an input may have changed back as it started.
    fn reset(&mut self) {
        let core = self.core.handle();
        if core.recording.is_recording() {
            core.recording.stop();
        }
        for sub in ["profiles", "framesets", "recordings"] {
            let _ = std::fs::remove_dir_all(self.dir.join(sub));
        }
        if std::fs::read_to_string(&self.config_path).ok().as_deref() != Some(SHIPPED) {
            let _ = std::fs::write(&self.config_path, SHIPPED);
        }
        let _ = std::fs::remove_file(self.dir.join("omicam.toml.bak"));
        if core.config.generation() != self.generation {
            // Reloaded from the rewritten file: the running and the saved document both go back.
            let restored = core.config.edit(|e| e.reload().map(Some));
            assert!(restored.is_ok(), "the shipped config reloads");
            self.generation = core.config.generation();
        }
        self.params.send_replace(self.base.clone());
    }

    /// Resumes a paused frame loop (after [`Harness::reset`], so a read-only config an input
    /// left cannot refuse it).
    fn resume(&mut self) {
        let core = self.core.handle();
        let authorised = Authorised::check(TOKEN, TOKEN);
        let cx = Context { core: &core, params: &self.params, class_count: 0 };
        let resume = Some(Body::SetPaused(pb::SetPaused { paused: false }));
        let _ = self.runtime.block_on(respond(resume, authorised.as_ref(), &cx));
    }

    /// Answers every message of `data` in order; whether one paused the frame loop.
    fn session(&mut self, data: &[u8]) -> bool {
        let core = self.core.handle();
        let authorised = Authorised::check(TOKEN, TOKEN);
        let class_count = core.config.get().vision.classes.len();
        let cx = Context { core: &core, params: &self.params, class_count };
        let mut codec = EnvelopeCodec::new(omicam::net::CONTROL_BYTES);
        let mut buf = BytesMut::from(data);
        let mut paused = false;
        for _ in 0..64 {
            let Ok(Some(env)) = codec.decode_eof(&mut buf) else { break };
            paused |= matches!(env.body, Some(Body::SetPaused(pb::SetPaused { paused: true })));
            let _ = self.runtime.block_on(respond(env.body, authorised.as_ref(), &cx));
        }
        paused
    }
}

fuzz_target!(|data: &[u8]| {
    let mut h = harness().lock().unwrap_or_else(|p| p.into_inner());
    let paused = h.session(data);
    h.reset();
    if paused {
        h.resume();
    }
});
