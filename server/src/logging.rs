//! Logging setup shared by the `omicam` and `omicontrol` binaries.

/// Logs to stderr with `RUST_LOG` if set, else `default_filter` (e.g. `info`, `omicam=debug`).
pub fn init(default_filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
}
