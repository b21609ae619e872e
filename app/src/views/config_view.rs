//! The config view: every key of the robot's config grouped as in its TOML, with the comment
//! above it as its doc, edited as TOML values, checked as you type by the server's own rules,
//! applied live; save, reload, revert; and the robot's venue profiles.

use std::collections::BTreeMap;

use egui::{Color32, RichText};
use toml_edit::{DocumentMut, Item, Table};

use crate::tuning::{Session, problems_text};

/// One editable key.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyRow {
    /// Dotted key as the server takes it, e.g. `vision.classes[ball].min_area_px`.
    pub key: String,
    /// The key's own name.
    pub name: String,
    /// The comment lines above the key, without `#`.
    pub doc: String,
    /// Its value as TOML.
    pub value: String,
}

/// A group of keys: a table, or one entry of an array of tables.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Heading, e.g. `vision` or `vision.classes[ball]`.
    pub title: String,
    /// The comment above the table header.
    pub doc: String,
    /// Its keys, in file order.
    pub rows: Vec<KeyRow>,
}

fn comment_text(prefix: Option<&str>) -> String {
    prefix
        .unwrap_or("")
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with('#'))
        .map(|l| l.trim_start_matches('#').trim())
        .collect::<Vec<_>>()
        .join(" ")
}

/// A value as one line of TOML (a multi-line array is written inline).
fn one_line(v: &toml_edit::Value) -> String {
    let mut v = v.clone();
    match &mut v {
        toml_edit::Value::Array(a) => a.fmt(),
        toml_edit::Value::InlineTable(t) => t.fmt(),
        _ => {}
    }
    v.decor_mut().clear();
    v.to_string().trim().to_string()
}

fn table_rows<'a>(table: &'a Table, prefix: &str) -> (Vec<KeyRow>, Vec<(String, &'a Table)>) {
    let mut rows = Vec::new();
    let mut nested = Vec::new();
    for (k, item) in table.iter() {
        let key = format!("{prefix}.{k}");
        match item {
            Item::Value(v) => {
                let doc = table
                    .key(k)
                    .map(|key| comment_text(key.leaf_decor().prefix().and_then(|p| p.as_str())))
                    .unwrap_or_default();
                rows.push(KeyRow { key, name: k.to_string(), doc, value: one_line(v) });
            }
            Item::Table(t) => nested.push((key, t)),
            Item::ArrayOfTables(a) => {
                for (i, t) in a.iter().enumerate() {
                    // Classes are addressed by name; other lists by index.
                    let id = t.get("name").and_then(|n| n.as_str()).map_or(i.to_string(), str::to_string);
                    nested.push((format!("{key}[{id}]"), t));
                }
            }
            Item::None => {}
        }
    }
    (rows, nested)
}

/// The groups of a config document, in file order.
pub fn groups(text: &str) -> Result<Vec<Group>, String> {
    let doc: DocumentMut = text.parse().map_err(|e: toml_edit::TomlError| e.to_string())?;
    let mut out = Vec::new();
    let mut stack: Vec<(String, &Table)> = Vec::new();
    for (k, item) in doc.iter() {
        if let Item::Table(t) = item {
            stack.push((k.to_string(), t));
        }
    }
    stack.reverse();
    while let Some((title, t)) = stack.pop() {
        let doc = comment_text(t.decor().prefix().and_then(|p| p.as_str()));
        let (rows, nested) = table_rows(t, &title);
        out.push(Group { title, doc, rows });
        for n in nested.into_iter().rev() {
            stack.push(n);
        }
    }
    Ok(out)
}

/// UI state of the config view.
#[derive(Default)]
pub struct ConfigView {
    /// Values being typed, by key, until applied.
    pub drafts: BTreeMap<String, String>,
    /// Name typed for "Save profile as".
    pub profile_name: String,
    /// Filter on key names.
    pub filter: String,
    /// A profile to load once the user confirms dropping unsaved edits.
    pub confirm_load: Option<String>,
    cached: Option<(String, Vec<Group>)>,
}

impl ConfigView {
    /// Draws the view; requests go out through the session's outbox.
    pub fn ui(&mut self, ui: &mut egui::Ui, session: &mut Session) {
        ui.horizontal(|ui| {
            let l = ui.label("Filter");
            ui.add(egui::TextEdit::singleline(&mut self.filter).desired_width(140.0)).labelled_by(l.id);
            if ui.button("Refresh").clicked() {
                session.refresh();
            }
        });
        let text = session.text();
        if self.cached.as_ref().is_none_or(|(t, _)| *t != text) {
            match groups(&text) {
                Ok(g) => self.cached = Some((text, g)),
                Err(e) => {
                    ui.label(RichText::new(format!("cannot read the robot's config: {e}")).color(Color32::RED));
                    return;
                }
            }
        }
        let groups = self.cached.as_ref().map(|(_, g)| g.clone()).unwrap_or_default();
        let filter = self.filter.to_lowercase();
        let mut apply: Option<(String, String)> = None;
        egui::ScrollArea::vertical().id_salt("config keys").max_height(ui.available_height() - 190.0).show(ui, |ui| {
            for g in &groups {
                let rows: Vec<&KeyRow> =
                    g.rows.iter().filter(|r| filter.is_empty() || r.key.to_lowercase().contains(&filter)).collect();
                if rows.is_empty() {
                    continue;
                }
                egui::CollapsingHeader::new(RichText::new(&g.title).strong())
                    .id_salt(&g.title)
                    .default_open(!filter.is_empty() || g.title == "stream")
                    .show(ui, |ui| {
                        if !g.doc.is_empty() {
                            ui.label(RichText::new(&g.doc).weak().small());
                        }
                        for r in rows {
                            if let Some(a) = self.row_ui(ui, session, r) {
                                apply = Some(a);
                            }
                        }
                    });
            }
        });
        if let Some((key, value)) = apply {
            match session.edit(&format!("set {key}"), vec![(key.clone(), value)], None) {
                Ok(()) => {
                    self.drafts.remove(&key);
                }
                Err(p) => {
                    session.notice = Some(crate::tuning::Notice {
                        error: true,
                        text: format!("{key} not applied"),
                        fields: p.into_iter().map(|p| (p.field, p.reason)).collect(),
                    })
                }
            }
        }
        ui.separator();
        self.profiles_ui(ui, session);
    }

    fn row_ui(&mut self, ui: &mut egui::Ui, session: &Session, r: &KeyRow) -> Option<(String, String)> {
        let mut out = None;
        ui.horizontal(|ui| {
            let name = ui.label(RichText::new(&r.name).monospace());
            let mut draft = self.drafts.get(&r.key).cloned().unwrap_or_else(|| r.value.clone());
            let resp = ui
                .add(egui::TextEdit::singleline(&mut draft).desired_width(ui.available_width() - 60.0))
                .labelled_by(name.id);
            let edited = draft != r.value;
            if resp.changed() {
                if edited {
                    self.drafts.insert(r.key.clone(), draft.clone());
                } else {
                    self.drafts.remove(&r.key);
                }
            }
            if edited {
                let check = session.check(&[(r.key.clone(), draft.clone())]);
                let ok = check.is_ok();
                let enter = resp.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                if ui.add_enabled(ok, egui::Button::new("Apply")).clicked() || (ok && enter) {
                    out = Some((r.key.clone(), draft.clone()));
                }
                if let Err(p) = check {
                    let why = problems_text(&p, "; ");
                    ui.end_row();
                    resp.on_hover_text(&why);
                    ui.label(RichText::new("invalid").color(Color32::from_rgb(255, 110, 90))).on_hover_text(why);
                }
            }
        });
        if !r.doc.is_empty() {
            ui.label(RichText::new(&r.doc).weak().small());
        }
        if let Some(d) = self.drafts.get(&r.key)
            && let Err(p) = session.check(&[(r.key.clone(), d.clone())])
        {
            for p in p {
                ui.label(
                    RichText::new(format!("{}: {}", p.field, p.reason)).small().color(Color32::from_rgb(255, 110, 90)),
                );
            }
        }
        out
    }

    fn profiles_ui(&mut self, ui: &mut egui::Ui, session: &mut Session) {
        ui.horizontal(|ui| {
            ui.label(RichText::new("Venue profiles").strong());
            if ui.button("List").clicked() {
                session.list_profiles();
            }
        });
        ui.horizontal(|ui| {
            let l = ui.label("Save as");
            ui.add(egui::TextEdit::singleline(&mut self.profile_name).desired_width(120.0)).labelled_by(l.id);
            if ui.add_enabled(!self.profile_name.trim().is_empty(), egui::Button::new("Save profile")).clicked() {
                let name = self.profile_name.trim().to_string();
                session.save_profile(&name);
            }
        });
        let names = session.profiles.clone();
        for name in &names {
            ui.horizontal(|ui| {
                ui.label(RichText::new(name).monospace());
                if ui.small_button("Load").clicked() {
                    if session.dirty {
                        self.confirm_load = Some(name.clone());
                    } else {
                        session.load_profile(name);
                    }
                }
                if ui.small_button("Diff with running").clicked() {
                    session.diff_profiles(name, "running");
                }
            });
        }
        if let Some(name) = self.confirm_load.clone() {
            ui.horizontal(|ui| {
                ui.label(
                    RichText::new(format!("Load {name} and drop the unsaved changes?"))
                        .color(Color32::from_rgb(255, 190, 60)),
                );
                if ui.button("Load anyway").clicked() {
                    session.load_profile(&name);
                    self.confirm_load = None;
                }
                if ui.button("Keep editing").clicked() {
                    self.confirm_load = None;
                }
            });
        }
        if let Some((a, b, lines)) = &session.diff {
            ui.label(format!("{a} -> {b}: {} keys differ", lines.len()));
            egui::ScrollArea::vertical().id_salt("diff").max_height(80.0).show(ui, |ui| {
                for l in lines {
                    ui.label(RichText::new(l).monospace().small());
                }
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_is_grouped_with_its_docs_and_class_names() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/omicam.toml")).unwrap();
        let g = groups(&text).unwrap();
        let titles: Vec<&str> = g.iter().map(|g| g.title.as_str()).collect();
        assert_eq!(&titles[..4], ["server", "stream", "vision", "vision.classes[ball]"], "{titles:?}");
        let stream = &g[1];
        let q = stream.rows.iter().find(|r| r.name == "jpeg_quality").unwrap();
        assert_eq!(q.key, "stream.jpeg_quality");
        assert_eq!(q.value, "60");
        assert!(q.doc.contains("Quality 60 keeps"), "{}", q.doc);
        let ball = &g[3];
        let area = ball.rows.iter().find(|r| r.name == "min_area_px").unwrap();
        assert_eq!(area.key, "vision.classes[ball].min_area_px");
        assert!(area.doc.contains("noise"), "{}", area.doc);
        // Every key of every group is one the server can address.
        let editor = omicam::config_edit::ConfigEditor::new(&text, None).unwrap();
        for r in g.iter().flat_map(|g| &g.rows) {
            assert_eq!(editor.get(&r.key).map_err(|p| p.reason), Ok(r.value.clone()), "{}", r.key);
        }
    }
}
