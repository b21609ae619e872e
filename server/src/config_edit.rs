//! Live config edits on the TOML document itself, so a save keeps the user's comments and layout.
//!
//! The editor holds two documents: the one on disk (as last loaded or saved) and the running
//! one. An edit is applied to a copy of the running document, parsed and validated as a whole;
//! only a valid result replaces it. Keys are dotted paths with indices, e.g. `stream.max_fps`,
//! `vision.classes[1].boxes` or `vision.classes[ball].boxes` (a class by name).

use std::path::{Path, PathBuf};

use toml_edit::{DocumentMut, Item, Value};

use crate::config::{Config, ConfigError, FieldProblem};

/// Why an editor operation did nothing.
#[derive(Debug, thiserror::Error)]
pub enum EditError {
    /// One or more edits were refused; every problem names its key.
    #[error("refused; nothing changed:\n{}", .0.iter().map(|p| format!("  {}: {}", p.field, p.reason)).collect::<Vec<_>>().join("\n"))]
    Refused(Vec<FieldProblem>),
    /// The server was started without a config file, so there is nothing to save to or reload.
    #[error("this server runs without a config file (start it with `omicam serve --config FILE`)")]
    NoFile,
    /// Writing the file failed; the old file is intact.
    #[error("cannot save {path}: {error}")]
    Write {
        /// The file that could not be written: the config or its `.bak`.
        path: PathBuf,
        /// OS error.
        error: std::io::Error,
    },
    /// The file on disk is not a valid config; the running config stays.
    #[error("{0}; the running config is unchanged")]
    Load(#[from] ConfigError),
}

/// The running config's TOML document and the one on disk.
#[derive(Debug, Clone)]
pub struct ConfigEditor {
    path: Option<PathBuf>,
    files: Option<Files>,
    saved: DocumentMut,
    current: DocumentMut,
}

/// One segment of a key path.
#[derive(Debug, Clone, PartialEq)]
enum Segment {
    Key(String),
    Index(usize),
    Named(String),
}

fn parse_key(key: &str) -> Result<Vec<Segment>, String> {
    let mut out = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!("`{part}` is not a key name (letters, digits and _)"));
        }
        out.push(Segment::Key(name.to_string()));
        while let Some(stripped) = rest.strip_prefix('[') {
            let Some(end) = stripped.find(']') else {
                return Err(format!("unclosed `[` in `{part}`"));
            };
            let inner = &stripped[..end];
            out.push(match inner.parse::<usize>() {
                Ok(i) => Segment::Index(i),
                Err(_) if !inner.is_empty() => Segment::Named(inner.to_string()),
                Err(_) => return Err(format!("empty `[]` in `{part}`")),
            });
            rest = &stripped[end + 1..];
        }
        if !rest.is_empty() {
            return Err(format!("unexpected `{rest}` in `{part}`"));
        }
    }
    Ok(out)
}

/// The item a path leads to, creating the last key of a table if it is missing.
fn walk<'a>(item: &'a mut Item, path: &[Segment], create: bool) -> Result<&'a mut Item, String> {
    let Some((first, rest)) = path.split_first() else { return Ok(item) };
    let next: &mut Item = match first {
        Segment::Key(k) => {
            // `[localisation]` may be absent (every key has a default): create it on demand.
            if item.get(k).is_none()
                && create
                && (rest.is_empty() || matches!(rest[0], Segment::Key(_)))
                && let Some(t) = item.as_table_like_mut()
            {
                // A placeholder value: toml_edit treats an `Item::None` entry as absent.
                let fresh = if rest.is_empty() {
                    Item::Value(Value::from(false))
                } else {
                    Item::Table(toml_edit::Table::new())
                };
                t.insert(k, fresh);
            }
            match item.as_table_like_mut().and_then(|t| t.get_mut(k)) {
                Some(i) => i,
                None => return Err(format!("no key `{k}`")),
            }
        }
        Segment::Index(i) => match item {
            Item::ArrayOfTables(a) => return walk_table_in_array(a, *i, rest, create),
            Item::Value(Value::Array(arr)) => {
                let len = arr.len();
                return Err(if *i < len {
                    "set the whole list to change one of its elements".into()
                } else {
                    format!("index {i} is out of range (there are {len})")
                });
            }
            _ => return Err(format!("[{i}] on something that is not a list")),
        },
        Segment::Named(name) => match item {
            Item::ArrayOfTables(a) => {
                let i = a
                    .iter()
                    .position(|t| t.get("name").and_then(Item::as_str) == Some(name.as_str()))
                    .ok_or_else(|| format!("no entry named `{name}`"))?;
                return walk_table_in_array(a, i, rest, create);
            }
            _ => return Err(format!("[{name}] on something that is not a list of tables")),
        },
    };
    walk(next, rest, create)
}

fn walk_table_in_array<'a>(
    a: &'a mut toml_edit::ArrayOfTables,
    i: usize,
    rest: &[Segment],
    create: bool,
) -> Result<&'a mut Item, String> {
    let len = a.len();
    let table = a.get_mut(i).ok_or_else(|| format!("index {i} is out of range (there are {len})"))?;
    let Some((Segment::Key(k), tail)) = rest.split_first() else {
        return Err("name a key inside the entry, or set the whole list".into());
    };
    if table.get(k).is_none() && create && tail.is_empty() {
        table.insert(k, Item::Value(Value::from(false)));
    }
    let item = table.get_mut(k).ok_or_else(|| format!("no key `{k}`"))?;
    walk(item, tail, create)
}

/// Parses a value as TOML; a bare word (`average`) is taken as a string for convenience.
fn parse_value(text: &str) -> Result<Value, String> {
    match text.trim().parse::<Value>() {
        Ok(v) => Ok(v),
        Err(e) => {
            let t = text.trim();
            if !t.is_empty() && t.chars().all(|c| c.is_ascii_alphanumeric() || "_-./".contains(c)) {
                Ok(Value::from(t))
            } else {
                Err(format!("not a TOML value: {}", e.to_string().lines().next().unwrap_or("parse error")))
            }
        }
    }
}

/// Parses and validates a document; with `files`, relative paths resolve against the file's
/// directory and the files the config names must load.
fn parse_config(doc: &DocumentMut, origin: &str, files: Option<&Files>) -> Result<Config, Vec<FieldProblem>> {
    let mut cfg = Config::from_toml_str(&doc.to_string(), origin).map_err(|e| match e {
        ConfigError::Invalid { problems, .. } => problems,
        other => vec![FieldProblem { field: "config".into(), reason: other.to_string() }],
    })?;
    if let Some(files) = files {
        cfg.dir = files.dir.clone();
        let problems = cfg.check_files();
        if !problems.is_empty() {
            return Err(problems);
        }
    }
    Ok(cfg)
}

/// How a robot's own editor treats the files its config names: resolved against `dir` (the
/// config file's, or the working directory) and checked to load on every change.
#[derive(Debug, Clone)]
struct Files {
    dir: Option<PathBuf>,
}

impl ConfigEditor {
    /// An editor over validated TOML text, saving to `path` when given.
    pub fn new(text: &str, path: Option<PathBuf>) -> Result<Self, EditError> {
        let doc: DocumentMut = text.parse().map_err(|e: toml_edit::TomlError| {
            EditError::Load(ConfigError::Parse { origin: origin(path.as_deref()), message: e.to_string() })
        })?;
        // A robot's file: its files are checked. Without one, a client's copy of a robot's
        // config: files named in it are the robot's, not ours to read.
        let files = path.as_ref().map(|p| Files { dir: Some(p.parent().map_or_else(PathBuf::new, Path::to_path_buf)) });
        parse_config(&doc, &origin(path.as_deref()), files.as_ref()).map_err(EditError::Refused)?;
        Ok(ConfigEditor { path, saved: doc.clone(), current: doc, files })
    }

    /// An editor for a robot's config with no file behind it (files it names are read from the
    /// working directory).
    pub fn detached(cfg: &Config) -> Self {
        let doc: DocumentMut = cfg.to_toml().parse().unwrap_or_default();
        ConfigEditor { path: None, saved: doc.clone(), current: doc, files: Some(Files { dir: cfg.dir.clone() }) }
    }

    /// The config file, if any.
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// The running config as TOML, comments included.
    pub fn text(&self) -> String {
        self.current.to_string()
    }

    /// Whether the running config differs from the file.
    pub fn dirty(&self) -> bool {
        self.current.to_string() != self.saved.to_string()
    }

    /// The TOML text of one key's value.
    pub fn get(&self, key: &str) -> Result<String, FieldProblem> {
        let problem = |reason: String| FieldProblem { field: key.to_string(), reason };
        let path = parse_key(key).map_err(problem)?;
        let mut doc = self.current.clone();
        let item = walk(doc.as_item_mut(), &path, false).map_err(problem)?;
        Ok(match item {
            Item::Value(v) => v.to_string().trim().to_string(),
            Item::Table(t) => t.to_string(),
            Item::ArrayOfTables(a) => a.iter().map(|t| t.to_string()).collect::<Vec<_>>().join("\n"),
            Item::None => String::new(),
        })
    }

    /// Applies `(key, TOML value)` edits together; the result must be a valid config, else
    /// nothing changes and every problem is returned.
    pub fn set(&mut self, edits: &[(String, String)]) -> Result<Config, EditError> {
        let mut doc = self.current.clone();
        let mut problems = Vec::new();
        for (key, text) in edits {
            let problem = |reason: String| FieldProblem { field: key.clone(), reason };
            let value = match parse_value(text) {
                Ok(v) => v,
                Err(e) => {
                    problems.push(problem(e));
                    continue;
                }
            };
            let path = match parse_key(key) {
                Ok(p) => p,
                Err(e) => {
                    problems.push(problem(e));
                    continue;
                }
            };
            match walk(doc.as_item_mut(), &path, true) {
                Ok(item) => replace(item, value),
                Err(e) => problems.push(problem(e)),
            }
        }
        if !problems.is_empty() {
            return Err(EditError::Refused(problems));
        }
        let keys: Vec<&str> = edits.iter().map(|(k, _)| k.as_str()).collect();
        let cfg = parse_config(&doc, "edit", self.files.as_ref()).map_err(|mut problems| {
            // A type error or unknown key comes back as one parse message; name the edits.
            for p in problems.iter_mut().filter(|p| p.field == "config") {
                p.field = keys.join(", ");
            }
            EditError::Refused(problems)
        })?;
        self.current = doc;
        Ok(cfg)
    }

    /// Writes the running config to its file atomically, keeping the previous file as `.bak`.
    pub fn save(&mut self) -> Result<PathBuf, EditError> {
        let path = self.path.clone().ok_or(EditError::NoFile)?;
        fn write_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> EditError + '_ {
            move |error| EditError::Write { path: path.to_path_buf(), error }
        }
        if path.exists() {
            let mut backup = path.clone().into_os_string();
            backup.push(".bak");
            let backup = PathBuf::from(backup);
            // Atomic too: a save killed half way leaves the old backup or the new one, whole.
            let old = std::fs::read(&path).map_err(write_err(&path))?;
            crate::atomic_file::write(&backup, &old).map_err(write_err(&backup))?;
        }
        crate::atomic_file::write(&path, self.current.to_string().as_bytes()).map_err(write_err(&path))?;
        self.saved = self.current.clone();
        Ok(path)
    }

    /// Reads the file again; an invalid file is refused and the running config stays.
    pub fn reload(&mut self) -> Result<Config, EditError> {
        let path = self.path.clone().ok_or(EditError::NoFile)?;
        let text = std::fs::read_to_string(&path).map_err(|error| ConfigError::Read { path: path.clone(), error })?;
        let cfg = Config::from_toml_str(&text, &path.display().to_string())?;
        let doc: DocumentMut = text.parse().map_err(|e: toml_edit::TomlError| ConfigError::Parse {
            origin: path.display().to_string(),
            message: e.to_string(),
        })?;
        self.saved = doc.clone();
        self.current = doc;
        Ok(cfg)
    }

    /// The running document's top-level tables named in `sections`, as TOML (comments kept).
    pub fn sections(&self, sections: &[&str]) -> String {
        let mut doc = DocumentMut::new();
        for name in sections {
            if let Some(item) = self.current.get(name) {
                doc.insert(name, item.clone());
            }
        }
        doc.to_string()
    }

    /// Replaces the running document's top-level tables that `text` has; the result must be a
    /// valid config, else nothing changes.
    pub fn replace_sections(&mut self, text: &str, origin: &str) -> Result<Config, EditError> {
        let incoming: DocumentMut = text.parse().map_err(|e: toml_edit::TomlError| {
            EditError::Load(ConfigError::Parse { origin: origin.to_string(), message: e.to_string() })
        })?;
        let mut doc = self.current.clone();
        for (name, item) in incoming.iter() {
            doc.insert(name, item.clone());
        }
        let cfg = parse_config(&doc, origin, self.files.as_ref()).map_err(EditError::Refused)?;
        self.current = doc;
        Ok(cfg)
    }

    /// Puts back a running document taken earlier with [`ConfigEditor::text`] (the file as last
    /// saved stays what it is); it must still parse and validate.
    pub fn restore(&mut self, text: &str) -> Result<Config, EditError> {
        let doc: DocumentMut = text.parse().map_err(|e: toml_edit::TomlError| {
            EditError::Load(ConfigError::Parse { origin: "restore".into(), message: e.to_string() })
        })?;
        let cfg = parse_config(&doc, &origin(self.path.as_deref()), self.files.as_ref()).map_err(EditError::Refused)?;
        self.current = doc;
        Ok(cfg)
    }

    /// Drops unsaved edits: back to the file as last loaded or saved.
    pub fn revert(&mut self) -> Result<Config, EditError> {
        let cfg = parse_config(&self.saved, &origin(self.path.as_deref()), self.files.as_ref())
            .map_err(EditError::Refused)?;
        self.current = self.saved.clone();
        Ok(cfg)
    }
}

fn origin(path: Option<&Path>) -> String {
    path.map_or_else(|| "<running config>".to_string(), |p| p.display().to_string())
}

/// Replaces an item's value, keeping its decoration (the comment after it) where it has one.
fn replace(item: &mut Item, mut value: Value) {
    match item {
        Item::Value(old) => {
            *value.decor_mut() = old.decor().clone();
            *old = value;
        }
        Item::Table(_) | Item::ArrayOfTables(_) => {
            // A whole table or list of tables given inline (`vision.classes[1] = {...}`).
            *item = match value {
                Value::InlineTable(t) => Item::Table(t.into_table()),
                Value::Array(a) if a.iter().all(Value::is_inline_table) => {
                    let mut arr = toml_edit::ArrayOfTables::new();
                    for v in a {
                        if let Value::InlineTable(t) = v {
                            arr.push(t.into_table());
                        }
                    }
                    Item::ArrayOfTables(arr)
                }
                other => Item::Value(other),
            };
        }
        Item::None => *item = Item::Value(value),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::DEFAULT_CONFIG_TOML;

    fn editor() -> ConfigEditor {
        ConfigEditor::new(DEFAULT_CONFIG_TOML, None).unwrap()
    }

    #[test]
    fn keys_parse_with_indices_and_names() {
        assert_eq!(
            parse_key("vision.classes[ball].boxes").unwrap(),
            [
                Segment::Key("vision".into()),
                Segment::Key("classes".into()),
                Segment::Named("ball".into()),
                Segment::Key("boxes".into())
            ]
        );
        assert_eq!(parse_key("a[2]").unwrap(), [Segment::Key("a".into()), Segment::Index(2)]);
        assert!(parse_key("a..b").is_err() && parse_key("a[1").is_err() && parse_key("a[]").is_err());
    }

    #[test]
    fn an_edit_changes_the_value_and_keeps_every_comment() {
        let mut e = editor();
        let cfg = e
            .set(&[
                ("stream.max_fps".into(), "12.5".into()),
                ("vision.classes[ball].boxes".into(), "[{ min = [5, 50, 30], max = [40, 100, 100] }]".into()),
                ("localisation.filter".into(), "average".into()),
            ])
            .unwrap();
        assert_eq!(cfg.stream.max_fps, 12.5);
        assert_eq!(cfg.vision.classes[0].boxes[0].min, [5.0, 50.0, 30.0]);
        assert_eq!(cfg.localisation.filter, crate::localise::FilterKind::Average);
        assert!(e.dirty());
        let text = e.text();
        for line in DEFAULT_CONFIG_TOML.lines().filter(|l| l.trim_start().starts_with('#')) {
            assert!(text.contains(line), "comment lost: {line}");
        }
        assert_eq!(e.get("stream.max_fps").unwrap(), "12.5");
        assert!(e.get("vision.classes[ball]").unwrap_err().reason.contains("name a key"));
    }

    #[test]
    fn a_camera_control_is_set_by_its_key_and_a_bad_one_is_named() {
        let mut e = editor();
        let cfg = e
            .set(&[
                ("camera.controls.power_line_frequency".into(), "1".into()),
                ("camera.controls.brightness".into(), "140".into()),
            ])
            .unwrap();
        assert_eq!(cfg.camera.controls.get("power_line_frequency"), Some(&1));
        assert_eq!(cfg.camera.controls.get("brightness"), Some(&140));
        let cfg = e.set(&[("camera.controls.brightness".into(), "90".into())]).unwrap();
        assert_eq!(cfg.camera.controls.get("brightness"), Some(&90));
        let problems = e.set(&[("camera.controls.Bright-ness".into(), "1".into())]).unwrap_err();
        assert!(format!("{problems:?}").contains("camera.controls"), "{problems:?}");
        let problems = e.set(&[("camera.controls.gain".into(), "4294967296".into())]).unwrap_err();
        assert!(format!("{problems:?}").contains("32-bit"), "{problems:?}");
    }

    #[test]
    fn a_missing_optional_section_is_created_by_an_edit() {
        let text = DEFAULT_CONFIG_TOML
            .split("\n[localisation]")
            .next()
            .unwrap_or_default()
            .replace("# Self-localisation. Optional section: every key below shows its default.", "");
        let mut e = ConfigEditor::new(&text, None).unwrap();
        let cfg = e.set(&[("localisation.filter".into(), "\"none\"".into())]).unwrap();
        assert_eq!(cfg.localisation.filter, crate::localise::FilterKind::None);
        assert!(e.text().contains("[localisation]"));
        let err = e.set(&[("vision.nonsense".into(), "1".into())]).unwrap_err().to_string();
        assert!(err.contains("vision.nonsense") && err.contains("nonsense"), "{err}");
    }

    #[test]
    fn invalid_edits_are_refused_field_by_field_and_change_nothing() {
        let mut e = editor();
        let before = e.text();
        let err = e
            .set(&[
                ("stream.jpeg_quality".into(), "300".into()),
                ("vision.classes[7].boxes".into(), "[]".into()),
                ("vision.nonsense".into(), "1".into()),
            ])
            .unwrap_err();
        let EditError::Refused(problems) = err else { panic!("{err}") };
        let fields: Vec<&str> = problems.iter().map(|p| p.field.as_str()).collect();
        assert_eq!(fields, ["vision.classes[7].boxes"], "{problems:?}");
        assert!(problems[0].reason.contains("out of range"));
        // Structurally fine but invalid values: all named at once, by the validator.
        let err = e
            .set(&[("stream.jpeg_quality".into(), "0".into()), ("vision.mirror_radius_px".into(), "-1".into())])
            .unwrap_err();
        let EditError::Refused(problems) = err else { panic!("{err}") };
        let fields: Vec<&str> = problems.iter().map(|p| p.field.as_str()).collect();
        assert!(fields.contains(&"stream.jpeg_quality") && fields.contains(&"vision.mirror_radius_px"), "{fields:?}");
        let err = e.set(&[("vision.nonsense".into(), "1".into())]).unwrap_err().to_string();
        assert!(err.contains("nonsense"), "{err}");
        assert_eq!(e.text(), before);
        assert!(!e.dirty());
    }

    #[test]
    fn save_is_atomic_with_a_backup_reload_refuses_a_bad_file_and_revert_undoes() {
        let dir = std::env::temp_dir().join(format!("omicam-edit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("omicam.toml");
        std::fs::write(&path, DEFAULT_CONFIG_TOML).unwrap();
        let mut e = ConfigEditor::new(DEFAULT_CONFIG_TOML, Some(path.clone())).unwrap();
        e.set(&[("server.robot_name".into(), "\"striker\"".into())]).unwrap();
        e.save().unwrap();
        let saved = std::fs::read_to_string(&path).unwrap();
        assert!(saved.contains("robot_name = \"striker\"") && saved.contains("# Name shown in omicontrol"));
        assert_eq!(std::fs::read_to_string(dir.join("omicam.toml.bak")).unwrap(), DEFAULT_CONFIG_TOML);
        assert!(!e.dirty());
        // A broken file on disk: reload refuses and the running config stays.
        std::fs::write(&path, "[server\nrobot_name = 1").unwrap();
        let err = e.reload().unwrap_err().to_string();
        assert!(err.contains("omicam.toml") && err.contains("unchanged"), "{err}");
        assert!(e.text().contains("striker"));
        // Revert drops unsaved edits.
        e.set(&[("stream.max_fps".into(), "5".into())]).unwrap();
        assert_eq!(e.revert().unwrap().stream.max_fps, 30.0);
        std::fs::remove_dir_all(&dir).ok();
    }
}
