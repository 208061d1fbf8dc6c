//! The module graph of a crate's sources, for the architecture tests: every
//! `crate::<module>` reference (in `use` statements and in paths) is an edge from the file's
//! module to that module. A file's module is its path under `src` (`lib.rs` is the crate
//! root, `a/mod.rs` and `a.rs` are `a`, `a/b.rs` is `a::b`); a path names the longest module
//! it starts with, and a crate-root name resolves through the `pub use` re-exports of
//! `lib.rs` (`crate::Error` is `error`). Comments (doc comments included) and string
//! literals are not code and are skipped; so is `src/bin/`, whose files are crates of their
//! own.
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The module name of the crate root.
pub const ROOT: &str = "crate";

/// The modules of the crate whose sources are in `src`, each with its text.
pub fn crate_files(src: &Path) -> BTreeMap<String, String> {
    rust_files(src)
        .into_iter()
        .map(|path| {
            let text = std::fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
            (module_of(src, &path), text)
        })
        .collect()
}

/// Every `.rs` file under `dir`, except those of `src/bin/`.
pub fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("read {}: {e}", dir.display()))
        .map(|entry| entry.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            if !(path.file_name().is_some_and(|n| n == "bin") && dir.ends_with("src")) {
                files.extend(rust_files(&path));
            }
        } else if path.extension().is_some_and(|e| e == "rs") {
            files.push(path);
        }
    }
    files
}

/// The module of the file at `path` (see the module docs).
pub fn module_of(src: &Path, path: &Path) -> String {
    let relative = path.strip_prefix(src).unwrap().with_extension("");
    let mut parts: Vec<String> = relative
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod") || parts == ["lib"] {
        parts.pop();
    }
    if parts.is_empty() {
        ROOT.to_string()
    } else {
        parts.join("::")
    }
}

/// The edges between the modules of `files` (module → text), self-references left out.
pub fn module_graph(files: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    // Root names re-exported by `pub use <module>::…` in the crate root.
    let mut reexports = BTreeMap::new();
    if let Some(root) = files.get(ROOT) {
        let tokens = tokenize(root);
        for i in 0..tokens.len() {
            if tokens[i..].starts_with(&[Tok::ident("pub"), Tok::ident("use")]) {
                let mut leaves = Vec::new();
                use_tree(&tokens, &mut (i + 2), &[], &mut leaves);
                for (path, alias) in leaves {
                    if let Some(name) = alias.or_else(|| path.last().cloned()) {
                        reexports.insert(name, path);
                    }
                }
            }
        }
    }
    let mut graph = BTreeMap::new();
    for (module, text) in files {
        let targets: &mut BTreeSet<String> = graph.entry(module.clone()).or_default();
        let tokens = tokenize(text);
        for i in 0..tokens.len() {
            let after_crate = tokens[i] == Tok::ident("crate")
                && tokens.get(i + 1) == Some(&Tok::PathSep)
                && !(i > 0 && tokens[i - 1] == Tok::Punct('$'));
            if !after_crate {
                continue;
            }
            let mut leaves = Vec::new();
            use_tree(&tokens, &mut (i + 2), &[], &mut leaves);
            for (path, _) in leaves {
                let target = longest_module(files, &path)
                    .or_else(|| {
                        let reexport = reexports.get(path.first()?)?;
                        longest_module(files, reexport)
                    })
                    .unwrap_or_else(|| ROOT.to_string());
                if target != *module {
                    targets.insert(target);
                }
            }
        }
    }
    graph
}

/// The longest start of `path` that is a module of `files`.
fn longest_module(files: &BTreeMap<String, String>, path: &[String]) -> Option<String> {
    (1..=path.len())
        .rev()
        .map(|n| path[..n].join("::"))
        .find(|m| files.contains_key(m))
}

/// Reads the path or use tree at `tokens[*at]` (after `crate::`), pushing each leaf's full
/// path (with `self` dropped) and its `as` alias, if any.
fn use_tree(
    tokens: &[Tok],
    at: &mut usize,
    prefix: &[String],
    leaves: &mut Vec<(Vec<String>, Option<String>)>,
) {
    let mut path = prefix.to_vec();
    loop {
        match tokens.get(*at) {
            Some(Tok::Ident(name)) => {
                *at += 1;
                if name != "self" {
                    path.push(name.clone());
                }
                if tokens.get(*at) == Some(&Tok::PathSep) {
                    *at += 1;
                    continue;
                }
                let mut alias = None;
                if tokens.get(*at) == Some(&Tok::ident("as"))
                    && let Some(Tok::Ident(a)) = tokens.get(*at + 1)
                {
                    alias = Some(a.clone());
                    *at += 2;
                }
                leaves.push((path, alias));
                return;
            }
            Some(Tok::Punct('{')) => {
                *at += 1;
                while !matches!(tokens.get(*at), None | Some(Tok::Punct('}'))) {
                    use_tree(tokens, at, &path, leaves);
                    if tokens.get(*at) == Some(&Tok::Punct(',')) {
                        *at += 1;
                    } else if tokens.get(*at) != Some(&Tok::Punct('}')) {
                        // Not a use tree after all; stop rather than loop.
                        return;
                    }
                }
                *at += 1;
                return;
            }
            // `*`, turbofish `<`, or the end: the path so far.
            _ => {
                leaves.push((path, None));
                return;
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Tok {
    /// An identifier or keyword.
    Ident(String),
    /// `::`.
    PathSep,
    /// Any other punctuation character.
    Punct(char),
}

impl Tok {
    /// The identifier `s`.
    pub fn ident(s: &str) -> Self {
        Tok::Ident(s.to_string())
    }
}

/// The identifiers, `::` and punctuation of Rust source; comments, string, char and
/// numeric literals are dropped, lifetimes are a bare `'`.
pub fn tokenize(text: &str) -> Vec<Tok> {
    let c: Vec<char> = text.chars().collect();
    let ident_char = |ch: char| ch.is_alphanumeric() || ch == '_';
    let mut tokens = Vec::new();
    let mut i = 0;
    while i < c.len() {
        let next = c.get(i + 1).copied();
        match c[i] {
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
                        i += 1;
                    }
                }
            }
            '"' => i = skip_string(&c, i + 1, 0),
            '\'' => {
                if next == Some('\\') {
                    i += 2;
                    while i < c.len() && c[i] != '\'' {
                        i += 1;
                    }
                    i += 1;
                } else if c.get(i + 2) == Some(&'\'') {
                    i += 3;
                } else {
                    tokens.push(Tok::Punct('\''));
                    i += 1;
                }
            }
            ':' if next == Some(':') => {
                tokens.push(Tok::PathSep);
                i += 2;
            }
            ch if ch.is_ascii_digit() => {
                while i < c.len() && (ident_char(c[i]) || c[i] == '.') {
                    i += 1;
                }
            }
            ch if ident_char(ch) => {
                let start = i;
                while i < c.len() && ident_char(c[i]) {
                    i += 1;
                }
                let word: String = c[start..i].iter().collect();
                let hashes = c[i..].iter().take_while(|&&h| h == '#').count();
                if matches!(word.as_str(), "r" | "br" | "cr") && c.get(i + hashes) == Some(&'"') {
                    i = skip_string(&c, i + hashes + 1, hashes);
                } else if word == "r" && hashes == 1 && c.get(i + 1).is_some_and(|&n| ident_char(n))
                {
                    // A raw identifier `r#name`.
                    let start = i + 1;
                    i = start;
                    while i < c.len() && ident_char(c[i]) {
                        i += 1;
                    }
                    tokens.push(Tok::Ident(c[start..i].iter().collect()));
                } else {
                    tokens.push(Tok::Ident(word));
                }
            }
            ch if ch.is_whitespace() => i += 1,
            ch => {
                tokens.push(Tok::Punct(ch));
                i += 1;
            }
        }
    }
    tokens
}

/// The index after a string literal whose contents start at `i`: a plain one (`hashes` 0,
/// with escapes) or a raw one closed by `"` and `hashes` `#`s.
fn skip_string(c: &[char], mut i: usize, hashes: usize) -> usize {
    while i < c.len() {
        if hashes == 0 && c[i] == '\\' {
            i += 2;
        } else if c[i] == '"'
            && c[i + 1..]
                .iter()
                .take(hashes)
                .filter(|&&h| h == '#')
                .count()
                == hashes
        {
            return i + 1 + hashes;
        } else {
            i += 1;
        }
    }
    i
}

/// A circle in `graph`, as the modules along it with the first repeated at the end.
pub fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit<'g>(
        node: &'g str,
        graph: &'g BTreeMap<String, BTreeSet<String>>,
        done: &mut BTreeSet<&'g str>,
        stack: &mut Vec<&'g str>,
    ) -> Option<Vec<String>> {
        if let Some(start) = stack.iter().position(|&n| n == node) {
            let mut cycle: Vec<String> = stack[start..].iter().map(|n| n.to_string()).collect();
            cycle.push(node.to_string());
            return Some(cycle);
        }
        if !done.insert(node) {
            return None;
        }
        stack.push(node);
        for next in graph.get(node).into_iter().flatten() {
            if let Some(cycle) = visit(next, graph, done, stack) {
                return Some(cycle);
            }
        }
        stack.pop();
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|node| visit(node, graph, &mut done, &mut Vec::new()))
}
