//! The house's invariants (ARCHITECTURE.md, "Invariants"), checked over the source tree:
//!
//! 1. libraries print nothing: no `println!`, `eprintln!`, `print!`, `eprint!` or `dbg!` in
//!    the library code of a crate (its `src/`, test modules and test files aside); only the two
//!    binaries (`gaitcast-cli`, `gaitcast-suit-node`) print;
//! 2. paths under `registry/`, `reports/` and `keys/` come from `gaitcast-layout`: outside it,
//!    no string literal naming one of their folders or files is joined onto a path
//!    (`.join("runs")`, `Path::new("keys/lab.pub")`, …);
//! 3. rooms of one concept: no source file over 800 lines, no function over 150 lines, unless a
//!    comment starting `// Kept whole:` right above it says why.
//!
//! Each rule is a function over (file name, text), so the tests below also show that it fails
//! on a planted violation.

use std::path::{Path, PathBuf};

const MAX_FILE_LINES: usize = 800;
const MAX_FN_LINES: usize = 150;
/// The crates whose `src/` is a binary's: they are the ones that print.
const BINARIES: [&str; 2] = ["gaitcast-cli", "gaitcast-suit-node"];
/// The folder and file names the layout owns (registry, reports, keys and what lies in them).
const LAYOUT_NAMES: [&str; 26] = [
    "registry",
    "reports",
    "keys",
    "runs",
    "experiments",
    "claims",
    "queue",
    "suit-evals",
    "suits",
    "shared",
    "checkpoints",
    "slurm",
    "tls",
    "gaitcast.duckdb",
    "deployments.jsonl",
    "executions.jsonl",
    "run.json",
    "eval.json",
    "model",
    "current.bundle",
    "suit.pub",
    "lab.key",
    "lab.pub",
    "ca.crt",
    "ca.key",
    "lab.crt",
];

/// The checkout under test: cargo runs a test binary in its package's folder, which for this root
/// package is the workspace. (`CARGO_MANIFEST_DIR` is fixed when the binary is built, and cargo
/// reuses a binary built from another clone that shares the build cache.)
fn workspace() -> PathBuf {
    std::env::current_dir()
        .ok()
        .filter(|d| d.join("crates").is_dir())
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}

/// Every `.rs` file under `dir`.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The library source files of every crate: `(crate, path)`, test files aside.
fn library_files() -> Vec<(String, PathBuf)> {
    let mut out = Vec::new();
    let crates = workspace().join("crates");
    for entry in std::fs::read_dir(&crates).expect("crates/").flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let mut files = Vec::new();
        rust_files(&entry.path().join("src"), &mut files);
        for f in files {
            if !is_test_file(&f) {
                out.push((name.clone(), f));
            }
        }
    }
    out.sort();
    assert!(out.len() > 100, "the walk found {} files", out.len());
    out
}

/// A file of tests only (`tests.rs`, `*_tests.rs`, `testutil.rs`).
fn is_test_file(path: &Path) -> bool {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default();
    name == "tests.rs" || name.ends_with("_tests.rs") || name == "testutil.rs"
}

/// The library part of a file: its lines before the first top-level `#[cfg(test)]`.
fn library_part(text: &str) -> Vec<&str> {
    text.lines()
        .take_while(|l| l.trim_end() != "#[cfg(test)]")
        .collect()
}

fn is_comment(line: &str) -> bool {
    line.trim_start().starts_with("//")
}

/// Rule 1: the lines of a library file that print, `(line number, line)`.
fn prints(text: &str) -> Vec<(usize, String)> {
    let macros = ["println!(", "eprintln!(", "print!(", "eprint!(", "dbg!("];
    library_part(text)
        .iter()
        .enumerate()
        .filter(|(_, l)| !is_comment(l))
        .filter(|(_, l)| {
            macros.iter().any(|m| {
                l.match_indices(m).any(|(i, _)| {
                    // `eprintln!(` contains `println!(`: only a macro name that starts a word.
                    i == 0
                        || !l.as_bytes()[i - 1].is_ascii_alphanumeric()
                            && l.as_bytes()[i - 1] != b'_'
                })
            })
        })
        .map(|(i, l)| (i + 1, l.trim().to_string()))
        .collect()
}

/// Rule 2: the lines that join a layout-owned name onto a path by hand.
fn hand_joined(text: &str) -> Vec<(usize, String)> {
    let openers = [".join(\"", "Path::new(\"", "PathBuf::from(\""];
    library_part(text)
        .iter()
        .enumerate()
        .filter(|(_, l)| !is_comment(l))
        .filter(|(_, l)| {
            openers.iter().any(|o| {
                l.match_indices(o).any(|(i, _)| {
                    let rest = &l[i + o.len()..];
                    LAYOUT_NAMES.iter().any(|name| {
                        rest.strip_prefix(name)
                            .is_some_and(|after| after.starts_with('"') || after.starts_with('/'))
                    })
                })
            })
        })
        .map(|(i, l)| (i + 1, l.trim().to_string()))
        .collect()
}

/// Rule 3: the functions over the limit without a `// Kept whole:` comment above them,
/// `(line number, name, lines)`. A function of rustfmt'd code ends at the closing brace at its
/// `fn` line's indentation.
fn long_functions(text: &str) -> Vec<(usize, String, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let trimmed = line.trim_start();
        let indent = &line[..line.len() - trimmed.len()];
        let Some(name) = fn_name(trimmed) else {
            continue;
        };
        if line.trim_end().ends_with(';') {
            continue;
        }
        let close = format!("{indent}}}");
        let Some(end) = (i + 1..lines.len()).find(|&j| lines[j].trim_end() == close) else {
            continue;
        };
        let n = end - i + 1;
        if n > MAX_FN_LINES && !kept_whole(&lines, i) {
            out.push((i + 1, name, n));
        }
    }
    out
}

/// The name of the function a line declares, if it declares one.
fn fn_name(trimmed: &str) -> Option<String> {
    let mut rest = trimmed;
    for prefix in [
        "pub(crate) ",
        "pub(super) ",
        "pub ",
        "const ",
        "async ",
        "unsafe ",
    ] {
        rest = rest.strip_prefix(prefix).unwrap_or(rest);
    }
    let rest = rest.strip_prefix("fn ")?;
    let name: String = rest
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect();
    (!name.is_empty()).then_some(name)
}

/// True when a `// Kept whole:` comment sits above line `i`, past its docs and attributes.
fn kept_whole(lines: &[&str], mut i: usize) -> bool {
    while i > 0 {
        i -= 1;
        let l = lines[i].trim_start();
        if l.starts_with("// Kept whole:") {
            return true;
        }
        if !(l.starts_with("///") || l.starts_with("#[") || l.starts_with("//")) {
            return false;
        }
    }
    false
}

/// Rule 3 for files: over the limit without a `// Kept whole:` line in its first 20 lines.
fn too_long(text: &str) -> Option<usize> {
    let n = text.lines().count();
    let said = text
        .lines()
        .take(20)
        .any(|l| l.trim_start().starts_with("// Kept whole:"));
    (n > MAX_FILE_LINES && !said).then_some(n)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn rel(path: &Path) -> String {
    path.strip_prefix(workspace())
        .unwrap_or(path)
        .display()
        .to_string()
}

#[test]
fn libraries_print_nothing() {
    let mut found = Vec::new();
    for (krate, path) in library_files() {
        if BINARIES.contains(&krate.as_str()) {
            continue;
        }
        for (n, line) in prints(&read(&path)) {
            found.push(format!("{}:{n}: {line}", rel(&path)));
        }
    }
    assert!(
        found.is_empty(),
        "a library prints (hand what it has to say to the caller):\n{}",
        found.join("\n")
    );
}

#[test]
fn registry_reports_and_keys_paths_come_from_the_layout() {
    let mut found = Vec::new();
    for (krate, path) in library_files() {
        if krate == "gaitcast-layout" {
            continue;
        }
        for (n, line) in hand_joined(&read(&path)) {
            found.push(format!("{}:{n}: {line}", rel(&path)));
        }
    }
    assert!(
        found.is_empty(),
        "a path under registry/, reports/ or keys/ is joined by hand (use gaitcast-layout):\n{}",
        found.join("\n")
    );
}

#[test]
fn rooms_hold_one_concept() {
    let mut found = Vec::new();
    for (_, path) in library_files() {
        let text = read(&path);
        if let Some(n) = too_long(&text) {
            found.push(format!(
                "{}: {n} lines (at most {MAX_FILE_LINES})",
                rel(&path)
            ));
        }
        for (at, name, n) in long_functions(&library_part(&text).join("\n")) {
            found.push(format!(
                "{}:{at}: fn {name} has {n} lines (at most {MAX_FN_LINES}, or a `// Kept whole:` comment)",
                rel(&path)
            ));
        }
    }
    assert!(found.is_empty(), "rooms too big:\n{}", found.join("\n"));
}

// The rules fail on what they forbid.

#[test]
fn a_planted_eprintln_is_found() {
    let text = "fn f() {\n    eprintln!(\"warning: {x}\");\n}\n";
    assert_eq!(
        prints(text),
        vec![(2, "eprintln!(\"warning: {x}\");".to_string())]
    );
    assert_eq!(prints("fn f() {\n    println!(\"x\");\n}\n").len(), 1);
    // Comments, words that merely end in `print` and test modules do not count.
    assert!(prints("// println!(\"x\")\nfn f() { writeln!(f, \"x\") }\n").is_empty());
    assert!(
        prints("fn f() {}\n#[cfg(test)]\nmod tests { fn t() { println!(\"x\"); } }\n").is_empty()
    );
}

#[test]
fn a_planted_hand_joined_registry_path_is_found() {
    let text = "fn f(root: &Path) -> PathBuf {\n    root.join(\"registry\").join(\"runs\")\n}\n";
    assert_eq!(hand_joined(text).len(), 1);
    assert_eq!(
        hand_joined("let k = Path::new(\"keys/lab.pub\");\n").len(),
        1
    );
    assert_eq!(hand_joined("let r = root.join(\"reports\");\n").len(), 1);
    // Other names, and names the layout does not own, pass.
    assert!(hand_joined("let p = dir.join(\"features.parquet\");\n").is_empty());
    assert!(hand_joined("let p = dir.join(\"models-old\");\n").is_empty());
    assert!(
        hand_joined("let p = layout.run(id).join(RegistryLayout::RUN_MODEL_DIR);\n").is_empty()
    );
}

#[test]
fn a_planted_long_function_is_found_unless_kept_whole() {
    let body = "    let x = 1;\n".repeat(MAX_FN_LINES);
    let text = format!("/// Docs.\npub fn long() {{\n{body}}}\n");
    assert_eq!(
        long_functions(&text),
        vec![(2, "long".to_string(), MAX_FN_LINES + 2)]
    );
    let kept = format!(
        "// Kept whole: one numeric kernel.\n/// Docs.\n#[inline]\npub fn long() {{\n{body}}}\n"
    );
    assert!(long_functions(&kept).is_empty());
    let short = "fn short() {\n    let x = 1;\n}\n";
    assert!(long_functions(short).is_empty());
    assert_eq!(
        too_long(&"x\n".repeat(MAX_FILE_LINES + 1)),
        Some(MAX_FILE_LINES + 1)
    );
    assert_eq!(too_long(&"x\n".repeat(MAX_FILE_LINES)), None);
}
