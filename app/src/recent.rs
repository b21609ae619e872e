//! Recently used robots, remembered between runs in a small JSON file saved atomically.

use std::path::{Path, PathBuf};

/// Most robots remembered.
pub const MAX_RECENT: usize = 8;

/// The list of recent robot addresses, newest first, and where it is kept.
#[derive(Debug, Clone, Default)]
pub struct RecentRobots {
    path: Option<PathBuf>,
    /// Addresses, newest first.
    pub addresses: Vec<String>,
}

impl RecentRobots {
    /// The default location: `$OMICONTROL_CONFIG_DIR` or the platform config dir.
    pub fn default_path() -> Option<PathBuf> {
        std::env::var_os("OMICONTROL_CONFIG_DIR")
            .map(PathBuf::from)
            .or_else(|| dirs::config_dir().map(|d| d.join("omicontrol")))
            .map(|d| d.join("recent.json"))
    }

    /// A list that is never saved (for demos and screenshots).
    pub fn in_memory(addresses: Vec<String>) -> Self {
        Self { path: None, addresses }
    }

    /// Loads from `path`; a missing or unreadable file gives an empty list (logged), never an error.
    pub fn load(path: Option<PathBuf>) -> Self {
        let addresses = path
            .as_deref()
            .and_then(|p| match std::fs::read_to_string(p) {
                Ok(text) => match serde_json::from_str::<Vec<String>>(&text) {
                    Ok(v) => Some(v),
                    Err(e) => {
                        tracing::warn!("ignoring {}: not a JSON list of addresses: {e}", p.display());
                        None
                    }
                },
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
                Err(e) => {
                    tracing::warn!("cannot read {}: {e}", p.display());
                    None
                }
            })
            .unwrap_or_default();
        Self { path, addresses }
    }

    /// Moves `addr` to the front and saves.
    pub fn remember(&mut self, addr: &str) {
        self.addresses.retain(|a| a != addr);
        self.addresses.insert(0, addr.to_string());
        self.addresses.truncate(MAX_RECENT);
        if let Some(p) = &self.path
            && let Err(e) = save_atomic(p, &self.addresses)
        {
            tracing::warn!("cannot save recent robots to {}: {e}", p.display());
        }
    }
}

fn save_atomic(path: &Path, addresses: &[String]) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(addresses).map_err(std::io::Error::other)?;
    omicam::atomic_file::write(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remembers_newest_first_and_persists() {
        let dir = std::env::temp_dir().join(format!("omicontrol-recent-{}", std::process::id()));
        let path = dir.join("recent.json");
        let mut r = RecentRobots::load(Some(path.clone()));
        assert!(r.addresses.is_empty());
        for a in ["a:1", "b:2", "a:1"] {
            r.remember(a);
        }
        assert_eq!(r.addresses, ["a:1", "b:2"]);
        assert_eq!(RecentRobots::load(Some(path.clone())).addresses, ["a:1", "b:2"]);
        std::fs::write(&path, "garbage").unwrap();
        assert!(RecentRobots::load(Some(path)).addresses.is_empty());
        std::fs::remove_dir_all(dir).ok();
    }
}
