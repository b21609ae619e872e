//! The token that state-changing commands need: at a venue dozens of teams share one network,
//! so anyone may watch a robot but only its team may change it.

use std::io::Write;
use std::path::{Path, PathBuf};

/// A new random token: 32 hex digits from the OS's random source.
pub fn generate() -> std::io::Result<String> {
    let mut bytes = [0u8; 16];
    let mut f = std::fs::File::open("/dev/urandom")?;
    std::io::Read::read_exact(&mut f, &mut bytes)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Where the token of a config file is kept: `omicam.token` next to it.
pub fn path_for(config: &Path) -> PathBuf {
    config.with_file_name("omicam.token")
}

/// Reads the token next to `config`, or makes one and stores it there readable by the owner
/// only (mode 0600). Returns the token and whether it was created.
pub fn load_or_create(config: &Path) -> std::io::Result<(String, bool)> {
    let path = path_for(config);
    match std::fs::read_to_string(&path) {
        Ok(text) if !text.trim().is_empty() => return Ok((text.trim().to_string(), false)),
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    let token = generate()?;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    let mut f = options.open(&path)?;
    writeln!(f, "{token}")?;
    f.sync_all()?;
    Ok((token, true))
}

/// Compares in time independent of where the strings differ.
pub fn matches(given: &str, expected: &str) -> bool {
    let (a, b) = (given.as_bytes(), expected.as_bytes());
    a.len() == b.len() && !b.is_empty() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_token_is_made_once_kept_private_and_read_back() {
        let dir = std::env::temp_dir().join(format!("omicam-token-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let config = dir.join("omicam.toml");
        let (t1, created) = load_or_create(&config).unwrap();
        assert!(created && t1.len() == 32);
        let (t2, created) = load_or_create(&config).unwrap();
        assert!(!created && t1 == t2);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(path_for(&config)).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600);
        }
        assert!(matches(&t1, &t2) && !matches("", "") && !matches(&t1[1..], &t2));
        std::fs::remove_dir_all(&dir).ok();
    }
}
