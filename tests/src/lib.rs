//! Harness for end-to-end tests: start a real omicam server on a loopback port, connect real
//! clients over TCP.

use std::net::SocketAddr;
use std::time::Duration;

use omicam::client::Client;
use omicam::config::Config;
use omicam::net::EmbeddedServer;
use omicam::source::SyntheticCamera;

/// Serialises the streaming tests of one binary: each runs a 30-60 fps server that encodes
/// frames, and eight of them at once on a 2-core machine would test the scheduler instead.
pub async fn serial() -> tokio::sync::MutexGuard<'static, ()> {
    static LOCK: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
    LOCK.lock().await
}

/// Starts a server with the synthetic camera at `fps` on 127.0.0.1:0.
pub fn start_server(fps: f64) -> EmbeddedServer {
    start_server_with(Config::default(), fps)
}

/// Starts a server with a given config and the synthetic camera.
pub fn start_server_with(config: Config, fps: f64) -> EmbeddedServer {
    EmbeddedServer::start(config, Box::new(SyntheticCamera::new(fps)), SocketAddr::from(([127, 0, 0, 1], 0)))
        .expect("embedded server starts")
}

/// Connects a client with default stream settings.
pub async fn connect(addr: SocketAddr) -> Client {
    Client::connect(&addr.to_string(), "e2e", None, Duration::from_secs(5)).await.expect("client connects")
}

/// Starts a server with the default config playing a synthetic scene at `fps`.
pub fn start_scene(scene: &str, fps: f64) -> EmbeddedServer {
    let camera = SyntheticCamera::open(scene, Some(fps)).expect("built-in scene");
    EmbeddedServer::start(Config::default(), Box::new(camera), SocketAddr::from(([127, 0, 0, 1], 0)))
        .expect("embedded server starts")
}

/// Starts a server editing the config file at `path` (which must hold a valid config), with
/// `token`, playing a synthetic scene at `fps`.
pub fn start_with_file(path: &std::path::Path, token: &str, scene: &str, fps: f64) -> EmbeddedServer {
    let text = std::fs::read_to_string(path).expect("config file");
    let cfg = Config::from_toml_str(&text, &path.display().to_string()).expect("valid config");
    let editor = omicam::config_edit::ConfigEditor::new(&text, Some(path.to_path_buf())).expect("editor");
    let store = std::sync::Arc::new(omicam::core::ConfigStore::with_editor(cfg, editor));
    let camera = SyntheticCamera::open(scene, Some(fps)).expect("built-in scene");
    EmbeddedServer::start_with(store, Box::new(camera), SocketAddr::from(([127, 0, 0, 1], 0)), token.to_string())
        .expect("embedded server starts")
}

/// Connects a client that sends `token`.
pub async fn connect_with_token(addr: SocketAddr, token: &str) -> Client {
    Client::connect_with_token(&addr.to_string(), "e2e", token, None, Duration::from_secs(5))
        .await
        .expect("client connects")
}

/// Writes a rendered `match-like` frame as a q95 JPEG in a temp dir of its own; returns the
/// file (its dir is the caller's to remove).
pub fn rendered_still(tag: &str) -> std::path::PathBuf {
    use omicam::world::{Renderer, Scene, Scratch};
    let dir = std::env::temp_dir().join(format!("omicron-still-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let scene = Scene::load("match-like").expect("scene");
    let (img, _) = Renderer::new(&scene, 1).render(scene.state(10), &mut Scratch::default());
    let path = dir.join("frame.jpg");
    let jpeg = omicam::jpeg::default_codec().encode(&img, 95).expect("encodes");
    std::fs::write(&path, jpeg).expect("written");
    path
}

/// Starts a server with the default config serving the image file at `path` at `fps`: a camera
/// whose frames cost only the vision, so a test of the network is not a test of the renderer.
pub fn start_still(path: &std::path::Path, fps: f64) -> EmbeddedServer {
    let source =
        omicam::source::open(&omicam::source::SourceSpec::Image(path.to_path_buf()), Some(fps)).expect("image source");
    EmbeddedServer::start(Config::default(), source, SocketAddr::from(([127, 0, 0, 1], 0)))
        .expect("embedded server starts")
}

/// Waits up to `bound` for the server to close `stream` (a read gives end of file or an error),
/// reading and discarding whatever it sends first; true if it closed.
pub async fn closed_by_server(stream: &mut tokio::net::TcpStream, bound: Duration) -> bool {
    use tokio::io::AsyncReadExt;
    let mut buf = vec![0u8; 64 * 1024];
    tokio::time::timeout(bound, async {
        loop {
            match stream.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(_) => continue,
            }
        }
    })
    .await
    .is_ok()
}
