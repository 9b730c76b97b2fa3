//! The arrows between the crate's layers, checked on its own source: `jobs/`, `domain/` and
//! `store/` never import `http` (the HTTP edge sits on top of them) nor `cli`, and no module
//! outside `cli/` imports `cli` (subcommands call the library, never the other way).

use std::path::{Path, PathBuf};

/// Every `.rs` file under `dir`, recursively.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).expect("a source directory") {
        let path = entry.expect("a directory entry").path();
        if path.is_dir() {
            out.extend(sources(&path));
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
    out
}

/// Whether `text` refers to module `module` of this crate (`crate::m`, `super::m` at the top,
/// or `m` inside a `use crate::{…}` group).
fn imports(text: &str, module: &str) -> bool {
    let path = format!("crate::{module}");
    let group = |line: &str| {
        line.trim_start().starts_with("use crate::{")
            && line
                .split(|c: char| !c.is_alphanumeric() && c != '_')
                .any(|w| w == module)
    };
    text.lines().any(|line| {
        let code = line.split("//").next().unwrap_or_default();
        code.split(|c: char| !c.is_alphanumeric() && c != '_' && c != ':')
            .any(|w| w == path || w.starts_with(&format!("{path}::")))
            || group(code)
    })
}

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

#[test]
fn jobs_domain_and_store_never_import_http_or_cli() {
    let mut offenders = Vec::new();
    for layer in ["jobs", "domain", "store"] {
        for file in sources(&src().join(layer)) {
            let text = std::fs::read_to_string(&file).expect("a readable source file");
            for module in ["http", "cli"] {
                if imports(&text, module) {
                    offenders.push(format!("{} imports {module}", file.display()));
                }
            }
        }
    }
    assert!(offenders.is_empty(), "layering broken: {offenders:#?}");
}

#[test]
fn nothing_outside_cli_imports_cli() {
    let cli = src().join("cli");
    let offenders: Vec<String> = sources(&src())
        .into_iter()
        .filter(|f| !f.starts_with(&cli))
        .filter(|f| imports(&std::fs::read_to_string(f).expect("a source file"), "cli"))
        .map(|f| f.display().to_string())
        .collect();
    assert!(
        offenders.is_empty(),
        "modules below cli/ import it: {offenders:#?}"
    );
}

#[test]
fn the_check_sees_imports() {
    assert!(imports("use crate::http::dto::X;", "http"));
    assert!(imports(
        "    let x = crate::http::results::score(db);",
        "http"
    ));
    assert!(imports("use crate::{http, store};", "http"));
    assert!(!imports("use crate::store; // not crate::http", "http"));
    assert!(!imports("use crate::https_thing;", "http"));
}
