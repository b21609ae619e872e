//! Facts about the machine the server runs on that a team watches during a game: the CPU
//! temperature (a robot in a closed shell throttles when hot).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Thermal zone types that measure the CPU, most specific first.
const CPU_ZONES: [&str; 5] = ["x86_pkg_temp", "cpu-thermal", "cpu_thermal", "soc_thermal", "acpitz"];

/// The CPU temperature in °C from a sysfs thermal root (normally `/sys/class/thermal`): the zone
/// whose type best names the CPU, else the first zone; `None` where the host exposes none.
pub fn cpu_temperature_c(root: &Path) -> Option<f32> {
    let mut zones: Vec<(String, PathBuf)> = std::fs::read_dir(root)
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("thermal_zone")))
        .filter_map(|p| Some((std::fs::read_to_string(p.join("type")).ok()?.trim().to_string(), p)))
        .collect();
    let rank = |t: &str| CPU_ZONES.iter().position(|z| *z == t).unwrap_or(CPU_ZONES.len());
    zones.sort_by(|a, b| rank(&a.0).cmp(&rank(&b.0)).then_with(|| a.1.cmp(&b.1)));
    // The best-named zone that reads a sane value; an unreadable one falls through to the next.
    zones.iter().find_map(|(_, zone)| {
        let millidegrees: f32 = std::fs::read_to_string(zone.join("temp")).ok()?.trim().parse().ok()?;
        Some(millidegrees / 1000.0).filter(|t| t.is_finite() && *t > -50.0 && *t < 200.0)
    })
}

/// Reads the CPU temperature at most once every few seconds (sysfs reads cost a syscall each).
pub struct CpuTemperature {
    root: PathBuf,
    last: Option<(Instant, Option<f32>)>,
}

impl Default for CpuTemperature {
    fn default() -> Self {
        Self { root: PathBuf::from("/sys/class/thermal"), last: None }
    }
}

impl CpuTemperature {
    /// The temperature, refreshed if the last reading is older than 2 s.
    pub fn get(&mut self) -> Option<f32> {
        match self.last {
            Some((t, v)) if t.elapsed() < Duration::from_secs(2) => v,
            _ => {
                let v = cpu_temperature_c(&self.root);
                self.last = Some((Instant::now(), v));
                v
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zone(root: &Path, n: u32, kind: &str, milli: &str) {
        let z = root.join(format!("thermal_zone{n}"));
        std::fs::create_dir_all(&z).unwrap();
        std::fs::write(z.join("type"), format!("{kind}\n")).unwrap();
        std::fs::write(z.join("temp"), format!("{milli}\n")).unwrap();
    }

    #[test]
    fn the_cpu_zone_wins_over_others_and_a_host_without_zones_has_none() {
        let root = std::env::temp_dir().join(format!("omicam-thermal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        assert_eq!(cpu_temperature_c(&root), None);
        zone(&root, 0, "acpitz", "27800");
        assert_eq!(cpu_temperature_c(&root), Some(27.8));
        zone(&root, 1, "x86_pkg_temp", "61000");
        zone(&root, 2, "iwlwifi_1", "40000");
        assert_eq!(cpu_temperature_c(&root), Some(61.0));
        zone(&root, 1, "x86_pkg_temp", "garbage");
        assert_eq!(cpu_temperature_c(&root), Some(27.8), "an unreadable zone falls through to the next");
        assert_eq!(cpu_temperature_c(&root.join("missing")), None);
        std::fs::remove_dir_all(root).ok();
    }
}
