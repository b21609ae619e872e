//! The network side: the TCP server that streams frames and takes requests, and an embedded
//! server for the app's demo mode and tests.

mod admission;
mod compute_budget;
mod connection;
mod costmap;
mod encode;
pub mod handlers;
mod pacer;
mod pixels;
mod server;

pub use admission::{
    CONTROL_BYTES, HANDSHAKE_BUDGET, PRE_HELLO_BYTES, REQUEST_BURST, REQUESTS_PER_S, WATCHER_BYTES, loggable,
};
pub use compute_budget::{
    ComputeBudget, WATCHER_BURST_S, WATCHER_CORE_SHARE, WATCHER_STREAM_BURST_S, WATCHER_STREAM_SHARE,
};
pub use connection::ConnectionError;
pub use costmap::{DEFAULT_STEP_CM, DEFAULT_WINDOW_CM};
pub use encode::{EncodeCache, StreamParams, encode_frame};
pub use server::run;

use std::net::SocketAddr;
use std::sync::Arc;

use tokio_util::sync::CancellationToken;

use crate::config::Config;
use crate::core::{ConfigStore, Core};
use crate::source::FrameSource;

/// A complete server (frame loop + TCP) running on its own threads; stops when dropped.
pub struct EmbeddedServer {
    addr: SocketAddr,
    token: String,
    shutdown: CancellationToken,
    thread: Option<std::thread::JoinHandle<()>>,
    core: Core,
}

impl EmbeddedServer {
    /// Binds `addr` (use port 0 for any free port) and starts serving `source` with `config`
    /// (no file behind it) and a fresh random token.
    pub fn start(config: Config, source: Box<dyn FrameSource>, addr: SocketAddr) -> std::io::Result<Self> {
        Self::start_with(Arc::new(ConfigStore::new(config)), source, addr, crate::token::generate()?)
    }

    /// Starts serving with a prepared config store (e.g. one editing a file) and token.
    pub fn start_with(
        store: Arc<ConfigStore>,
        source: Box<dyn FrameSource>,
        addr: SocketAddr,
        token: String,
    ) -> std::io::Result<Self> {
        let core = Core::start(store, source)?;
        let std_listener = std::net::TcpListener::bind(addr)?;
        std_listener.set_nonblocking(true)?;
        let addr = std_listener.local_addr()?;
        let shutdown = CancellationToken::new();
        let handle = core.handle();
        let cancel = shutdown.clone();
        let server_token = token.clone();
        let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
        let thread = std::thread::Builder::new().name("omicam-net".into()).spawn(move || {
            runtime.block_on(async move {
                match tokio::net::TcpListener::from_std(std_listener) {
                    Ok(listener) => {
                        if let Err(e) = run(listener, handle, cancel, server_token).await {
                            tracing::error!("embedded server stopped: {e}");
                        }
                    }
                    Err(e) => tracing::error!("embedded server cannot listen: {e}"),
                }
            });
        })?;
        Ok(Self { addr, token, shutdown, thread: Some(thread), core })
    }

    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The running core (its config, frames and recording slot).
    pub fn core(&self) -> crate::core::CoreHandle {
        self.core.handle()
    }

    /// The token that lets a client change this server.
    pub fn token(&self) -> &str {
        &self.token
    }
}

impl Drop for EmbeddedServer {
    fn drop(&mut self) {
        self.shutdown.cancel();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
