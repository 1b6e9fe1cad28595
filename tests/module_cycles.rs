//! No import cycle among the workspace's modules, read from the sources on
//! disk (no compiler help), so that a module added on any branch is checked
//! too.
//!
//! What it reads: the crates rooted at `src/lib.rs`, `sim-backend/src/lib.rs`
//! and `firmware-protocol/src/lib.rs`. The module tree comes from the `mod
//! NAME;` declarations, starting at each root (`NAME.rs` or `NAME/mod.rs`
//! next to a `lib.rs`/`mod.rs`, under `FILE/` for any other `FILE.rs`);
//! `src/main.rs` and the binary's other files are not part of the library and
//! sit above it. Test code is left out: `#[cfg(test)]` items (an inline `mod
//! tests { … }`, a `#[cfg(test)] mod tests;` file), and everything under
//! `tests/`. Comments, doc comments (intra-doc links included) and string
//! and char literals are stripped before the scan.
//!
//! Which paths count as edges: every path that starts with `crate::`,
//! `super::` (repeated) or `self::`, anywhere in the code, and every `use`
//! tree (braces and nesting expanded, `self` inside braces meaning the
//! prefix) whose first segment is `crate`, `super`, `self` or a child module
//! of the file's own module. A path is resolved to the module that defines
//! its item: it walks the module tree as far as the segments name modules,
//! then follows the `use` imports (named, aliased, and `*` globs) of the
//! module it stopped at, so `super::RunState` re-exported by a `mod.rs`
//! from `sequencer` resolves to `sequencer`.
//!
//! How a folder level is read: for every module with children, each child
//! (a file, or a sub-folder taken as one module seen from outside) is a
//! node; a file under child `a` that uses an item defined under child `b`
//! adds the edge `a → b`. The folder's own file (`mod.rs`, `lib.rs`) is the
//! folder's face, not a sibling: references from it, and to items it
//! defines itself, add no edge at that level. At each level, the nodes must
//! form no loop.
//!
//! How a loop is reported: one line per strongly connected set of siblings,
//! with the level (`crate::`, `crate::hardware::`, `sim_backend::`), the
//! modules in it and one cycle through them, each arrow with a file and the
//! path that makes it, e.g.
//! `crate::{a, b}: a → b (src/a.rs: crate::b::X) → a (src/b/mod.rs: crate::a::Y)`.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

/// One module of a crate: where it lives and what its file says.
struct Module {
    path: Vec<String>,
    /// Relative to the workspace root.
    file: PathBuf,
    children: BTreeSet<String>,
    /// `use` imports of the file: the name it binds → the absolute path.
    imports: BTreeMap<String, Vec<String>>,
    /// `use PREFIX::*` globs, as absolute paths of the prefix.
    globs: Vec<Vec<String>>,
    /// Names of the items the file defines at its top level.
    defs: BTreeSet<String>,
    /// Every absolute path the file's non-test code names.
    refs: Vec<Vec<String>>,
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    ColCol,
    Open(char),
    Close(char),
    Comma,
    Star,
    Semi,
    Hash,
    Dollar,
    Bang,
    Other,
}

/// Replace comments and string/char literals by spaces, keep the rest.
fn strip(src: &str) -> String {
    let c: Vec<char> = src.chars().collect();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    while i < c.len() {
        let ch = c[i];
        let next = c.get(i + 1).copied();
        if ch == '/' && next == Some('/') {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && next == Some('*') {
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
            out.push(' ');
        } else if ch == 'r'
            && (next == Some('"') || next == Some('#'))
            && !(i > 0 && (c[i - 1].is_alphanumeric() || c[i - 1] == '_'))
            && raw_string_start(&c, i + 1).is_some()
        {
            let (hashes, body) = raw_string_start(&c, i + 1).unwrap_or((0, i + 2));
            i = body;
            loop {
                if i >= c.len() {
                    break;
                }
                if c[i] == '"' && (0..hashes).all(|k| c.get(i + 1 + k) == Some(&'#')) {
                    i += 1 + hashes;
                    break;
                }
                i += 1;
            }
            out.push_str("\"\"");
        } else if ch == '"' {
            i += 1;
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    i += 1;
                }
                i += 1;
            }
            i += 1;
            out.push_str("\"\"");
        } else if ch == '\'' {
            // A char literal ('x', '\n', '\u{..}') or a lifetime ('a).
            if next == Some('\\') {
                i += 2;
                while i < c.len() && c[i] != '\'' {
                    i += 1;
                }
                i += 1;
                out.push_str("' '");
            } else if c.get(i + 2) == Some(&'\'') {
                i += 3;
                out.push_str("' '");
            } else {
                out.push(ch);
                i += 1;
            }
        } else {
            out.push(ch);
            i += 1;
        }
    }
    out
}

/// At `c[i]` (just after an `r`): `#…#"` or `"` opens a raw string; the
/// number of `#` and the index of its first character.
fn raw_string_start(c: &[char], mut i: usize) -> Option<(usize, usize)> {
    let mut hashes = 0;
    while c.get(i) == Some(&'#') {
        hashes += 1;
        i += 1;
    }
    (c.get(i) == Some(&'"')).then_some((hashes, i + 1))
}

fn tokenize(src: &str) -> Vec<Tok> {
    let c: Vec<char> = src.chars().collect();
    let mut toks = Vec::new();
    let mut i = 0;
    while i < c.len() {
        let ch = c[i];
        if ch.is_alphabetic() || ch == '_' {
            let start = i;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            let word: String = c[start..i].iter().collect();
            // A raw identifier `r#name`.
            if word == "r" && c.get(i) == Some(&'#') {
                i += 1;
                continue;
            }
            toks.push(Tok::Ident(word));
            continue;
        }
        if ch.is_ascii_digit() {
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_' || c[i] == '.') {
                if c[i] == '.' && c.get(i + 1) == Some(&'.') {
                    break;
                }
                i += 1;
            }
            toks.push(Tok::Other);
            continue;
        }
        i += 1;
        toks.push(match ch {
            ':' if c.get(i) == Some(&':') => {
                i += 1;
                Tok::ColCol
            }
            '{' | '(' | '[' => Tok::Open(ch),
            '}' | ')' | ']' => Tok::Close(ch),
            ',' => Tok::Comma,
            '*' => Tok::Star,
            ';' => Tok::Semi,
            '#' => Tok::Hash,
            '$' => Tok::Dollar,
            '!' => Tok::Bang,
            c if c.is_whitespace() => continue,
            _ => Tok::Other,
        });
    }
    toks
}

/// Index just past the bracket group opening at `toks[i]`.
fn skip_group(toks: &[Tok], mut i: usize) -> usize {
    let mut depth = 0usize;
    while i < toks.len() {
        match toks[i] {
            Tok::Open(_) => depth += 1,
            Tok::Close(_) => {
                depth = depth.saturating_sub(1);
                if depth == 0 {
                    return i + 1;
                }
            }
            _ => {}
        }
        i += 1;
    }
    i
}

/// Whether the attribute group at `toks[i]` (`#` `[`…`]`) is `cfg(test)`.
fn is_cfg_test(toks: &[Tok], i: usize, end: usize) -> bool {
    let inner: Vec<&Tok> = toks[i..end].iter().collect();
    inner.len() >= 6
        && inner[2] == &Tok::Ident("cfg".into())
        && inner[3] == &Tok::Open('(')
        && inner[4] == &Tok::Ident("test".into())
        && inner[5] == &Tok::Close(')')
}

/// Drop `#[cfg(test)]` items; return the remaining tokens and the names of
/// `#[cfg(test)] mod NAME;` files.
fn drop_test_items(toks: Vec<Tok>) -> (Vec<Tok>, BTreeSet<String>) {
    let mut out = Vec::with_capacity(toks.len());
    let mut test_mods = BTreeSet::new();
    let mut i = 0;
    while i < toks.len() {
        if toks[i] == Tok::Hash && toks.get(i + 1) == Some(&Tok::Open('[')) {
            let end = skip_group(&toks, i + 1);
            if is_cfg_test(&toks, i, end) {
                // Skip further attributes, then the item.
                let mut j = end;
                while toks.get(j) == Some(&Tok::Hash) && toks.get(j + 1) == Some(&Tok::Open('[')) {
                    j = skip_group(&toks, j + 1);
                }
                if let (Some(Tok::Ident(m)), Some(Tok::Ident(name)), Some(Tok::Semi)) =
                    (toks.get(j), toks.get(j + 1), toks.get(j + 2))
                    && m == "mod"
                {
                    test_mods.insert(name.clone());
                }
                while j < toks.len() {
                    match toks[j] {
                        Tok::Semi => {
                            j += 1;
                            break;
                        }
                        Tok::Open('{') => {
                            j = skip_group(&toks, j);
                            break;
                        }
                        Tok::Open(_) => j = skip_group(&toks, j),
                        _ => j += 1,
                    }
                }
                i = j;
                continue;
            }
        }
        out.push(toks[i].clone());
        i += 1;
    }
    (out, test_mods)
}

/// One leaf of a `use` tree: the full path, the name it binds (None for a
/// glob), whether it is a glob.
struct UseLeaf {
    path: Vec<String>,
    name: Option<String>,
}

/// Parse a use tree at `toks[*i]`, with `prefix` already read.
fn parse_use_tree(toks: &[Tok], i: &mut usize, prefix: Vec<String>, out: &mut Vec<UseLeaf>) {
    let mut path = prefix;
    loop {
        match toks.get(*i) {
            Some(Tok::ColCol) => *i += 1,
            Some(Tok::Ident(s)) => {
                path.push(s.clone());
                *i += 1;
                if toks.get(*i) == Some(&Tok::ColCol) {
                    *i += 1;
                    continue;
                }
                let mut name = s.clone();
                if let (Some(Tok::Ident(a)), Some(Tok::Ident(alias))) = (toks.get(*i), toks.get(*i + 1))
                    && a == "as"
                {
                    name = alias.clone();
                    *i += 2;
                }
                if name == "self" {
                    path.pop();
                    name = path.last().cloned().unwrap_or_default();
                }
                out.push(UseLeaf { path, name: Some(name) });
                return;
            }
            Some(Tok::Star) => {
                *i += 1;
                out.push(UseLeaf { path, name: None });
                return;
            }
            Some(Tok::Open('{')) => {
                *i += 1;
                loop {
                    match toks.get(*i) {
                        Some(Tok::Close('}')) => {
                            *i += 1;
                            return;
                        }
                        Some(Tok::Comma) => *i += 1,
                        None => return,
                        _ => {
                            let before = *i;
                            parse_use_tree(toks, i, path.clone(), out);
                            if *i == before {
                                *i += 1;
                            }
                        }
                    }
                }
            }
            _ => return,
        }
    }
}

/// Make a path absolute, seen from module `here`; None for an external crate.
fn absolute(here: &[String], path: &[String], children_of_here: &BTreeSet<String>) -> Option<Vec<String>> {
    let first = path.first()?;
    let mut base: Vec<String>;
    let mut rest = path;
    match first.as_str() {
        "crate" => {
            base = Vec::new();
            rest = &path[1..];
        }
        "self" => {
            base = here.to_vec();
            rest = &path[1..];
        }
        "super" => {
            base = here.to_vec();
            while rest.first().map(String::as_str) == Some("super") {
                base.pop();
                rest = &rest[1..];
            }
        }
        name if children_of_here.contains(name) => base = here.to_vec(),
        _ => return None,
    }
    base.extend(rest.iter().cloned());
    Some(base)
}

fn read_module(path: Vec<String>, file: PathBuf) -> (Module, Vec<String>) {
    let src = fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let (toks, test_mods) = drop_test_items(tokenize(&strip(&src)));
    // Child modules: `mod NAME;` (test files left out); inline `mod NAME {`
    // blocks are part of this file.
    let mut decls = Vec::new();
    let mut depth = 0usize;
    let mut defs = BTreeSet::new();
    for (k, t) in toks.iter().enumerate() {
        match t {
            Tok::Open(_) => depth += 1,
            Tok::Close(_) => depth = depth.saturating_sub(1),
            Tok::Ident(kw) if depth == 0 => {
                if let Some(Tok::Ident(name)) = toks.get(k + 1) {
                    let item = matches!(
                        kw.as_str(),
                        "struct" | "enum" | "fn" | "trait" | "type" | "const" | "static" | "union" | "mod"
                    );
                    if item {
                        defs.insert(name.clone());
                    }
                    if kw == "mod" && toks.get(k + 2) == Some(&Tok::Semi) && !test_mods.contains(name) {
                        decls.push(name.clone());
                    }
                }
                if kw == "macro_rules"
                    && toks.get(k + 1) == Some(&Tok::Bang)
                    && let Some(Tok::Ident(name)) = toks.get(k + 2)
                {
                    defs.insert(name.clone());
                }
            }
            _ => {}
        }
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let module = Module {
        path,
        file: file.strip_prefix(&root).map(Path::to_path_buf).unwrap_or(file),
        children: decls.iter().cloned().collect(),
        imports: BTreeMap::new(),
        globs: Vec::new(),
        defs,
        refs: Vec::new(),
    };
    let mut module = module;
    let mut uses = Vec::new();
    let mut paths = Vec::new();
    let mut k = 0;
    while k < toks.len() {
        match &toks[k] {
            Tok::Ident(u) if u == "use" => {
                let mut leaves = Vec::new();
                let mut j = k + 1;
                parse_use_tree(&toks, &mut j, Vec::new(), &mut leaves);
                uses.extend(leaves);
                k = j.max(k + 1);
            }
            Tok::Ident(first)
                if matches!(first.as_str(), "crate" | "super" | "self")
                    && toks.get(k + 1) == Some(&Tok::ColCol)
                    && !(k > 0 && toks[k - 1] == Tok::Dollar)
                    && !(k > 0 && toks[k - 1] == Tok::ColCol) =>
            {
                let mut p = vec![first.clone()];
                let mut j = k + 1;
                while toks.get(j) == Some(&Tok::ColCol) {
                    match toks.get(j + 1) {
                        Some(Tok::Ident(s)) => {
                            p.push(s.clone());
                            j += 2;
                        }
                        _ => break,
                    }
                }
                paths.push(p);
                k = j;
            }
            _ => k += 1,
        }
    }
    for leaf in uses {
        let Some(abs) = absolute(&module.path, &leaf.path, &module.children) else {
            continue;
        };
        module.refs.push(abs.clone());
        match leaf.name {
            Some(name) => {
                module.imports.insert(name, abs);
            }
            None => module.globs.push(abs),
        }
    }
    for p in paths {
        if let Some(abs) = absolute(&module.path, &p, &module.children) {
            module.refs.push(abs);
        }
    }
    (module, decls)
}

/// A crate's modules, keyed by their path below the root.
struct CrateTree {
    name: String,
    modules: BTreeMap<Vec<String>, Module>,
}

fn load_crate(name: &str, lib: &Path) -> CrateTree {
    let mut modules = BTreeMap::new();
    let mut todo = vec![(Vec::<String>::new(), lib.to_path_buf(), true)];
    while let Some((path, file, is_dir_file)) = todo.pop() {
        let (module, decls) = read_module(path.clone(), file.clone());
        let dir = if is_dir_file {
            file.parent().map(Path::to_path_buf).unwrap_or_default()
        } else {
            file.with_extension("")
        };
        for child in decls {
            let flat = dir.join(format!("{child}.rs"));
            let nested = dir.join(&child).join("mod.rs");
            let mut p = path.clone();
            p.push(child.clone());
            if flat.exists() {
                todo.push((p, flat, false));
            } else if nested.exists() {
                todo.push((p, nested, true));
            } else {
                panic!("{}: `mod {child};` has no file", file.display());
            }
        }
        modules.insert(path, module);
    }
    CrateTree {
        name: name.to_string(),
        modules,
    }
}

impl CrateTree {
    /// The module that defines the item an absolute path names.
    fn resolve(&self, path: &[String], depth: usize) -> Vec<String> {
        let mut m: Vec<String> = Vec::new();
        let mut i = 0;
        while i < path.len() && self.modules[&m].children.contains(&path[i]) {
            m.push(path[i].clone());
            i += 1;
        }
        if i < path.len() && depth < 16 {
            let module = &self.modules[&m];
            if let Some(target) = module.imports.get(&path[i]) {
                if target.as_slice() != &path[..=i] {
                    let mut p = target.clone();
                    p.extend(path[i + 1..].iter().cloned());
                    return self.resolve(&p, depth + 1);
                }
            } else if !module.defs.contains(&path[i]) {
                for glob in &module.globs {
                    let g = self.resolve(glob, depth + 1);
                    if g != m
                        && self
                            .modules
                            .get(&g)
                            .is_some_and(|gm| gm.defs.contains(&path[i]) || gm.imports.contains_key(&path[i]))
                    {
                        let mut p = g.clone();
                        p.extend(path[i..].iter().cloned());
                        return self.resolve(&p, depth + 1);
                    }
                }
            }
        }
        m
    }

    /// Per folder level: the sibling edges, each with one witness.
    fn levels(&self) -> BTreeMap<Vec<String>, BTreeMap<(String, String), String>> {
        let mut levels: BTreeMap<Vec<String>, BTreeMap<(String, String), String>> = BTreeMap::new();
        for (level, m) in &self.modules {
            if !m.children.is_empty() {
                levels.entry(level.clone()).or_default();
            }
        }
        for (from, m) in &self.modules {
            for r in &m.refs {
                let to = self.resolve(r, 0);
                // The deepest common ancestor is the level; both sides must
                // sit strictly below it.
                let common = from.iter().zip(&to).take_while(|(a, b)| a == b).count();
                if common >= from.len() || common >= to.len() {
                    continue;
                }
                let level = from[..common].to_vec();
                let witness = format!("{}: {}::{}", m.file.display(), self.name, r.join("::"));
                levels
                    .entry(level)
                    .or_default()
                    .entry((from[common].clone(), to[common].clone()))
                    .or_insert(witness);
            }
        }
        levels
    }

    fn level_name(&self, level: &[String]) -> String {
        let mut s = self.name.clone();
        for seg in level {
            s.push_str("::");
            s.push_str(seg);
        }
        s
    }
}

/// Strongly connected sets of more than one node (Tarjan).
fn cycles(edges: &BTreeMap<(String, String), String>) -> Vec<Vec<String>> {
    let mut adj: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for (a, b) in edges.keys() {
        adj.entry(a).or_default().push(b);
        adj.entry(b).or_default();
    }
    struct St<'a> {
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
        next: usize,
    }
    fn visit<'a>(v: &'a str, adj: &BTreeMap<&'a str, Vec<&'a str>>, st: &mut St<'a>) {
        st.index.insert(v, st.next);
        st.low.insert(v, st.next);
        st.next += 1;
        st.stack.push(v);
        st.on.insert(v);
        for &w in &adj[v] {
            if !st.index.contains_key(w) {
                visit(w, adj, st);
                let lw = st.low[w];
                let lv = st.low.get_mut(v).expect("visited");
                *lv = (*lv).min(lw);
            } else if st.on.contains(w) {
                let iw = st.index[w];
                let lv = st.low.get_mut(v).expect("visited");
                *lv = (*lv).min(iw);
            }
        }
        if st.low[v] == st.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = st.stack.pop() {
                st.on.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                st.out.push(comp);
            }
        }
    }
    let mut st = St {
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
        next: 0,
    };
    let nodes: Vec<&str> = adj.keys().copied().collect();
    for v in nodes {
        if !st.index.contains_key(v) {
            visit(v, &adj, &mut st);
        }
    }
    st.out
}

/// One cycle through `comp`, starting at its first node (breadth-first
/// shortest way back).
fn one_cycle(comp: &[String], edges: &BTreeMap<(String, String), String>) -> Vec<String> {
    let start = &comp[0];
    let inside: BTreeSet<&String> = comp.iter().collect();
    let mut prev: BTreeMap<String, String> = BTreeMap::new();
    let mut queue = std::collections::VecDeque::from([start.clone()]);
    while let Some(v) = queue.pop_front() {
        for (a, b) in edges.keys() {
            if a == &v && inside.contains(b) {
                if b == start {
                    let mut path = vec![v.clone()];
                    let mut cur = v.clone();
                    while &cur != start {
                        cur = prev[&cur].clone();
                        path.push(cur.clone());
                    }
                    path.reverse();
                    return path;
                }
                if !prev.contains_key(b) {
                    prev.insert(b.clone(), v.clone());
                    queue.push_back(b.clone());
                }
            }
        }
    }
    comp.to_vec()
}

fn report(tree: &CrateTree) -> Vec<String> {
    let mut lines = Vec::new();
    for (level, edges) in tree.levels() {
        for comp in cycles(&edges) {
            let cyc = one_cycle(&comp, &edges);
            let mut line = format!("{}::{{{}}}: {}", tree.level_name(&level), comp.join(", "), cyc[0]);
            for (k, a) in cyc.iter().enumerate() {
                let b = &cyc[(k + 1) % cyc.len()];
                line.push_str(&format!(" → {b} ({})", edges[&(a.clone(), b.clone())]));
            }
            lines.push(line);
        }
    }
    lines
}

fn crates() -> Vec<CrateTree> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    vec![
        load_crate("crate", &root.join("src/lib.rs")),
        load_crate("sim_backend", &root.join("sim-backend/src/lib.rs")),
        load_crate("firmware_protocol", &root.join("firmware-protocol/src/lib.rs")),
    ]
}

#[test]
fn no_module_cycles() {
    let mut lines = Vec::new();
    for tree in crates() {
        assert!(tree.modules.len() > 1, "{}: no modules read", tree.name);
        lines.extend(report(&tree));
    }
    assert!(
        lines.is_empty(),
        "import cycles among sibling modules:\n{}",
        lines.join("\n")
    );
}

/// The checker itself finds the loops it is meant to find, on a small tree
/// written to a temporary folder: a use tree, a `super::` path, a re-export
/// through a `mod.rs`, and a folder taken as one module.
#[test]
fn finds_a_planted_cycle() {
    let dir = std::env::temp_dir().join(format!("module_cycles_{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(dir.join("f")).expect("temp dir");
    let files = [
        ("lib.rs", "mod a; mod f; mod z;\n"),
        ("a.rs", "use crate::{f::{self, Thing}, z};\n// crate::never::counted\n"),
        ("f/mod.rs", "mod inner; mod other;\npub use inner::Thing;\n"),
        ("f/inner.rs", "pub struct Thing; fn g() { super::other::h(); }\n"),
        (
            "f/other.rs",
            "pub fn h() { let _ = super::Thing; }\n#[cfg(test)]\nmod tests { use crate::a; }\n",
        ),
        ("z.rs", "pub fn z() { crate::a::x(); let _ = \"crate::f::no\"; }\n"),
    ];
    for (name, text) in files {
        fs::write(dir.join(name), text).expect("write");
    }
    let tree = load_crate("crate", &dir.join("lib.rs"));
    let lines = report(&tree);
    let _ = fs::remove_dir_all(&dir);
    assert_eq!(lines.len(), 2, "{lines:#?}");
    assert!(lines[0].starts_with("crate::{a, z}: a → z"), "{}", lines[0]);
    assert!(
        lines[1].starts_with("crate::f::{inner, other}: inner → other"),
        "{}",
        lines[1]
    );
}

/// Print every level's edges: `MODULE_GRAPH=1 cargo nextest run -E
/// 'binary(module_cycles)' --no-capture`.
#[test]
fn print_graph_on_request() {
    if std::env::var_os("MODULE_GRAPH").is_none() {
        return;
    }
    for tree in crates() {
        for (level, edges) in tree.levels() {
            println!("{}:", tree.level_name(&level));
            for ((a, b), w) in edges {
                println!("  {a} → {b}   ({w})");
            }
        }
    }
}
