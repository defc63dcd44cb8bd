//! Regression test for issue 15: a clone anywhere passes `cargo x test`, so no test, recipe or
//! script reads outside the repository. Every relative path written in a source file, recipe or
//! script must stay inside the clone, resolved from the file's folder or from its crate's.

use std::path::{Component, Path, PathBuf};

const SKIP_DIRS: &[&str] = &[
    ".git",
    "target",
    "out",
    "node_modules",
    "__pycache__",
    ".venv",
];

fn scanned(path: &Path) -> bool {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    matches!(ext, "rs" | "sh" | "py" | "toml") || matches!(name, "Justfile" | "run")
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if path.is_dir() {
            if !SKIP_DIRS.contains(&name) {
                walk(&path, out);
            }
        } else if scanned(&path) {
            out.push(path);
        }
    }
}

/// `base/rel` with `.` and `..` folded, without touching the file system.
fn lexical_join(base: &Path, rel: &str) -> PathBuf {
    let mut out = PathBuf::new();
    for part in base.join(rel).components() {
        match part {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

/// The folder of the nearest Cargo.toml at or above `dir` (inside the repository).
fn crate_dir(root: &Path, dir: &Path) -> PathBuf {
    let mut at = dir.to_path_buf();
    while at.starts_with(root) {
        if at.join("Cargo.toml").is_file() {
            return at;
        }
        if !at.pop() {
            break;
        }
    }
    root.to_path_buf()
}

/// Every run of `../` segments with the path that follows it, and whether it stands in an
/// `include_str!`/`include_bytes!` or a `#[path = ...]` attribute (resolved from the file's
/// folder, not the crate's).
fn parent_paths(text: &str) -> Vec<(String, bool)> {
    let pattern = regex::Regex::new(r"(?:\.\./)+[A-Za-z0-9_.\-/]*").unwrap();
    let mut out = Vec::new();
    for line in text.lines() {
        for m in pattern.find_iter(line) {
            let before = &line[..m.start()];
            let included = before.contains("include_str!(")
                || before.contains("include_bytes!(")
                || before.trim_start().starts_with("#[path");
            out.push((m.as_str().to_string(), included));
        }
    }
    out
}

/// Where a relative path in `file` is resolved from: in Rust, the file's folder for an
/// include and the crate's folder otherwise (cargo runs tests there, and CARGO_MANIFEST_DIR is
/// it); in recipes and scripts, the repository root (where they run) or the script's folder.
fn escapes(root: &Path, file: &Path, text: &str) -> Vec<String> {
    let dir = file.parent().unwrap_or(root);
    let rust = file.extension().is_some_and(|e| e == "rs");
    let mut found = Vec::new();
    for (rel, included) in parent_paths(text) {
        let bases = match (rust, included) {
            (true, true) => vec![dir.to_path_buf()],
            (true, false) => vec![crate_dir(root, dir)],
            (false, _) => vec![dir.to_path_buf(), root.to_path_buf()],
        };
        if !bases
            .iter()
            .any(|base| lexical_join(base, &rel).starts_with(root))
        {
            found.push(format!("{}: {rel}", file.display()));
        }
    }
    for needle in ["shared/data", "/work/shared"] {
        if text.contains(needle) {
            found.push(format!("{}: names {needle}", file.display()));
        }
    }
    found
}

fn root() -> PathBuf {
    lexical_join(Path::new(env!("CARGO_MANIFEST_DIR")), ".")
}

#[test]
fn no_source_recipe_or_script_reads_outside_the_clone() {
    let root = root();
    let mut files = Vec::new();
    walk(&root, &mut files);
    assert!(
        files.len() > 100,
        "expected the whole tree, found {}",
        files.len()
    );
    let me = root.join("tests/repo_contained.rs");
    let mut problems = Vec::new();
    for file in files.iter().filter(|f| **f != me) {
        let Ok(text) = std::fs::read_to_string(file) else {
            continue;
        };
        problems.extend(escapes(&root, file, &text));
    }
    assert!(
        problems.is_empty(),
        "paths that leave the repository:\n{}",
        problems.join("\n")
    );
}

#[test]
fn the_check_catches_an_escape() {
    let root = root();
    let test = root.join("recordings/tests/conformance.rs");
    let escaping = r#"Path::new(&here).join("../../shared/data/mcap-conformance")"#;
    assert_eq!(escapes(&root, &test, escaping).len(), 2, "both rules fire");
    let inside = r#"concat!(env!("CARGO_MANIFEST_DIR"), "/../planner/data/x.json")"#;
    let participant = root.join("agents/participant/tests/performance.rs");
    assert!(escapes(&root, &participant, inside).is_empty());
    let far = "include_str!(\"../../../../../etc/passwd\")";
    assert_eq!(escapes(&root, &participant, far).len(), 1);
    // A module's `#[path]` is the file's folder's too: in, and out.
    let test = root.join("tests/gesture_instruct_llm.rs");
    let module = "#[path = \"../agents/planner/tests/common/mod.rs\"]";
    assert!(escapes(&root, &test, module).is_empty());
    let out = "#[path = \"../../elsewhere/mod.rs\"]";
    assert_eq!(escapes(&root, &test, out).len(), 1);
}

#[test]
fn the_conformance_suite_is_vendored_with_its_licence() {
    let dir = root().join("recordings/tests/data/mcap-conformance");
    let licence = std::fs::read_to_string(dir.join("LICENSE")).expect("LICENSE beside the data");
    assert!(licence.starts_with("MIT License"), "{licence}");
    let readme = std::fs::read_to_string(dir.join("README.md")).expect("README with the origin");
    assert!(readme.contains("foxglove/mcap") && readme.contains("Commit:"));
}
