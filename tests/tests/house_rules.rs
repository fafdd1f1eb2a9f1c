//! Rules over the source of every crate of the workspace, each of its folders
//! included: no function of the code (tests aside) over 80 lines, unsafe code only in
//! `shared` and `link` and every unsafe block anywhere with its SAFETY comment, and no
//! module cycle in a crate.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// The workspace's members, as the root manifest lists them.
fn members() -> Vec<String> {
    let manifest = std::fs::read_to_string(workspace().join("Cargo.toml")).unwrap();
    let members = manifest.lines().find(|l| l.starts_with("members")).expect("members line");
    members.split('"').skip(1).step_by(2).map(String::from).collect()
}

/// Every `.rs` file under `dir`, subfolders included, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut dirs = vec![dir.to_path_buf()];
    while let Some(d) = dirs.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The code of a source file without its unit tests (everything from its first
/// `#[cfg(test)]` on).
fn without_tests(text: &str) -> &str {
    text.split("#[cfg(test)]").next().unwrap_or("")
}

/// Lines of each function of `text` (from its `fn` line to its closing brace), with
/// its name and first line. Strings and line comments are skipped when counting braces.
fn function_lengths(text: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let head = t.trim_start_matches("pub ").trim_start_matches("pub(crate) ").trim_start_matches("pub(super) ");
        let head = head.trim_start_matches("const ").trim_start_matches("unsafe ");
        let Some(rest) = head.strip_prefix("fn ") else { continue };
        let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        let (mut depth, mut opened) = (0i64, false);
        for (j, line) in lines.iter().enumerate().skip(i) {
            let code = line.split("//").next().unwrap_or("");
            let mut in_str = false;
            let mut prev = ' ';
            for c in code.chars() {
                match c {
                    '"' if prev != '\\' => in_str = !in_str,
                    '{' if !in_str => (depth, opened) = (depth + 1, true),
                    '}' if !in_str => depth -= 1,
                    _ => {}
                }
                prev = c;
            }
            if !opened && code.contains(';') {
                break;
            }
            if opened && depth <= 0 {
                out.push((name.clone(), i + 1, j - i + 1));
                break;
            }
        }
    }
    out
}

/// No function of any crate's code is longer than 80 lines: the loops read as
/// phases. Unit tests (`#[cfg(test)]` modules) and test files (`tests/`, `benches/`)
/// are exempt.
#[test]
fn no_function_of_any_crate_is_longer_than_80_lines() {
    let root = workspace();
    let mut long = Vec::new();
    let mut functions = BTreeMap::new();
    for member in members() {
        for p in rust_files(&root.join(&member).join("src")) {
            let text = std::fs::read_to_string(&p).unwrap();
            for (name, line, n) in function_lengths(without_tests(&text)) {
                *functions.entry(member.clone()).or_insert(0) += 1;
                if n > 80 {
                    long.push(format!("{}:{line}: {name} is {n} lines", p.display()));
                }
            }
        }
    }
    for krate in ["actor", "learner", "link", "launcher", "bridge", "report", "shared", "python", "tests"] {
        assert!(functions.get(krate).is_some_and(|&n| n > 5), "{krate}: {functions:?}: the scan is broken");
    }
    assert!(long.is_empty(), "{long:#?}");
    let lengths = function_lengths("fn a() {\n    let s = \"}\";\n}\nfn b();\n");
    assert_eq!(lengths, [("a".to_string(), 1, 3)]);
}

/// Errors are typed: no function of any crate's code (tests aside) returns a
/// `Result` whose error is a bare `String`, and no `FromStr` has a `String` error.
#[test]
fn no_crate_returns_string_errors() {
    let root = workspace();
    let mut found = Vec::new();
    for member in members() {
        for p in rust_files(&root.join(&member).join("src")) {
            let text = std::fs::read_to_string(&p).unwrap();
            for (i, line) in without_tests(&text).lines().enumerate() {
                let code = line.split("//").next().unwrap_or("");
                if code.contains("type Err = String") || code.contains("Result<") && code.contains(", String>") {
                    found.push(format!("{}:{}: {}", p.display(), i + 1, line.trim()));
                }
            }
        }
    }
    assert!(found.is_empty(), "{found:#?}");
}

/// The line of each `unsafe` block, impl or fn in `text` without a SAFETY comment on
/// it or in the four lines before it (comment lines are not code).
fn unexplained_unsafe(text: &str) -> (usize, Vec<usize>) {
    let lines: Vec<&str> = text.lines().collect();
    let (mut blocks, mut bare) = (0, Vec::new());
    for (i, l) in lines.iter().enumerate() {
        let code = l.split("//").next().unwrap_or("");
        let code = code.split('"').step_by(2).collect::<String>();
        let t = code.trim_start();
        let block = code
            .match_indices("unsafe {")
            .any(|(k, _)| k == 0 || !code.as_bytes()[k - 1].is_ascii_alphanumeric() && code.as_bytes()[k - 1] != b'_');
        let is_unsafe = block
            || ["unsafe impl", "unsafe fn", "pub unsafe fn", "pub(crate) unsafe fn"].iter().any(|p| t.starts_with(p));
        if !is_unsafe {
            continue;
        }
        blocks += 1;
        let before = &lines[i.saturating_sub(4)..=i];
        if !before.iter().any(|b| b.contains("SAFETY")) {
            bare.push(i + 1);
        }
    }
    (blocks, bare)
}

/// Unsafe code lives only in `shared` (system calls) and `link` (the wire types'
/// bytes); every other crate forbids it at its roots. Every unsafe block in every
/// file of every crate (tests and benches too) carries its SAFETY comment.
#[test]
fn unsafe_code_only_in_shared_and_link_and_each_block_explained() {
    let root = workspace();
    let (mut blocks, mut bare) = (BTreeMap::new(), Vec::new());
    for member in members() {
        let dir = root.join(&member);
        if !["shared", "link", "tests"].contains(&member.as_str()) {
            let bins = rust_files(&dir.join("src/bin"));
            for krate in
                ["src/lib.rs", "src/main.rs"].map(|f| dir.join(f)).into_iter().chain(bins).filter(|p| p.exists())
            {
                let text = std::fs::read_to_string(&krate).unwrap();
                assert!(text.contains("#![forbid(unsafe_code)]"), "{} does not forbid unsafe code", krate.display());
            }
        }
        for p in ["src", "tests", "benches", "examples"].into_iter().flat_map(|d| rust_files(&dir.join(d))) {
            let (n, lines) = unexplained_unsafe(&std::fs::read_to_string(&p).unwrap());
            *blocks.entry(member.clone()).or_insert(0) += n;
            bare.extend(lines.into_iter().map(|l| format!("{}:{l}", p.display())));
        }
    }
    assert!(bare.is_empty(), "unsafe without a SAFETY comment: {bare:#?}");
    assert!(blocks.get("shared").is_some_and(|&n| n >= 3) && blocks.get("link").is_some_and(|&n| n >= 2), "{blocks:?}");
    let (n, lines) =
        unexplained_unsafe("let a = unsafe { f() };\n// SAFETY: g has no preconditions.\nunsafe { g() };\n");
    assert_eq!((n, lines), (2, vec![1]), "the scan finds a bare block and accepts an explained one");
}

/// A crate's modules (path from the crate root, `""` for the root itself) and their
/// code without unit tests; `main.rs` of a crate with a `lib.rs` is another crate.
fn modules(src: &Path) -> BTreeMap<String, String> {
    let has_lib = src.join("lib.rs").exists();
    let mut out = BTreeMap::new();
    for p in rust_files(src) {
        let rel = p.strip_prefix(src).unwrap().with_extension("");
        let mut parts: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
        if parts == ["main"] && has_lib || parts.first().is_some_and(|f| f == "bin") {
            continue;
        }
        if matches!(parts.last().map(String::as_str), Some("mod" | "lib" | "main")) {
            parts.pop();
        }
        let text = std::fs::read_to_string(&p).unwrap();
        out.insert(parts.join("::"), without_tests(&text).to_string());
    }
    out
}

/// The modules `path` (in module `at`) names: `crate::a::b::item` → the longest of
/// `a::b`, `a` that is a module; `super::` relative to `at`.
fn resolve(at: &str, path: &str, known: &BTreeMap<String, String>) -> Option<String> {
    let mut segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
    let mut base: Vec<&str> = at.split("::").filter(|s| !s.is_empty()).collect();
    match segs.first() {
        Some(&"crate") => base.clear(),
        Some(&"super") => {
            while segs.first() == Some(&"super") {
                segs.remove(0);
                base.pop();
            }
            segs.insert(0, "super");
        }
        _ => return None,
    }
    let rest = &segs[1..];
    (0..=rest.len())
        .rev()
        .map(|k| base.iter().chain(&rest[..k]).copied().collect::<Vec<_>>().join("::"))
        .find(|m| known.contains_key(m))
}

/// The edges between sibling modules: module A names module B (`crate::` or
/// `super::` paths outside comments) where neither contains the other; the edge is
/// drawn between their ancestors just below the module holding both, so a folder
/// module counts as one node among its siblings (a child's use of its parent is
/// inside one unit and draws none).
fn sibling_edges(known: &BTreeMap<String, String>) -> BTreeSet<(String, String)> {
    let mut edges = BTreeSet::new();
    for (at, code) in known {
        for line in code.lines().filter(|l| !l.trim_start().starts_with("//")) {
            let starts = ["crate::", "super::"].into_iter().flat_map(|p| line.match_indices(p).map(|(k, _)| k));
            let starts = starts.filter(|&k| k == 0 || !matches!(line.as_bytes()[k - 1], b'a'..=b'z' | b'_' | b':'));
            for k in starts {
                let path: String =
                    line[k..].chars().take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':').collect();
                let Some(to) = resolve(at, &path, known) else { continue };
                let (a, b): (Vec<&str>, Vec<&str>) = (at.split("::").collect(), to.split("::").collect());
                let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
                if at.is_empty() || to.is_empty() || common == a.len() || common == b.len() {
                    continue;
                }
                edges.insert((a[..=common].join("::"), b[..=common].join("::")));
            }
        }
    }
    edges
}

/// A cycle among `edges`, if any, as the modules along it.
fn find_cycle(edges: &BTreeSet<(String, String)>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        edges: &BTreeSet<(String, String)>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == n) {
            return Some(path[i..].iter().cloned().chain([n.to_string()]).collect());
        }
        if done.contains(n) {
            return None;
        }
        path.push(n.to_string());
        for (_, to) in edges.iter().filter(|(from, _)| from == n) {
            if let Some(c) = visit(to, edges, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(n.to_string());
        None
    }
    let mut done = BTreeSet::new();
    edges.iter().find_map(|(from, _)| visit(from, edges, &mut Vec::new(), &mut done))
}

/// No crate has a module cycle: no two sibling modules use each other, directly or
/// through others (the learner's checkpoint ↔ run and intake ↔ run were such).
#[test]
fn no_crate_has_a_module_cycle() {
    let root = workspace();
    let mut cycles = Vec::new();
    for member in members() {
        let known = modules(&root.join(&member).join("src"));
        if let Some(c) = find_cycle(&sibling_edges(&known)) {
            cycles.push(format!("{member}: {}", c.join(" → ")));
        }
    }
    assert!(cycles.is_empty(), "{cycles:#?}");
    let learner = modules(&root.join("learner/src"));
    let edges = sibling_edges(&learner);
    assert!(edges.contains(&("checkpoint".into(), "dqn".into())), "the scan is broken: {edges:?}");
    assert!(edges.contains(&("run".into(), "checkpoint".into())), "the scan is broken: {edges:?}");
    let mut with_cycle = learner.clone();
    with_cycle.get_mut("checkpoint").unwrap().push_str("\nuse crate::run::summary::Summary;\n");
    assert_eq!(
        find_cycle(&sibling_edges(&with_cycle)).map(|c| c.len()),
        Some(3),
        "a checkpoint that used run again would be a cycle"
    );
}
