//! The accept loop: one task per client, a cap on clients, shutdown broadcast to all.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;

use super::connection::{Shared, refuse, serve_client};
use crate::core::CoreHandle;

/// Serves clients on an already bound listener until `shutdown` is cancelled; `token` is what
/// a client must send in Hello to change the robot.
///
/// Taking a bound listener lets tests bind port 0 and read the port back. A failing connection
/// is logged in its own task and never stops the listener.
pub async fn run(
    listener: TcpListener,
    core: CoreHandle,
    shutdown: CancellationToken,
    token: String,
) -> std::io::Result<()> {
    let shared = Arc::new(Shared { token, ..Shared::default() });
    let tracker = tokio_util::task::TaskTracker::new();
    loop {
        let (stream, peer) = tokio::select! {
            _ = shutdown.cancelled() => break,
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Typically EMFILE; back off instead of spinning.
                    tracing::warn!("accept failed: {e}");
                    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        let max = core.config.get().server.max_clients;
        if shared.clients.load(Ordering::Acquire) >= max {
            tracing::warn!("{peer}: refused, already serving {max} clients (server.max_clients)");
            tracker.spawn(refuse(stream, format!("server is full: it serves at most {max} clients")));
            continue;
        }
        shared.clients.fetch_add(1, Ordering::AcqRel);
        let (core, shared, shutdown) = (core.clone(), shared.clone(), shutdown.clone());
        tracker.spawn(async move {
            match serve_client(stream, peer, core, shared.clone(), shutdown).await {
                Ok(()) => tracing::info!("{peer}: disconnected"),
                Err(e) => tracing::warn!("{peer}: dropped: {e}"),
            }
            shared.clients.fetch_sub(1, Ordering::AcqRel);
        });
    }
    tracker.close();
    tracker.wait().await;
    Ok(())
}
