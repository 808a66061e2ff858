//! The floor table of `src/` (the module map of `lib.rs`): every top-level module of the crate
//! lives on one floor, and its code may name (`crate::…`, or `super::…` reaching the crate
//! root) only modules on lower floors. Test code (`#[cfg(test)]` items and the files they
//! declare) may also name the few modules [`TEST_ALSO`] lists. `lib.rs` itself is not checked.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Floors, ground first: a module imports only from the floors below its own.
const FLOORS: &[(&str, &[&str])] = &[
    ("ground", &["error", "fixture", "proto", "rng"]),
    ("schema", &["scenario"]),
    ("rules and shapes", &["geometry", "submission"]),
    ("bytes and observations", &["io", "noise"]),
    ("maps and scores", &["map", "metrics"]),
    ("tokens", &["tokenizer"]),
    ("policies", &["policy"]),
    ("engines and pipelines", &["data", "rollout"]),
    ("benchmarks", &["whatif"]),
];

/// What test code of a module may import beyond its floor: policy tests roll out through
/// `rollout`.
const TEST_ALSO: &[(&str, &[&str])] = &[("policy", &["rollout"])];

fn floor_of(module: &str) -> Option<usize> {
    FLOORS.iter().position(|(_, ms)| ms.contains(&module))
}

/// What `module` may import, for the failure message.
fn allowed(module: &str) -> String {
    let f = floor_of(module).unwrap_or(0);
    let below: Vec<&str> = FLOORS[..f]
        .iter()
        .flat_map(|(_, ms)| ms.iter().copied())
        .collect();
    if below.is_empty() {
        "nothing".into()
    } else {
        below.join(", ")
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    /// `::`
    Path,
    Open,
    Close,
    Semi,
    Comma,
    Other(char),
}

/// Tokens with their 1-based line; comments, strings and char literals dropped.
fn lex(src: &str) -> Vec<(Tok, usize)> {
    let c: Vec<char> = src.chars().collect();
    let (mut i, mut line, mut out) = (0, 1, Vec::new());
    // skips to just past the closing quote of a (raw, with `hashes`) string opened at `i`
    let skip_string = |mut i: usize, hashes: usize, raw: bool, line: &mut usize| -> usize {
        i += 1;
        while i < c.len() {
            match c[i] {
                '\n' => *line += 1,
                '\\' if !raw => i += 1,
                '"' if c[i + 1..]
                    .iter()
                    .take(hashes)
                    .filter(|&&h| h == '#')
                    .count()
                    == hashes =>
                {
                    return i + 1 + hashes;
                }
                _ => {}
            }
            i += 1;
        }
        i
    };
    while i < c.len() {
        let ch = c[i];
        let next = c.get(i + 1).copied();
        match ch {
            '\n' => {
                line += 1;
                i += 1;
            }
            _ if ch.is_whitespace() => i += 1,
            '/' if next == Some('/') => {
                while i < c.len() && c[i] != '\n' {
                    i += 1;
                }
            }
            '/' if next == Some('*') => {
                let mut depth = 0;
                while i < c.len() {
                    if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                        depth += 1;
                        i += 2;
                    } else if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                        depth -= 1;
                        i += 2;
                        if depth == 0 {
                            break;
                        }
                    } else {
                        if c[i] == '\n' {
                            line += 1;
                        }
                        i += 1;
                    }
                }
            }
            '"' => i = skip_string(i, 0, false, &mut line),
            '\'' => {
                // a char literal ('x', '\n', '\u{..}') or a lifetime ('a)
                if next == Some('\\') {
                    i += 2;
                    while i < c.len() && c[i] != '\'' {
                        i += 1;
                    }
                    i += 1;
                } else if c.get(i + 2) == Some(&'\'') {
                    i += 3;
                } else {
                    i += 1;
                }
            }
            _ if ch.is_alphabetic() || ch == '_' => {
                let start = i;
                while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                    i += 1;
                }
                let word: String = c[start..i].iter().collect();
                let raw = matches!(word.as_str(), "r" | "br" | "cr");
                if raw && matches!(c.get(i), Some('"') | Some('#')) {
                    let hashes = c[i..].iter().take_while(|&&h| h == '#').count();
                    if c.get(i + hashes) == Some(&'"') {
                        i = skip_string(i + hashes, hashes, true, &mut line);
                        continue;
                    }
                }
                if matches!(word.as_str(), "b" | "c") && c.get(i) == Some(&'"') {
                    i = skip_string(i, 0, false, &mut line);
                    continue;
                }
                out.push((Tok::Ident(word), line));
            }
            _ if ch.is_ascii_digit() => {
                while i < c.len()
                    && (c[i].is_alphanumeric()
                        || c[i] == '_'
                        || (c[i] == '.' && c.get(i + 1).is_some_and(|d| d.is_ascii_digit())))
                {
                    i += 1;
                }
            }
            ':' if next == Some(':') => {
                out.push((Tok::Path, line));
                i += 2;
            }
            _ => {
                out.push((
                    match ch {
                        '{' => Tok::Open,
                        '}' => Tok::Close,
                        ';' => Tok::Semi,
                        ',' => Tok::Comma,
                        _ => Tok::Other(ch),
                    },
                    line,
                ));
                i += 1;
            }
        }
    }
    out
}

/// One path out of a module: the first segment after `crate::` (or after `super::`s that reach
/// the crate root), each name of a `crate::{…}` group apart.
#[derive(Debug, Clone, PartialEq)]
struct Import {
    line: usize,
    name: String,
    test: bool,
}

/// The first names of a path tree starting at `toks[j]`: `a` or `{a::b, c, self}`.
fn heads(toks: &[(Tok, usize)], j: usize) -> Vec<String> {
    match toks.get(j) {
        Some((Tok::Ident(n), _)) => vec![n.clone()],
        Some((Tok::Open, _)) => {
            let (mut out, mut depth, mut first) = (Vec::new(), 0, true);
            for (t, _) in &toks[j..] {
                match t {
                    Tok::Open => depth += 1,
                    Tok::Close => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    Tok::Comma if depth == 1 => first = true,
                    Tok::Ident(n) if depth == 1 && first => {
                        out.push(n.clone());
                        first = false;
                    }
                    _ if depth == 1 => first = false,
                    _ => {}
                }
            }
            out
        }
        _ => Vec::new(),
    }
}

/// What `src` (the file of module path `module`) imports from the crate root, and the
/// `#[cfg(test)] mod x;` children it declares.
fn scan(src: &str, module: &[String]) -> (Vec<Import>, Vec<String>) {
    let toks = lex(src);
    let ident = |k: usize, w: &str| matches!(toks.get(k), Some((Tok::Ident(n), _)) if n == w);
    let is = |k: usize, t: Tok| toks.get(k).is_some_and(|(x, _)| *x == t);
    // open braces: (inline module name, whether test code)
    let mut scopes: Vec<(Option<String>, bool)> = Vec::new();
    let (mut pending_test, mut pending_mod) = (false, None::<String>);
    let (mut imports, mut test_children) = (Vec::new(), Vec::new());
    let mut i = 0;
    while i < toks.len() {
        let in_test = pending_test || scopes.last().is_some_and(|s| s.1);
        let (tok, line) = &toks[i];
        match tok {
            Tok::Other('#')
                if is(i + 1, Tok::Other('['))
                    && ident(i + 2, "cfg")
                    && is(i + 3, Tok::Other('('))
                    && ident(i + 4, "test")
                    && is(i + 5, Tok::Other(')')) =>
            {
                pending_test = true;
                i += 6;
                continue;
            }
            Tok::Ident(w) if w == "mod" => {
                if let Some((Tok::Ident(name), _)) = toks.get(i + 1) {
                    if is(i + 2, Tok::Semi) && in_test {
                        test_children.push(name.clone());
                    }
                    pending_mod = Some(name.clone());
                    i += 2;
                    continue;
                }
            }
            Tok::Open => {
                scopes.push((pending_mod.take(), in_test));
                pending_test = false;
            }
            Tok::Close => {
                scopes.pop();
            }
            Tok::Semi => {
                pending_test = false;
                pending_mod = None;
            }
            // `$crate::` in a macro is no import
            Tok::Ident(w)
                if w == "crate"
                    && is(i + 1, Tok::Path)
                    && !(i > 0 && toks[i - 1].0 == Tok::Other('$')) =>
            {
                for name in heads(&toks, i + 2) {
                    imports.push(Import {
                        line: *line,
                        name,
                        test: in_test,
                    });
                }
            }
            Tok::Ident(w) if w == "super" && !(i > 0 && toks[i - 1].0 == Tok::Path) => {
                let mut j = i;
                let mut ups = 0;
                while ident(j, "super") && is(j + 1, Tok::Path) {
                    ups += 1;
                    j += 2;
                }
                let depth = module.len() + scopes.iter().filter(|s| s.0.is_some()).count();
                if ups >= depth {
                    for name in heads(&toks, j) {
                        imports.push(Import {
                            line: *line,
                            name,
                            test: in_test,
                        });
                    }
                }
                i = j.max(i + 1);
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    (imports, test_children)
}

fn rust_files(path: &Path, out: &mut Vec<PathBuf>) {
    if path.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for p in entries {
            rust_files(&p, out);
        }
    } else if path.extension().is_some_and(|e| e == "rs") {
        out.push(path.to_path_buf());
    }
}

/// Module path of a file under `src/`: `data/i24/mod.rs` → `[data, i24]`.
fn module_path(rel: &Path) -> Vec<String> {
    let mut m: Vec<String> = rel
        .iter()
        .map(|c| c.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if m.last().is_some_and(|l| l == "mod" || l == "lib") {
        m.pop();
    }
    m
}

/// Names `lib.rs` re-exports at the crate root (`pub use a::{B, C}`), with their module.
fn root_aliases(lib: &str) -> BTreeMap<String, String> {
    let toks = lex(lib);
    let mut out = BTreeMap::new();
    for k in 0..toks.len() {
        let pub_use = matches!((&toks[k].0, toks.get(k + 1).map(|t| &t.0)),
            (Tok::Ident(a), Some(Tok::Ident(b))) if a == "pub" && b == "use");
        if let (true, Some((Tok::Ident(m), _))) = (pub_use, toks.get(k + 2)) {
            let mut j = k + 3;
            // the last segment or group of `m::x::{…}`
            while toks.get(j).is_some_and(|t| t.0 == Tok::Path)
                && matches!(toks.get(j + 1), Some((Tok::Ident(_), _)))
                && toks.get(j + 2).is_some_and(|t| t.0 == Tok::Path)
            {
                j += 2;
            }
            for n in heads(&toks, j + 1) {
                out.insert(n, m.clone());
            }
        }
    }
    out
}

/// One scanned file: path under `src/`, module path, text, imports, test children.
type Scanned = (PathBuf, Vec<String>, String, Vec<Import>, Vec<String>);

/// Every rule broken under `src`, one line each.
fn violations(src: &Path) -> Vec<String> {
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    let aliases = root_aliases(&lib);
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let scanned: Vec<Scanned> = files
        .iter()
        .map(|f| {
            let rel = f.strip_prefix(src).unwrap().to_path_buf();
            let module = module_path(&rel);
            let text = std::fs::read_to_string(f).unwrap();
            let (imports, children) = scan(&text, &module);
            (rel, module, text, imports, children)
        })
        .collect();
    let test_modules: Vec<Vec<String>> = scanned
        .iter()
        .flat_map(|(_, m, _, _, ch)| {
            ch.iter().map(move |c| {
                let mut p = m.clone();
                p.push(c.clone());
                p
            })
        })
        .collect();
    let mut found = Vec::new();
    for (rel, module, text, imports, _) in &scanned {
        let Some(own) = module.first() else {
            continue; // lib.rs
        };
        let Some(own_floor) = floor_of(own) else {
            found.push(format!(
                "{}: module `{own}` is not in the floor table",
                rel.display()
            ));
            continue;
        };
        let test_file = test_modules.iter().any(|t| module.starts_with(t));
        for imp in imports {
            let target = aliases.get(&imp.name).unwrap_or(&imp.name);
            let test = imp.test || test_file;
            let test_also = TEST_ALSO
                .iter()
                .any(|(m, extra)| m == own && extra.contains(&target.as_str()));
            if target == own || imp.name == "self" || (test && test_also) {
                continue;
            }
            let what = if test { "test code of " } else { "" };
            let code = text.lines().nth(imp.line - 1).unwrap_or("").trim();
            match floor_of(target) {
                None => found.push(format!(
                    "{}:{}: `{code}` names `crate::{}`, which is neither a module of the floor \
                     table nor a root re-export of lib.rs",
                    rel.display(),
                    imp.line,
                    imp.name
                )),
                Some(f) if f >= own_floor => found.push(format!(
                    "{}:{}: `{code}`: {what}{own} (floor {own_floor}, {}) may not import \
                     {target} (floor {f}, {}); it may import {}",
                    rel.display(),
                    imp.line,
                    FLOORS[own_floor].0,
                    FLOORS[f].0,
                    allowed(own)
                )),
                Some(_) => {}
            }
        }
    }
    found
}

fn src_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

#[test]
fn every_module_imports_only_from_the_floors_below_it() {
    let found = violations(&src_dir());
    assert!(
        found.is_empty(),
        "imports against the floor table (tests/layering.rs):\n{}",
        found.join("\n")
    );
}

#[test]
fn the_floor_table_lists_every_module_once() {
    let src = src_dir();
    let mut on_disk = BTreeSet::new();
    for e in std::fs::read_dir(&src).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_stem().unwrap().to_string_lossy().to_string();
        if name != "lib" && (p.is_dir() || p.extension().is_some_and(|x| x == "rs")) {
            on_disk.insert(name);
        }
    }
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    let toks = lex(&lib);
    let declared: BTreeSet<String> = toks
        .windows(3)
        .filter_map(|w| match w {
            [(Tok::Ident(a), _), (Tok::Ident(b), _), (Tok::Ident(m), _)]
                if a == "pub" && b == "mod" =>
            {
                Some(m.clone())
            }
            _ => None,
        })
        .collect();
    let mut table = BTreeSet::new();
    for (_, ms) in FLOORS {
        for m in *ms {
            assert!(table.insert(m.to_string()), "{m} is on two floors");
        }
    }
    assert_eq!(table, on_disk, "floor table against the files of src/");
    assert_eq!(table, declared, "floor table against lib.rs's `pub mod`s");
}

fn names(src: &str, module: &[&str]) -> Vec<(String, bool)> {
    let module: Vec<String> = module.iter().map(|s| s.to_string()).collect();
    scan(src, &module)
        .0
        .into_iter()
        .map(|i| (i.name, i.test))
        .collect()
}

#[test]
fn the_scanner_sees_the_paths_it_looks_for() {
    let prod = |n: &str| (n.to_string(), false);
    assert_eq!(names("use crate::data::RawTrack;", &["io"]), [prod("data")]);
    assert_eq!(
        names("x: crate::metrics::SubmissionErrors,", &["io"]),
        [prod("metrics")]
    );
    assert_eq!(
        names("use crate::{data::{a, b}, io, self};", &["io"]),
        [prod("data"), prod("io"), prod("self")]
    );
    // comments, doc links, strings and char literals are no paths
    let quiet = "use crate::scenario::Track; // not crate::data\n/// [`crate::map`]\n\
                 /* crate::map /* nested */ crate::map */ let s = \"crate::map\"; \
                 let r = r#\"crate::map\"#; let c = '{'; fn f<'a>(x: &'a u8) {}";
    assert_eq!(names(quiet, &["io"]), [prod("scenario")]);
    // `super` reaches the root from `io/i24/mod.rs` in two steps, not from an inline module
    assert_eq!(
        names("use super::super::map::X;", &["io", "i24"]),
        [prod("map")]
    );
    assert_eq!(names("use super::Counting;", &["io", "i24"]), []);
    assert_eq!(
        names("mod inner { use super::super::X; }", &["io", "i24"]),
        []
    );
    assert_eq!(
        names("mod a { use super::super::map; }", &["io"]),
        [prod("map")]
    );
    // test code is marked: a cfg(test) block, item, or declared file
    let src = "#[cfg(test)]\nmod tests {\n use crate::rollout::x;\n}\nuse crate::map::y;\n\
               #[cfg(test)]\nuse crate::data::z;\n#[cfg(test)]\nmod more;\nmod prod;\n";
    let module = ["policy".to_string()];
    let (imports, children) = scan(src, &module);
    let got: Vec<(&str, bool, usize)> = imports
        .iter()
        .map(|i| (i.name.as_str(), i.test, i.line))
        .collect();
    assert_eq!(
        got,
        [("rollout", true, 3), ("map", false, 5), ("data", true, 7)]
    );
    assert_eq!(children, ["more"]);
}

#[test]
fn lib_rs_re_exports_are_traced_to_their_modules() {
    let a =
        root_aliases("pub use error::{Error, Result};\npub use scenario::map_features::{Lane};\n");
    assert_eq!(a.get("Error").map(String::as_str), Some("error"));
    assert_eq!(a.get("Lane").map(String::as_str), Some("scenario"));
}

#[test]
fn a_bad_import_fails_naming_file_import_and_rule() {
    let dir = std::env::temp_dir().join(format!("stopgo-layering-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("io")).unwrap();
    std::fs::create_dir_all(dir.join("policy")).unwrap();
    let lib: String = FLOORS
        .iter()
        .flat_map(|(_, ms)| ms.iter().map(|m| format!("pub mod {m};\n")))
        .collect();
    std::fs::write(dir.join("lib.rs"), lib).unwrap();
    std::fs::write(
        dir.join("io/mod.rs"),
        "use crate::scenario::Track;\nuse crate::map::lane_fit::fit_lanes;\n\
         #[cfg(test)]\nmod t { use crate::whatif::x; }\n",
    )
    .unwrap();
    // policy tests may roll out, policy code may not
    std::fs::write(
        dir.join("policy/mod.rs"),
        "#[cfg(test)]\nmod t { use crate::rollout::x; }\nuse crate::rollout::y;\n",
    )
    .unwrap();
    let found = violations(&dir);
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(found.len(), 3, "{found:?}");
    for (msg, parts) in found.iter().zip([
        &[
            "io/mod.rs:2: ",
            "`use crate::map::lane_fit::fit_lanes;`",
            ": io (floor 3, bytes and observations) may not import map (floor 4",
            "it may import error, fixture, proto, rng, scenario, geometry, submission",
        ][..],
        &[
            "io/mod.rs:4: ",
            "test code of io (floor 3",
            "may not import whatif (floor 8",
        ],
        &[
            "policy/mod.rs:3: ",
            ": policy (floor 6",
            "may not import rollout (floor 7",
        ],
    ]) {
        for part in parts {
            assert!(msg.contains(part), "{part:?} missing from {msg}");
        }
    }
}
