//! Recently used robots, remembered between runs in a small JSON file saved atomically.

use std::path::{Path, PathBuf};

/// Most robots remembered.
pub const MAX_RECENT: usize = 8;

/// The list of recent robot addresses, newest first, their tokens, and where they are kept.
#[derive(Debug, Clone, Default)]
pub struct RecentRobots {
    path: Option<PathBuf>,
    /// Addresses, newest first.
    pub addresses: Vec<String>,
    /// Recordings opened, newest first.
    pub recordings: Vec<String>,
    tokens: std::collections::BTreeMap<String, String>,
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
        Self { path: None, addresses, recordings: Vec::new(), tokens: Default::default() }
    }

    /// Where tokens are kept: `tokens.json` beside the list, readable by the owner only.
    fn tokens_path(&self) -> Option<PathBuf> {
        self.path.as_ref().map(|p| p.with_file_name("tokens.json"))
    }

    /// The token remembered for `addr`, if any.
    pub fn token_for(&self, addr: &str) -> Option<&str> {
        self.tokens.get(addr).map(String::as_str)
    }

    /// Remembers `token` for `addr` (an empty token forgets it) and saves with mode 0600.
    pub fn remember_token(&mut self, addr: &str, token: &str) {
        let changed = if token.is_empty() {
            self.tokens.remove(addr).is_some()
        } else {
            self.tokens.insert(addr.to_string(), token.to_string()).as_deref() != Some(token)
        };
        if changed && let Some(p) = self.tokens_path() {
            let text = serde_json::to_string_pretty(&self.tokens).unwrap_or_default();
            if let Err(e) = omicam::atomic_file::write_private(&p, text.as_bytes()) {
                tracing::warn!("cannot save robot tokens to {}: {e}", p.display());
            }
        }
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
        let tokens = path
            .as_ref()
            .map(|p| p.with_file_name("tokens.json"))
            .and_then(|p| std::fs::read_to_string(&p).ok().map(|t| (p, t)))
            .and_then(|(p, t)| match serde_json::from_str(&t) {
                Ok(m) => Some(m),
                Err(e) => {
                    tracing::warn!("ignoring {}: not a JSON map of address to token: {e}", p.display());
                    None
                }
            })
            .unwrap_or_default();
        let recordings = path
            .as_ref()
            .and_then(|p| std::fs::read_to_string(p.with_file_name("recordings.json")).ok())
            .and_then(|t| serde_json::from_str::<Vec<String>>(&t).ok())
            .unwrap_or_default();
        Self { path, addresses, recordings, tokens }
    }

    /// Moves a recording's path to the front of the recent recordings and saves.
    pub fn remember_recording(&mut self, file: &Path) {
        let file = file.display().to_string();
        self.recordings.retain(|a| *a != file);
        self.recordings.insert(0, file);
        self.recordings.truncate(MAX_RECENT);
        if let Some(p) = &self.path {
            let p = p.with_file_name("recordings.json");
            if let Err(e) = save_atomic(&p, &self.recordings) {
                tracing::warn!("cannot save recent recordings to {}: {e}", p.display());
            }
        }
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
        r.remember_recording(Path::new("/games/final.mcap"));
        r.remember_recording(Path::new("/games/semi.mcap"));
        r.remember_recording(Path::new("/games/final.mcap"));
        assert_eq!(RecentRobots::load(Some(path.clone())).recordings, ["/games/final.mcap", "/games/semi.mcap"]);
        std::fs::write(&path, "garbage").unwrap();
        assert!(RecentRobots::load(Some(path)).addresses.is_empty());
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn tokens_are_remembered_per_robot_in_a_private_file() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("omicontrol-tokens-{}", std::process::id()));
        let path = dir.join("recent.json");
        let mut r = RecentRobots::load(Some(path.clone()));
        r.remember_token("a:1", "secret-a");
        r.remember_token("b:2", "secret-b");
        let again = RecentRobots::load(Some(path.clone()));
        assert_eq!(again.token_for("a:1"), Some("secret-a"));
        assert_eq!(again.token_for("b:2"), Some("secret-b"));
        let mode = std::fs::metadata(dir.join("tokens.json")).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        r.remember_token("a:1", "");
        assert_eq!(RecentRobots::load(Some(path)).token_for("a:1"), None);
        std::fs::remove_dir_all(dir).ok();
    }
}
