//! `omicam serve --rerun-connect` / `--rerun-save`: the published frames drawn in Rerun, by a
//! task of their own that takes the newest frame when it is ready for one (a slow viewer costs
//! frames in Rerun, never in the frame loop).

use anyhow::Result;
use omicam::core::CoreHandle;

use super::serve::RecordArgs;

/// What keeps the live logging going; dropping it stops it.
pub struct Live(Option<tokio::task::JoinHandle<()>>);

impl Drop for Live {
    fn drop(&mut self) {
        if let Some(t) = self.0.take() {
            t.abort();
        }
    }
}

/// Starts logging the frame loop's frames to Rerun when the flags ask for it (inside the
/// server's runtime).
#[cfg(feature = "rerun")]
pub fn start(args: &RecordArgs, core: CoreHandle) -> Result<Live> {
    use omicam::record::{RerunLog, RerunTarget};
    let target = match (&args.rerun_connect, &args.rerun_save) {
        (Some(url), _) => RerunTarget::Connect((!url.is_empty()).then_some(url.as_str())),
        (None, Some(path)) => RerunTarget::Save(path),
        (None, None) => return Ok(Live(None)),
    };
    let config = core.config.get();
    let mut log = RerunLog::open(&config.server.robot_name, target).map_err(anyhow::Error::msg)?;
    log.config(&config).map_err(anyhow::Error::msg)?;
    let period_us = if args.rerun_images > 0.0 { (1e6 / args.rerun_images) as u64 } else { u64::MAX };
    let log = std::sync::Arc::new(std::sync::Mutex::new(log));
    let mut frames = core.frames.clone();
    let store = core.config.clone();
    tracing::info!("drawing frames in Rerun, pictures at {} per second", args.rerun_images);
    let task = tokio::spawn(async move {
        let (mut last_picture, mut generation) = (None::<u64>, 0);
        while frames.changed().await.is_ok() {
            let Some(frame) = frames.borrow_and_update().clone() else { continue };
            let picture = last_picture.is_none_or(|t| frame.capture_us.saturating_sub(t) >= period_us);
            if picture {
                last_picture = Some(frame.capture_us);
            }
            let config = (frame.config_generation != generation).then(|| store.get());
            generation = frame.config_generation;
            let log = log.clone();
            let done = tokio::task::spawn_blocking(move || {
                let mut log = log.lock().unwrap_or_else(|p| p.into_inner());
                if let Some(c) = config {
                    log.config(&c)?;
                }
                log.processed(&frame, picture)
            })
            .await;
            match done {
                Ok(Ok(())) => {}
                Ok(Err(e)) => tracing::warn!("frame not drawn in Rerun: {e}"),
                Err(_) => return,
            }
        }
    });
    Ok(Live(Some(task)))
}

/// Without the `rerun` feature: the flags say how to get it.
#[cfg(not(feature = "rerun"))]
pub fn start(args: &RecordArgs, core: CoreHandle) -> Result<Live> {
    let _ = core;
    if args.rerun_connect.is_some() || args.rerun_save.is_some() {
        anyhow::bail!(
            "--rerun-connect and --rerun-save need omicam built with the `rerun` feature \
             (`cargo build --release -p omicam --features rerun`); without it, record with --record and \
             convert afterwards with `omicam recording export-rrd`"
        );
    }
    Ok(Live(None))
}
