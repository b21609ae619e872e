//! The docs name no stale path: every repository path in the README, the changelog, SECURITY.md
//! and `docs/`, and every relative link in them, exists.

use std::path::{Path, PathBuf};

/// Where a path written repository-relative may start.
const ROOTS: [&str; 9] =
    ["server/", "app/", "protocol/", "tests/", "assets/", "fuzz/", "screenshots/", "docs/", ".ci/"];

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn is_path_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || "_./-".contains(c)
}

/// Repository-relative paths written anywhere in `text` (cut at a wildcard or placeholder).
fn paths_in(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (i, _) in text.char_indices() {
        let before = text[..i].chars().next_back();
        if before.is_some_and(is_path_char) || !ROOTS.iter().any(|r| text[i..].starts_with(r)) {
            continue;
        }
        let path: String = text[i..].chars().take_while(|&c| is_path_char(c)).collect();
        out.push(path.trim_end_matches(['.', '-']).to_string());
    }
    out
}

/// The targets of relative Markdown links in `text`, without their fragment.
fn links_in(text: &str) -> Vec<String> {
    text.split("](")
        .skip(1)
        .filter_map(|rest| rest.split(')').next())
        .map(|t| t.split('#').next().unwrap_or_default().to_string())
        .filter(|t| !t.is_empty() && !t.contains("://") && !t.starts_with("mailto:"))
        .collect()
}

#[test]
fn every_path_and_link_the_docs_name_exists() {
    let root = repo();
    let mut files: Vec<PathBuf> = ["README.md", "CHANGELOG.md", "SECURITY.md"].iter().map(|f| root.join(f)).collect();
    let docs = std::fs::read_dir(root.join("docs")).expect("a docs/ folder");
    files.extend(docs.filter_map(Result::ok).map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "md")));
    assert!(files.len() > 8, "the docs: {files:?}");
    let mut missing = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let name = file.strip_prefix(&root).unwrap_or(file).display().to_string();
        for p in paths_in(&text) {
            if !root.join(&p).exists() {
                missing.push(format!("{name}: `{p}`"));
            }
        }
        let dir = file.parent().expect("a folder");
        for l in links_in(&text) {
            if !dir.join(&l).exists() {
                missing.push(format!("{name}: link ({l})"));
            }
        }
    }
    assert!(missing.is_empty(), "stale paths in the docs:\n{}", missing.join("\n"));
}

#[test]
fn the_path_finder_sees_paths_in_prose_code_and_links() {
    let text = "see `server/core/src/pipeline.rs`, (server/src/source/) and [x](../assets/omicam.toml#top); \
                not core/src/x.rs nor assets/fields/*.toml past the star.";
    assert_eq!(paths_in(text), ["server/core/src/pipeline.rs", "server/src/source/", "assets/fields/"]);
    assert_eq!(links_in(text), ["../assets/omicam.toml"]);
}
