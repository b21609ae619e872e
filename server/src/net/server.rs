//! The accept loop: one task per client, admission by [`super::admission`], shutdown broadcast to all.

use std::sync::Arc;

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
        let cfg = core.config.get();
        let (address, pending) = match shared.admission.connect(peer.ip(), &cfg.server) {
            Ok(slots) => slots,
            Err(why) => {
                // Refusals are what a flood looks like: logged quietly, answered briefly.
                tracing::debug!("{peer}: refused: {why}");
                tracker.spawn(refuse(stream, why));
                continue;
            }
        };
        let (core, shared, shutdown) = (core.clone(), shared.clone(), shutdown.clone());
        tracker.spawn(async move {
            let _address = address;
            match serve_client(stream, peer, core, shared.clone(), shutdown, pending).await {
                Ok(()) => tracing::info!("{peer}: disconnected"),
                Err(e) => tracing::warn!("{peer}: dropped: {e}"),
            }
        });
    }
    tracker.close();
    tracker.wait().await;
    Ok(())
}
