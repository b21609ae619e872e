//! What the app's kittest tests share: a real omicam server editing a real config file, an app
//! connected to it, and stepping the UI while the network runs on its own threads.
#![allow(dead_code)] // not every part is used yet

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use egui::{Event, Modifiers, PointerButton, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use omicam::config::Config;
use omicam::config_edit::ConfigEditor;
use omicam::core::ConfigStore;
use omicam::net::EmbeddedServer;
use omicam::source::FrameSource;
use omicontrol::OmicontrolApp;
use omicontrol::recent::RecentRobots;
use omicontrol::robot::RobotScreen;

/// The token every test robot takes.
pub const TOKEN: &str = "test-token";

/// A server on a loopback port editing `omicam.toml` in its own temp dir (removed on drop).
pub struct Robot {
    /// The server.
    pub server: EmbeddedServer,
    /// Its config, read directly to assert what the server ends with.
    pub store: Arc<ConfigStore>,
    /// The temp dir holding the config file.
    pub dir: std::path::PathBuf,
}

impl Robot {
    /// A robot whose config file holds `text`, playing `source`.
    pub fn start(tag: &str, text: &str, source: Box<dyn FrameSource>) -> Robot {
        Robot::start_with_files(tag, text, &[], source)
    }

    /// As [`Robot::start`], with `files` (name, contents) written next to the config first.
    pub fn start_with_files(tag: &str, text: &str, files: &[(&str, &str)], source: Box<dyn FrameSource>) -> Robot {
        let dir = std::env::temp_dir().join(format!("omicontrol-test-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        for (name, contents) in files {
            std::fs::write(dir.join(name), contents).expect("file written");
        }
        let path = dir.join("omicam.toml");
        std::fs::write(&path, text).expect("config written");
        let cfg = Config::load(&path).expect("a valid config");
        let editor = ConfigEditor::new(text, Some(path)).expect("editor");
        let store = Arc::new(ConfigStore::with_editor(cfg, editor));
        let server =
            EmbeddedServer::start_with(store.clone(), source, SocketAddr::from(([127, 0, 0, 1], 0)), TOKEN.into())
                .expect("server starts");
        Robot { server, store, dir }
    }

    /// A robot with the shipped config playing a built-in scene at `fps`.
    pub fn scene(tag: &str, scene: &str, fps: f64) -> Robot {
        let source = omicam::source::SyntheticCamera::open(scene, Some(fps)).expect("built-in scene");
        Robot::start(tag, omicam::config::DEFAULT_CONFIG_TOML, Box::new(source))
    }

    /// The server's running value of `key`, as TOML.
    pub fn value(&self, key: &str) -> String {
        self.store.read(|e| e.get(key)).unwrap_or_else(|p| panic!("{key}: {}", p.reason))
    }

    /// The server's running config.
    pub fn config(&self) -> Arc<Config> {
        self.store.get()
    }
}

impl Drop for Robot {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The app's robot screen; the test fails, saying so, if the app is on the connect screen.
pub fn robot_screen(app: &OmicontrolApp) -> &RobotScreen {
    app.robot().expect("a robot screen (the app is on the connect screen)")
}

/// The app's robot screen, mutably.
pub fn robot_screen_mut(app: &mut OmicontrolApp) -> &mut RobotScreen {
    app.robot_mut().expect("a robot screen (the app is on the connect screen)")
}

/// An app of `size` connected to `robot` with `token`, once frames and the config session are up.
pub fn connected(robot: &Robot, token: &str, size: [f32; 2]) -> Harness<'static, OmicontrolApp> {
    let app =
        OmicontrolApp::new(RecentRobots::load(Some(robot.dir.join("app").join("recent.json")))).expect("app starts");
    let mut h = Harness::builder().with_size(size).build_ui_state(|ui, app: &mut OmicontrolApp| app.draw(ui), app);
    let ctx = h.ctx.clone();
    h.state_mut().connect_with_token(&ctx, robot.server.addr().to_string(), token.into(), false);
    step_until(&mut h, "the camera view and the config session", |app| {
        robot_screen(app).camera.frames_shown >= 3
            && robot_screen(app).session.as_ref().is_some_and(|s| !s.path.is_empty())
    });
    h
}

/// Steps the UI until `done` or a 20 s deadline.
pub fn step_until(h: &mut Harness<'_, OmicontrolApp>, what: &str, done: impl Fn(&OmicontrolApp) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while !done(h.state()) {
        assert!(Instant::now() < deadline, "timed out waiting for: {what}");
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    h.step();
}

/// Pauses the robot with the Pause button and steps until the frame it holds is on screen, so
/// what the test samples is what the robot re-processes.
pub fn pause(h: &mut Harness<'_, OmicontrolApp>) -> u64 {
    h.get_by_label("Pause").click();
    step_until(h, "the robot paused and its held frame on screen", |app| {
        robot_screen(app)
            .session
            .as_ref()
            .and_then(|s| s.held_frame)
            .is_some_and(|held| robot_screen(app).camera.frame_number() >= held)
    });
    let held = robot_screen(h.state()).session.as_ref().and_then(|s| s.held_frame).unwrap_or(0);
    assert!(held > 0, "the robot holds a frame");
    held
}

/// Runs `f` with a client of our own connected to `robot` (no token: it only reads).
fn with_client<T>(robot: &Robot, f: impl AsyncFnOnce(&mut omicam::client::Client) -> T) -> T {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
    rt.block_on(async {
        let mut c =
            omicam::client::Client::connect(&robot.server.addr().to_string(), "test", None, Duration::from_secs(5))
                .await
                .expect("connects");
        f(&mut c).await
    })
}

/// The newest frame the robot streams, over a socket of our own.
pub fn server_frame(robot: &Robot) -> omicam_protocol::pb::Frame {
    with_client(robot, async |c| c.next_frame().await.expect("a frame"))
}

/// The robot's raw pixel at crop pixel `px` of frame `frame`, asked for over a socket of our own.
pub fn raw_pixel(robot: &Robot, px: [u32; 2], frame: u64) -> [u8; 3] {
    use omicam_protocol::pb::{self, envelope::Body};
    let rect = pb::Rect { x: px[0], y: px[1], width: 1, height: 1 };
    let ask = Body::GetPixels(pb::GetPixels { rect: Some(rect), max_pixels: 0, frame_number: frame });
    match with_client(robot, async |c| c.request(ask).await.expect("reply")) {
        Body::Pixels(p) => {
            assert_eq!(p.frame_number, frame, "the robot answered for the frame asked for");
            [p.rgb[0], p.rgb[1], p.rgb[2]]
        }
        other => panic!("expected Pixels of frame {frame}, got {other:?}"),
    }
}

/// Steps until every request has been answered and no edit waits to be sent.
pub fn settle(h: &mut Harness<'_, OmicontrolApp>) {
    step_until(h, "edits acknowledged", |app| robot_screen(app).session.as_ref().is_some_and(|s| s.settled()));
}

/// A click at `pos` with `modifiers` held over the whole click, as a hand does.
pub fn click_at(h: &mut Harness<'_, OmicontrolApp>, pos: Pos2, modifiers: Modifiers) {
    h.event(Event::ModifiersChanged(modifiers));
    h.event(Event::PointerMoved(pos));
    h.step();
    for pressed in [true, false] {
        h.event(Event::PointerButton { pos, button: PointerButton::Primary, pressed, modifiers });
    }
    h.step();
    h.event(Event::ModifiersChanged(Modifiers::NONE));
    h.run_steps(2);
}

/// A primary-button drag from `from` to `to` in eight moves.
pub fn drag(h: &mut Harness<'_, OmicontrolApp>, from: Pos2, to: Pos2) {
    h.event(Event::PointerMoved(from));
    h.step();
    h.drag_at(from);
    h.step();
    for i in 1..=8 {
        h.event(Event::PointerMoved(from + (to - from) * (i as f32 / 8.0)));
        h.step();
    }
    h.drop_at(to);
    h.step();
}
