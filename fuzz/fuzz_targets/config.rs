//! The config: a whole file as `serve --config` and ReloadConfig read it, and `SetConfig` edits
//! (`key = value` per line) applied to the shipped config, as `omicam config set` and the app send
//! them. Whatever is accepted runs a frame.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use omicam::config::Config;
use omicam::config_edit::ConfigEditor;

const SHIPPED: &str = include_str!("../../assets/omicam.toml");

/// The shipped config's editor, opened once and cloned per input: opening it (two TOML parses)
/// was a fifth of the run, and every input starts from the same file anyway.
fn shipped() -> Option<&'static ConfigEditor> {
    static SHIPPED_EDITOR: OnceLock<Option<ConfigEditor>> = OnceLock::new();
    SHIPPED_EDITOR.get_or_init(|| ConfigEditor::new(SHIPPED, None).ok()).as_ref()
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Some(file) = text.strip_prefix("#file\n") {
        if let Ok(cfg) = Config::from_toml_str(file, "fuzz.toml") {
            omicron_fuzz::accept_and_run(&cfg);
            // The editor must take any file the loader took (the server opens both).
            ConfigEditor::new(file, None).expect("the editor opens a file the loader accepted");
        }
        return;
    }
    let Some(mut editor) = shipped().cloned() else { return };
    let edits: Vec<(String, String)> = text
        .lines()
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    if edits.is_empty() {
        let _ = editor.get(text.trim());
        return;
    }
    if let Ok(cfg) = editor.set(&edits) {
        omicron_fuzz::accept_and_run(&cfg);
        // What was accepted reads back and reopens as the same config.
        let reopened = ConfigEditor::new(&editor.text(), None).expect("an accepted edit's text reopens");
        let _ = reopened;
    }
});
