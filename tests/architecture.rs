//! The shape of the library (docs/ARCHITECTURE.md): no top-level module imports one that
//! imports it back, directly or through others. Read from the sources: every `crate::name`
//! path outside `#[cfg(test)] mod tests` blocks — in code and in doc links alike (a doc that
//! points up the flow is a dependency too, and `../shared/tools/modcycles.py` counts it) — is
//! an edge from the file's top-level module to `name`. Inside a module the same holds between
//! its files: no file imports a sibling (or a sibling's descendant) that imports it back, with
//! `super::`, `self::` and `crate::` paths resolved and a parent's `pub use` re-exports traced
//! to the file that defines the item.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") && !p.ends_with("tests.rs") {
            // `tests.rs` files are unit-test modules (`#[cfg(test)] mod tests;`).
            out.push(p);
        }
    }
}

/// A file without its unit-test modules: everything from the first inline `#[cfg(test)] mod
/// NAME {` (a `#[cfg(test)] mod tests;` declaration cuts nothing; its file is left out whole).
fn code(text: &str) -> String {
    let mut from = 0;
    while let Some(i) = text[from..].find("#[cfg(test)]\nmod ") {
        let at = from + i;
        let line_end = text[at + "#[cfg(test)]\n".len()..]
            .find('\n')
            .map_or(text.len(), |e| at + "#[cfg(test)]\n".len() + e);
        if text[at..line_end].contains('{') {
            return text[..at].to_string();
        }
        from = line_end;
    }
    text.to_string()
}

/// The first path segment of every item a `crate::` path names, braces expanded one level.
fn targets(code: &str) -> Vec<String> {
    paths(code)
        .into_iter()
        .filter(|p| p.first().map(String::as_str) == Some("crate"))
        .filter_map(|p| p.get(1).cloned())
        .collect()
}

fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let module = |p: &Path| -> String {
        let rel = p.strip_prefix(&src).unwrap();
        let first = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        first.trim_end_matches(".rs").to_string()
    };
    let modules: BTreeSet<String> = files.iter().map(|p| module(p)).collect();
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        let m = module(f);
        if m == "lib" || m == "main" {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        let deps = g.entry(m.clone()).or_default();
        for t in targets(&code(&text)) {
            if t != m && modules.contains(&t) {
                deps.insert(t);
            }
        }
    }
    g
}

/// Modules reachable from `from`.
fn reachable(g: &BTreeMap<String, BTreeSet<String>>, from: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![from.to_string()];
    while let Some(m) = todo.pop() {
        for d in g.get(&m).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

#[test]
fn no_module_imports_one_that_imports_it_back() {
    let g = graph();
    assert!(
        g.contains_key("expand") && g.contains_key("pipeline"),
        "{g:?}"
    );
    let mut cycles = Vec::new();
    for m in g.keys() {
        if reachable(&g, m).contains(m) {
            cycles.push(m.clone());
        }
    }
    assert!(
        cycles.is_empty(),
        "modules on an import cycle: {cycles:?}\ngraph: {g:#?}"
    );
}

#[test]
fn the_core_does_not_reach_the_doors() {
    let g = graph();
    for core in [
        "scene", "signal", "expand", "guide", "stereo", "metrics", "pipeline",
    ] {
        let r = reachable(&g, core);
        assert!(
            !r.contains("app") && !r.contains("cli"),
            "{core} reaches a door: {r:?}"
        );
    }
}

#[test]
fn the_reader_sees_a_planted_cycle() {
    // The reader itself: braces, nested paths, doc links; the test module is cut.
    let t = targets(&code(
        "use crate::{expand::{self, X}, guide};\n#[cfg(test)]\nmod tests;\n//! [`crate::app`]\nlet x = crate::scene::f();\n#[cfg(test)]\nmod tests { use crate::cli; }",
    ));
    assert_eq!(t, ["expand", "guide", "app", "scene"]);
    let mut g = BTreeMap::new();
    g.insert("a".to_string(), BTreeSet::from(["b".to_string()]));
    g.insert("b".to_string(), BTreeSet::from(["a".to_string()]));
    assert!(reachable(&g, "a").contains("a"));
}

/// A file's module path: `src/app/view.rs` → `[app, view]`, `src/app/mod.rs` → `[app]`.
fn module_path(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap();
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().unwrap();
    if last != "mod.rs" {
        parts.push(last.trim_end_matches(".rs").to_string());
    }
    parts
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// Every path that starts with `crate::`, `self::` or `super::` in `code`, as its segments,
/// a trailing `{…}` group expanded one level (each item's own leading segments).
fn paths(code: &str) -> Vec<Vec<String>> {
    let b: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = ["crate::", "self::", "super::"]
            .iter()
            .any(|k| b[i..].iter().take(k.len()).copied().eq(k.chars()));
        let boundary = i == 0 || !(is_ident(b[i - 1]) || b[i - 1] == ':');
        if !(starts && boundary) {
            i += 1;
            continue;
        }
        // Segments up to the first character that is neither an identifier nor `::`.
        let mut segs = Vec::new();
        let mut cur = String::new();
        while i < b.len() {
            if is_ident(b[i]) {
                cur.push(b[i]);
                i += 1;
            } else if b[i] == ':' && b.get(i + 1) == Some(&':') {
                segs.push(std::mem::take(&mut cur));
                i += 2;
            } else {
                break;
            }
        }
        if !cur.is_empty() {
            segs.push(cur);
        }
        if b.get(i) == Some(&'{') {
            let mut depth = 0;
            let mut item = String::new();
            let mut items = Vec::new();
            while i < b.len() {
                let c = b[i];
                i += 1;
                match c {
                    '{' => {
                        depth += 1;
                        if depth == 1 {
                            continue;
                        }
                    }
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    _ => {}
                }
                if depth == 1 && c == ',' {
                    items.push(std::mem::take(&mut item));
                } else {
                    item.push(c);
                }
            }
            items.push(item);
            for it in items {
                let mut p = segs.clone();
                p.extend(
                    it.trim()
                        .split("::")
                        .map(|s| s.chars().take_while(|&c| is_ident(c)).collect::<String>())
                        .take_while(|s| !s.is_empty()),
                );
                out.push(p);
            }
        } else {
            out.push(segs);
        }
    }
    out
}

/// `path`, as written in the file of module `at`, made absolute (`self` in `a/b.rs` is `a::b`,
/// in `a/mod.rs` it is `a`).
fn resolve(path: &[String], at: &[String]) -> Vec<String> {
    let mut base: Vec<String> = at.to_vec();
    let mut rest = path;
    match rest.first().map(String::as_str) {
        Some("crate") => {
            base.clear();
            rest = &rest[1..];
        }
        Some("self") => rest = &rest[1..],
        _ => {}
    }
    while rest.first().map(String::as_str) == Some("super") {
        base.pop();
        rest = &rest[1..];
    }
    base.extend(rest.iter().filter(|s| *s != "self").cloned());
    base
}

struct Files {
    /// Module path → the code of its file (test modules cut).
    code: BTreeMap<Vec<String>, String>,
    /// Module path → whether it is a directory module (`mod.rs`).
    dir: BTreeMap<Vec<String>, bool>,
}

fn files() -> Files {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut list = Vec::new();
    sources(&src, &mut list);
    let mut f = Files {
        code: BTreeMap::new(),
        dir: BTreeMap::new(),
    };
    for p in list {
        let m = module_path(&src, &p);
        if m.len() == 1 && (m[0] == "lib" || m[0] == "main") {
            continue;
        }
        let text = std::fs::read_to_string(&p).unwrap();
        f.dir
            .insert(m.clone(), p.file_name().is_some_and(|n| n == "mod.rs"));
        f.code.insert(m, code(&text));
    }
    f
}

/// Names a directory module re-exports from its children: name → child.
fn reexports(code: &str, at: &[String]) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for line in code.lines() {
        let Some(u) = line.trim().strip_prefix("pub use ") else {
            continue;
        };
        let u = u.trim_end_matches(';');
        let u = u.strip_prefix("self::").unwrap_or(u);
        let full = format!("self::{u}");
        for p in paths(&full) {
            let p = resolve(&p, at);
            if p.len() >= at.len() + 2 && p[..at.len()] == *at {
                out.insert(p.last().unwrap().clone(), p[at.len()].clone());
            }
        }
    }
    out
}

/// Edges between files: `from` names an item of `to`. A file and its own ancestors or
/// descendants are not edges (a parent declares its children and they may use its items).
fn file_graph(f: &Files) -> BTreeMap<Vec<String>, BTreeSet<Vec<String>>> {
    let exports: BTreeMap<Vec<String>, BTreeMap<String, String>> = f
        .code
        .iter()
        .filter(|(m, _)| f.dir[*m])
        .map(|(m, c)| (m.clone(), reexports(c, m)))
        .collect();
    let mut g: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for (m, c) in &f.code {
        let deps = g.entry(m.clone()).or_default();
        for p in paths(c) {
            let abs = resolve(&p, m);
            // The longest prefix that is a file, then through a re-export to the child.
            let Some(k) = (1..=abs.len())
                .rev()
                .find(|&k| f.code.contains_key(&abs[..k]))
            else {
                continue;
            };
            let mut target = abs[..k].to_vec();
            if let (Some(ex), Some(next)) = (exports.get(&target), abs.get(k)) {
                if let Some(child) = ex.get(next) {
                    target.push(child.clone());
                }
            }
            let related = target.starts_with(m) || m.starts_with(&target);
            if !related {
                deps.insert(target);
            }
        }
    }
    g
}

/// Pairs of files inside one top-level module that reach each other.
fn file_cycles(g: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Vec<String> {
    let reach = |from: &Vec<String>| -> BTreeSet<Vec<String>> {
        let mut seen = BTreeSet::new();
        let mut todo = vec![from.clone()];
        while let Some(m) = todo.pop() {
            for d in g.get(&m).into_iter().flatten() {
                if d.first() == from.first() && seen.insert(d.clone()) {
                    todo.push(d.clone());
                }
            }
        }
        seen
    };
    g.keys()
        .filter(|m| reach(m).contains(*m))
        .map(|m| m.join("::"))
        .collect()
}

#[test]
fn no_file_imports_a_sibling_that_imports_it_back() {
    let f = files();
    let g = file_graph(&f);
    let app_view = vec!["app".to_string(), "view".to_string()];
    assert!(g.contains_key(&app_view), "the reader found no app/view.rs");
    let cycles = file_cycles(&g);
    let show: Vec<String> = cycles
        .iter()
        .map(|m| {
            let key: Vec<String> = m.split("::").map(String::from).collect();
            let deps: Vec<String> = g[&key].iter().map(|d| d.join("::")).collect();
            format!("{m} → {deps:?}")
        })
        .collect();
    assert!(
        cycles.is_empty(),
        "files on an import cycle:\n{}",
        show.join("\n")
    );
}

#[test]
fn the_file_reader_resolves_relative_paths_and_reexports() {
    let v = |s: &[&str]| s.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let p = paths(
        "use super::{view::{self, View}, Thing};\nlet a = crate::app::panels::x();\nfoo::super::no",
    );
    assert_eq!(
        p,
        [
            v(&["super", "view"]),
            v(&["super", "Thing"]),
            v(&["crate", "app", "panels", "x"]),
        ]
    );
    assert_eq!(
        resolve(&p[0], &v(&["app", "inspector"])),
        v(&["app", "view"])
    );
    assert_eq!(
        resolve(&v(&["super", "super", "a"]), &v(&["x", "y", "z"])),
        v(&["x", "a"])
    );
    let ex = reexports(
        "pub use view::{View, Kind};\npub use self::panels::Table;",
        &v(&["app"]),
    );
    assert_eq!(ex.get("Kind").map(String::as_str), Some("view"));
    assert_eq!(ex.get("Table").map(String::as_str), Some("panels"));
    // A planted two-way import between siblings, one through the parent's re-export.
    let mut f = Files {
        code: BTreeMap::new(),
        dir: BTreeMap::new(),
    };
    for (m, c, d) in [
        (v(&["a"]), "mod b;\nmod c;\npub use c::Thing;", true),
        (v(&["a", "b"]), "use super::Thing;", false),
        (v(&["a", "c"]), "use crate::a::b::f;", false),
        (v(&["z"]), "use crate::a::Thing;", false),
    ] {
        f.code.insert(m.clone(), c.to_string());
        f.dir.insert(m, d);
    }
    let g = file_graph(&f);
    assert!(g[&v(&["a", "b"])].contains(&v(&["a", "c"])), "{g:?}");
    assert_eq!(file_cycles(&g), ["a::b", "a::c"]);
}

/// The module table of docs/ARCHITECTURE.md ("| module | what it holds | imports |"): every
/// row's imports column is exactly the top-level modules its modules import (the code's `crate::`
/// paths, as [`graph`] reads them), so the table cannot drift from the code.
#[test]
fn the_architecture_table_lists_each_modules_imports() {
    let g = graph();
    let doc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/ARCHITECTURE.md"))
            .unwrap();
    let start = doc
        .find("| module | what it holds | imports |")
        .expect("the module table");
    let mut seen = BTreeSet::new();
    let mut wrong = Vec::new();
    for line in doc[start..].lines().skip(2) {
        if !line.starts_with('|') {
            break;
        }
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        let (names, imports) = (cells[0], cells[cells.len() - 1]);
        let mods: Vec<String> = names
            .split('`')
            .skip(1)
            .step_by(2)
            .map(String::from)
            .collect();
        let own: BTreeSet<&String> = mods.iter().collect();
        let want: BTreeSet<String> = mods
            .iter()
            .flat_map(|m| g.get(m).cloned().unwrap_or_default())
            .filter(|d| !own.contains(d))
            .collect();
        let listed: BTreeSet<String> = imports
            .split(',')
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty() && s != "—")
            .collect();
        if listed != want {
            let want: Vec<String> = want.into_iter().collect();
            let want = if want.is_empty() {
                "—".to_string()
            } else {
                want.join(", ")
            };
            wrong.push(format!("{names}: the code imports {want}"));
        }
        seen.extend(mods);
    }
    let missing: Vec<&String> = g.keys().filter(|m| !seen.contains(*m)).collect();
    assert!(
        wrong.is_empty() && missing.is_empty(),
        "docs/ARCHITECTURE.md's module table is out of date:\n{}\nmodules not in it: {missing:?}",
        wrong.join("\n")
    );
}
