//! The house's rules, read off the source: each room (a folder or file of `src/`, or of the model
//! crate's `crates/rollplant-model/src/`) imports only the
//! rooms below it, no two files import each other, and only the commands' room knows clap.
//!
//! Imports are the `crate::ROOM` paths (and `super::` / `crate::ROOM::FILE` for files of one room)
//! in code, not in comments, and not in the test module at the end of a file (clippy's
//! `items_after_test_module` keeps it there).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Each room with its layer: a room may import only rooms of a lower layer. The README's
/// "Layout" section draws the same picture.
const LAYERS: &[(&str, u8)] = &[
    ("road", 0),
    ("model", 1),
    ("maneuver", 2),
    ("can", 2),
    ("rt", 2),
    ("sim", 3),
    ("bus", 3),
    ("plant", 4),
    ("report", 4),
    ("live", 4),
    ("ecu", 5),
    ("analysis", 5),
    ("config", 6),
    ("campaign", 7),
    ("tools", 7),
    ("commands", 8),
];

/// Rooms besides the commands that may use clap: none.
const CLAP_ROOMS: &[&str] = &["commands", "main"];

struct Source {
    /// Path below `src/`, e.g. `plant/core.rs`.
    rel: PathBuf,
    /// The code without comments and without the trailing test module.
    code: String,
}

fn sources(dir: &Path, root: &Path, out: &mut Vec<Source>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            sources(&path, root, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let text = std::fs::read_to_string(&path).unwrap();
            out.push(Source {
                rel: path.strip_prefix(root).unwrap().to_owned(),
                code: code_of(&text),
            });
        }
    }
}

/// `text` without `//` comments and without its test module.
fn code_of(text: &str) -> String {
    let body = match text.find("#[cfg(test)]\nmod ") {
        Some(i) => &text[..i],
        None => text,
    };
    body.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The room of a file: its first path component, without `.rs`.
fn room_of(rel: &Path) -> String {
    let first = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy();
    first.trim_end_matches(".rs").to_owned()
}

/// The identifiers that follow each `prefix` in `code`.
fn after<'a>(code: &'a str, prefix: &str) -> Vec<&'a str> {
    code.match_indices(prefix)
        .filter(|(i, _)| {
            // Not the tail of a longer path (`foo_crate::`).
            !code[..*i]
                .chars()
                .next_back()
                .is_some_and(|c| c.is_alphanumeric() || c == '_')
        })
        .map(|(i, _)| {
            let rest = &code[i + prefix.len()..];
            let end = rest
                .find(|c: char| !(c.is_alphanumeric() || c == '_'))
                .unwrap_or(rest.len());
            &rest[..end]
        })
        .filter(|name| !name.is_empty())
        .collect()
}

/// The files of `src/` and of the model crate's `src/` (its rooms `model` and `road` are the two
/// lowest: `src/lib.rs` re-exports them, so they are `crate::model` and `crate::road` in both).
fn all_sources() -> Vec<Source> {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut out = Vec::new();
    for root in [repo.join("src"), repo.join("crates/rollplant-model/src")] {
        sources(&root, &root, &mut out);
    }
    assert!(out.len() > 50, "read {} files under src/", out.len());
    out
}

#[test]
fn every_room_imports_only_rooms_below_it() {
    let layer: BTreeMap<&str, u8> = LAYERS.iter().copied().collect();
    let mut wrong = Vec::new();
    let mut seen_rooms = BTreeSet::new();
    for s in all_sources() {
        let room = room_of(&s.rel);
        if room == "lib" || room == "main" {
            continue;
        }
        seen_rooms.insert(room.clone());
        let Some(&own) = layer.get(room.as_str()) else {
            wrong.push(format!(
                "{}: room `{room}` has no layer in LAYERS",
                s.rel.display()
            ));
            continue;
        };
        for other in after(&s.code, "crate::") {
            if other == room {
                continue;
            }
            match layer.get(other) {
                Some(&l) if l < own => {}
                Some(&l) => wrong.push(format!(
                    "{}: `{room}` (layer {own}) imports `{other}` (layer {l})",
                    s.rel.display()
                )),
                None => wrong.push(format!("{}: imports unknown `{other}`", s.rel.display())),
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "imports that run up:\n{}",
        wrong.join("\n")
    );
    let listed: BTreeSet<String> = LAYERS.iter().map(|(r, _)| r.to_string()).collect();
    assert_eq!(
        seen_rooms, listed,
        "LAYERS lists exactly the rooms of src/ and the model crate"
    );
}

#[test]
fn no_two_files_import_each_other() {
    let files = all_sources();
    let names: BTreeSet<PathBuf> = files.iter().map(|s| s.rel.clone()).collect();
    // The sibling file a module name in `dir` stands for, if there is one.
    let file_in = |dir: &Path, name: &str| -> Option<PathBuf> {
        [
            dir.join(format!("{name}.rs")),
            dir.join(name).join("mod.rs"),
        ]
        .into_iter()
        .find(|p| names.contains(p))
    };
    let mut imports: BTreeMap<PathBuf, BTreeSet<PathBuf>> = BTreeMap::new();
    for s in &files {
        let dir = s.rel.parent().unwrap_or(Path::new(""));
        // In a mod.rs, `super` is the folder above; elsewhere it is the file's own folder.
        let super_dir = if s.rel.ends_with("mod.rs") {
            dir.parent().unwrap_or(Path::new(""))
        } else {
            dir
        };
        let mut targets: Vec<PathBuf> = after(&s.code, "super::")
            .into_iter()
            .filter_map(|n| file_in(super_dir, n))
            .collect();
        let room = room_of(&s.rel);
        let in_room = format!("crate::{room}::");
        targets.extend(
            after(&s.code, &in_room)
                .into_iter()
                .filter_map(|n| file_in(Path::new(&room), n)),
        );
        for t in targets {
            // A folder's mod.rs declares its files; a file using what mod.rs defines is no pair.
            if t != s.rel && !t.ends_with("mod.rs") && !s.rel.ends_with("mod.rs") {
                imports.entry(s.rel.clone()).or_default().insert(t);
            }
        }
    }
    let mut pairs = Vec::new();
    for (a, targets) in &imports {
        for b in targets {
            if a < b && imports.get(b).is_some_and(|t| t.contains(a)) {
                pairs.push(format!("{} <-> {}", a.display(), b.display()));
            }
        }
    }
    assert!(
        imports.len() > 20,
        "found imports in {} files",
        imports.len()
    );
    assert!(
        pairs.is_empty(),
        "files that import each other:\n{}",
        pairs.join("\n")
    );
}

#[test]
fn only_the_commands_know_clap() {
    let mut wrong = Vec::new();
    for s in all_sources() {
        let room = room_of(&s.rel);
        if !CLAP_ROOMS.contains(&room.as_str()) && !after(&s.code, "clap::").is_empty() {
            wrong.push(s.rel.display().to_string());
        }
    }
    assert!(wrong.is_empty(), "clap outside the commands: {wrong:?}");
}

/// The README's "Layout" section: each folder's entry (its first line and the indented lines
/// after it) by the folder's path (`src/plant/`; the model crate's rooms as `src/model/`).
fn readme_layout_entries() -> BTreeMap<String, String> {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let start = readme
        .find("\n## Layout\n")
        .expect("README has a Layout section");
    let section = &readme[start + 1..];
    let section = &section[..section[1..].find("\n## ").map_or(section.len(), |i| i + 1)];
    let mut entries = BTreeMap::new();
    let mut current: Option<(String, String)> = None;
    for line in section.lines() {
        let continued = line.starts_with("               ");
        if continued {
            if let Some((_, text)) = &mut current {
                text.push(' ');
                text.push_str(line.trim());
            }
            continue;
        }
        if let Some((key, text)) = current.take() {
            entries.insert(key, text);
        }
        let trimmed = line.trim_start();
        if let Some((key, text)) = trimmed.split_once(' ')
            && key.ends_with('/')
        {
            current = Some((key.to_owned(), text.trim().to_owned()));
        }
    }
    if let Some((key, text)) = current {
        entries.insert(key, text);
    }
    entries
}

#[test]
fn the_readme_layout_names_what_each_room_imports() {
    let mut imports: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for s in all_sources() {
        let room = room_of(&s.rel);
        if room == "lib" || room == "main" {
            continue;
        }
        let entry = imports.entry(room.clone()).or_default();
        for other in after(&s.code, "crate::") {
            if other != room {
                entry.insert(other.to_owned());
            }
        }
    }
    let entries = readme_layout_entries();
    assert!(entries.len() > 20, "read {} Layout entries", entries.len());
    let mut wrong = Vec::new();
    for (room, actual) in &imports {
        let key = format!("src/{room}/");
        let Some(text) = entries.get(&key) else {
            wrong.push(format!("{key}: no line in the README's Layout"));
            continue;
        };
        let Some(i) = text.rfind("imports ") else {
            wrong.push(format!("{key}: its line does not say what it imports"));
            continue;
        };
        let clause = text[i + "imports ".len()..].split(';').next().unwrap();
        let clause = clause.trim().trim_end_matches('.');
        let said: BTreeSet<String> = if clause == "every room" {
            imports.keys().filter(|r| *r != room).cloned().collect()
        } else if clause.starts_with("nothing") {
            BTreeSet::new()
        } else {
            clause.split(", ").map(str::to_owned).collect()
        };
        if &said != actual {
            wrong.push(format!(
                "{key}: the README says it imports {said:?}, it imports {actual:?}"
            ));
        }
    }
    assert!(
        wrong.is_empty(),
        "the README's Layout:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_rules_read_what_they_claim_to() {
    // The scanner itself: a path in a comment or a test module is not an import, one in code is.
    let code = code_of(
        "use crate::bus::X; // crate::live\n/// [`crate::report`]\nfn f() {}\n\
         #[cfg(test)]\nmod tests { use crate::commands; }\n",
    );
    assert_eq!(after(&code, "crate::"), ["bus"]);
    assert_eq!(after("my_crate::x crate::y", "crate::"), ["y"]);
    assert_eq!(room_of(Path::new("plant/core.rs")), "plant");
    assert_eq!(room_of(Path::new("lib.rs")), "lib");
}
