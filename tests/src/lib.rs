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
