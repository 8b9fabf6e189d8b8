//! The shape of the library (docs/ARCHITECTURE.md): no top-level module imports one that
//! imports it back, directly or through others. Read from the sources: every `crate::name`
//! path outside `#[cfg(test)] mod tests` blocks — in code and in doc links alike (a doc that
//! points up the flow is a dependency too, and `../shared/tools/modcycles.py` counts it) — is
//! an edge from the file's top-level module to `name`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// A file without its unit-test module.
fn code(text: &str) -> String {
    match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => text[..i].to_string(),
        None => text.to_string(),
    }
}

/// The first path segment of every item a `crate::` path names, braces expanded one level.
fn targets(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        if let Some(inner) = rest.strip_prefix('{') {
            let mut depth = 1;
            let mut item = String::new();
            let mut items = Vec::new();
            for c in inner.chars() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    _ => {}
                }
                if depth == 0 {
                    break;
                }
                if depth == 1 && c == ',' {
                    items.push(std::mem::take(&mut item));
                } else {
                    item.push(c);
                }
            }
            items.push(item);
            for it in items {
                let name: String = it
                    .trim()
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                out.push(name);
            }
        } else {
            out.push(
                rest.chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect(),
            );
        }
    }
    out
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
        "use crate::{expand::{self, X}, guide};\n//! [`crate::app`]\nlet x = crate::scene::f();\n#[cfg(test)]\nmod tests { use crate::cli; }",
    ));
    assert_eq!(t, ["expand", "guide", "app", "scene"]);
    let mut g = BTreeMap::new();
    g.insert("a".to_string(), BTreeSet::from(["b".to_string()]));
    g.insert("b".to_string(), BTreeSet::from(["a".to_string()]));
    assert!(reachable(&g, "a").contains("a"));
}
