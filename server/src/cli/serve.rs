//! `omicam serve`: the frame loop on a source and the TCP server, until Ctrl+C.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use omicam::config::Config;
use omicam::core::{ConfigStore, Core};
use omicam::source::{self, SourceSpec};
use tokio_util::sync::CancellationToken;

/// Serves `source` with the config at `config` (or the shipped one) on `listen`.
pub fn run(
    config: Option<PathBuf>,
    source: &str,
    listen: Option<SocketAddr>,
    fps: Option<f64>,
    token: Option<String>,
) -> Result<()> {
    let (cfg, editor) = match &config {
        Some(p) => {
            let cfg = Config::load(p)?;
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            (cfg, omicam::config_edit::ConfigEditor::new(&text, Some(p.clone()))?)
        }
        None => {
            let cfg = Config::default();
            let editor = omicam::config_edit::ConfigEditor::detached(&cfg);
            (cfg, editor)
        }
    };
    let control_token = match token.or_else(|| std::env::var("OMICAM_TOKEN").ok()).filter(|t| !t.is_empty()) {
        Some(t) => t,
        None => match &config {
            Some(p) => {
                let (t, created) = omicam::token::load_or_create(p)
                    .with_context(|| format!("cannot read or create {}", omicam::token::path_for(p).display()))?;
                let where_ = omicam::token::path_for(p);
                if created {
                    tracing::info!("made a new control token {t}, stored in {} (mode 0600)", where_.display());
                } else {
                    tracing::info!("control token {t} (from {})", where_.display());
                }
                t
            }
            None => {
                let t = omicam::token::generate().context("cannot make a token")?;
                tracing::info!("control token for this run: {t} (pass --config to keep one in a file)");
                t
            }
        },
    };
    let spec: SourceSpec = source.parse()?;
    let listen: SocketAddr = match listen {
        Some(a) => a,
        None => cfg
            .server
            .listen
            .parse()
            .with_context(|| format!("server.listen `{}` is not an address", cfg.server.listen))?,
    };
    let src = source::open(&spec, fps)?;
    let core =
        Core::start(Arc::new(ConfigStore::with_editor(cfg, editor)), src).context("cannot start the frame loop")?;
    super::runtime()?.block_on(async move {
        let listener =
            tokio::net::TcpListener::bind(listen).await.with_context(|| format!("cannot listen on {listen}"))?;
        tracing::info!("omicam {} listening on {}", env!("CARGO_PKG_VERSION"), listener.local_addr()?);
        let shutdown = CancellationToken::new();
        let token = shutdown.clone();
        tokio::spawn(async move {
            let _ = tokio::signal::ctrl_c().await;
            tracing::info!("shutting down");
            token.cancel();
        });
        omicam::net::run(listener, core.handle(), shutdown, control_token).await?;
        drop(core);
        Ok(())
    })
}
