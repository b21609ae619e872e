//! Venue profiles: named snapshots of the calibration a venue needs (classes, crop, masks,
//! mirror model, stream settings, camera controls and automatic exposure), kept on the robot in
//! `profiles/NAME.toml` next to its config, so a team can go back to last event's lights in one
//! command.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::config::{Config, FieldProblem};
use crate::config_edit::{ConfigEditor, EditError};

/// The config sections a profile holds.
pub const SECTIONS: [&str; 3] = ["vision", "stream", "camera"];

/// The name the running config goes by in a diff.
pub const RUNNING: &str = "running";

fn dir(editor: &ConfigEditor) -> Result<PathBuf, EditError> {
    let config = editor.path().ok_or(EditError::NoFile)?;
    Ok(config.parent().unwrap_or_else(|| Path::new(".")).join("profiles"))
}

/// Whether `name` can name a file on the robot (a profile, a frame set): 1-64 letters, digits,
/// - or _, so it can never climb out of its directory.
pub fn is_plain_name(name: &str) -> bool {
    !name.is_empty() && name.len() <= 64 && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

fn check_name(name: &str) -> Result<(), EditError> {
    let ok = is_plain_name(name) && name != RUNNING;
    if ok {
        Ok(())
    } else {
        Err(EditError::Refused(vec![FieldProblem {
            field: "name".into(),
            reason: format!(
                "`{name}`: expected 1-64 letters, digits, - or _ (and not `{RUNNING}`), e.g. `robocup-2026-hall-b`"
            ),
        }]))
    }
}

fn profile_path(editor: &ConfigEditor, name: &str) -> Result<PathBuf, EditError> {
    check_name(name)?;
    Ok(dir(editor)?.join(format!("{name}.toml")))
}

fn read(editor: &ConfigEditor, name: &str) -> Result<String, EditError> {
    if name == RUNNING {
        return Ok(editor.sections(&SECTIONS));
    }
    let path = profile_path(editor, name)?;
    std::fs::read_to_string(&path).map_err(|error| {
        if error.kind() == std::io::ErrorKind::NotFound {
            EditError::Refused(vec![FieldProblem { field: "name".into(), reason: format!("no profile `{name}`") }])
        } else {
            EditError::Load(crate::config::ConfigError::Read { path, error })
        }
    })
}

/// Profile names, sorted.
pub fn list(editor: &ConfigEditor) -> Result<Vec<String>, EditError> {
    let dir = dir(editor)?;
    let mut names: Vec<String> = match std::fs::read_dir(&dir) {
        Ok(entries) => entries
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().to_str()?.strip_suffix(".toml").map(String::from))
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(error) => return Err(EditError::Write { path: dir, error }),
    };
    names.sort();
    Ok(names)
}

/// Saves the running calibration as `name` (atomically; an existing profile is replaced).
pub fn save_as(editor: &ConfigEditor, name: &str) -> Result<PathBuf, EditError> {
    write(&dir(editor)?, name, editor)
}

/// Writes `editor`'s calibration as profile `name` in the profiles directory `dir` (a robot's,
/// or one beside a recording under review), atomically, replacing a profile of that name.
pub fn write(dir: &Path, name: &str, editor: &ConfigEditor) -> Result<PathBuf, EditError> {
    check_name(name)?;
    let path = dir.join(format!("{name}.toml"));
    let write_err = |error| EditError::Write { path: path.clone(), error };
    std::fs::create_dir_all(dir).map_err(write_err)?;
    let text = format!(
        "# Venue profile `{name}`: the [vision] and [stream] sections of a config.\n{}",
        editor.sections(&SECTIONS)
    );
    crate::atomic_file::write(&path, text.as_bytes()).map_err(write_err)?;
    Ok(path)
}

/// Puts profile `name` in force (unsaved, like any edit); an invalid one changes nothing.
pub fn load(editor: &mut ConfigEditor, name: &str) -> Result<Config, EditError> {
    let text = read(editor, name)?;
    editor.replace_sections(&text, &format!("profile `{name}`"))
}

/// Puts the calibration sections in `text` (a profile's `[vision]` and `[stream]`) in force,
/// unsaved; other sections are refused by name, and an invalid result changes nothing.
pub fn apply(editor: &mut ConfigEditor, text: &str, origin: &str) -> Result<Config, EditError> {
    let origin = if origin.trim().is_empty() { "sections sent by a client" } else { origin };
    let table: toml::Table = toml::from_str(text).map_err(|e| {
        EditError::Load(crate::config::ConfigError::Parse { origin: origin.to_string(), message: e.to_string() })
    })?;
    let others: Vec<FieldProblem> = table
        .keys()
        .filter(|k| !SECTIONS.contains(&k.as_str()))
        .map(|k| FieldProblem {
            field: k.clone(),
            reason: format!("expected only the calibration sections {SECTIONS:?}; set other keys with SetConfig"),
        })
        .collect();
    if !others.is_empty() {
        return Err(EditError::Refused(others));
    }
    editor.replace_sections(text, origin)
}

/// Every key that differs between two profiles (either may be `running`), as
/// `key: a -> b` lines, in key order; `-` marks a key one side lacks.
pub fn diff(editor: &ConfigEditor, a: &str, b: &str) -> Result<Vec<String>, EditError> {
    let flat = |name: &str| -> Result<BTreeMap<String, String>, EditError> {
        let text = read(editor, name)?;
        let value: toml::Table = toml::from_str(&text).map_err(|e| {
            EditError::Load(crate::config::ConfigError::Parse {
                origin: format!("profile `{name}`"),
                message: e.to_string(),
            })
        })?;
        let mut out = BTreeMap::new();
        flatten("", &toml::Value::Table(value), &mut out);
        Ok(out)
    };
    let (fa, fb) = (flat(a)?, flat(b)?);
    let keys: std::collections::BTreeSet<&String> = fa.keys().chain(fb.keys()).collect();
    Ok(keys
        .into_iter()
        .filter(|k| fa.get(*k) != fb.get(*k))
        .map(|k| {
            let side = |m: &BTreeMap<String, String>| m.get(k).cloned().unwrap_or_else(|| "-".into());
            format!("{k}: {} -> {}", side(&fa), side(&fb))
        })
        .collect())
}

/// Dotted keys to values; tables in a list are keyed by their `name` where they have one.
fn flatten(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
    let join = |k: &str| if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                flatten(&join(k), v, out);
            }
        }
        toml::Value::Array(items) if !items.is_empty() && items.iter().all(toml::Value::is_table) => {
            for (i, item) in items.iter().enumerate() {
                let key = item.get("name").and_then(toml::Value::as_str).map_or(i.to_string(), str::to_string);
                flatten(&format!("{prefix}[{key}]"), item, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::DEFAULT_CONFIG_TOML;

    #[test]
    fn applied_sections_are_the_calibration_only_and_all_or_nothing() {
        let mut e = ConfigEditor::new(DEFAULT_CONFIG_TOML, None).expect("the shipped config");
        let tuned = "[stream]\njpeg_quality = 45\nscale = 1.0\nmax_fps = 30.0\nmasks = []\n";
        let cfg = apply(&mut e, tuned, "B from game.mcap").expect("a calibration section");
        assert_eq!(cfg.stream.jpeg_quality, 45);
        assert!(e.dirty(), "unsaved, like a loaded profile");
        let before = e.text();
        let sneaky = "[server]\ntoken_file = \"/etc/shadow\"\n[stream]\njpeg_quality = 50\n";
        let err = apply(&mut e, sneaky, "").expect_err("other sections are refused").to_string();
        assert!(err.contains("server") && err.contains("calibration sections"), "{err}");
        let bad = tuned.replace("45", "0");
        assert!(apply(&mut e, &bad, "x").expect_err("invalid").to_string().contains("stream.jpeg_quality"));
        assert!(apply(&mut e, "[stream", "x").is_err(), "not TOML");
        assert_eq!(e.text(), before, "a refusal changes nothing");
    }

    #[test]
    fn save_list_load_and_diff_a_venue() {
        let dir = std::env::temp_dir().join(format!("omicam-profiles-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("omicam.toml");
        std::fs::write(&path, DEFAULT_CONFIG_TOML).unwrap();
        let mut e = ConfigEditor::new(DEFAULT_CONFIG_TOML, Some(path)).unwrap();
        assert!(list(&e).unwrap().is_empty());
        save_as(&e, "home").unwrap();
        e.set(&[
            ("vision.classes[ball].boxes".into(), "[{ min = [12, 55, 30], max = [35, 100, 100] }]".into()),
            ("stream.max_fps".into(), "20".into()),
        ])
        .unwrap();
        save_as(&e, "hall-b").unwrap();
        assert_eq!(list(&e).unwrap(), ["hall-b", "home"]);
        let d = diff(&e, "home", "hall-b").unwrap();
        assert_eq!(d.len(), 2, "{d:?}");
        assert!(d[0].starts_with("stream.max_fps: 30.0 -> 20"), "{d:?}");
        assert_eq!(d[1], "vision.classes[ball].boxes[0].min: [10, 60, 35] -> [12, 55, 30]");
        assert!(diff(&e, "hall-b", RUNNING).unwrap().is_empty());
        // Loading home brings its classes back, as an unsaved edit; the server section stays.
        e.set(&[("server.robot_name".into(), "\"keeper\"".into())]).unwrap();
        let cfg = load(&mut e, "home").unwrap();
        assert_eq!(cfg.stream.max_fps, 30.0);
        assert_eq!(cfg.server.robot_name, "keeper");
        assert!(e.dirty());
        // Bad names and missing profiles are refused by name.
        assert!(save_as(&e, "../x").unwrap_err().to_string().contains("letters, digits"));
        assert!(load(&mut e, "moon").unwrap_err().to_string().contains("no profile `moon`"));
        // An invalid profile changes nothing.
        let broken = e.sections(&["stream"]).replace("jpeg_quality = 60", "jpeg_quality = 0");
        std::fs::write(dir.join("profiles/broken.toml"), broken).unwrap();
        let before = e.text();
        assert!(load(&mut e, "broken").unwrap_err().to_string().contains("stream.jpeg_quality"));
        assert_eq!(e.text(), before);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn profiles_need_a_config_file() {
        let e = ConfigEditor::detached(&Config::default());
        assert!(matches!(list(&e), Err(EditError::NoFile)));
    }
}
