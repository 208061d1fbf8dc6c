//! Architecture invariants of the workspace that a test can check (ARCHITECTURE.md lists
//! them): no module import circle in any crate; only `trainer/src/env/ant/` names MuJoCo;
//! nothing below the trainer's `config` imports it; one trainer type per algorithm.
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use hgr_tests::modgraph::{self, ROOT, crate_files, find_cycle, module_graph};

/// The workspace root.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

fn edges(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<String> {
    graph
        .iter()
        .flat_map(|(from, tos)| tos.iter().map(move |to| format!("{from} -> {to}")))
        .collect()
}

#[test]
fn no_crate_has_an_import_circle() {
    for (krate, known) in [
        ("core", "policy -> nn"),
        ("runtime", "rollout -> agent"),
        ("trainer", "algo::hgr -> engine::ppo"),
        ("xtask", ""),
    ] {
        let files = crate_files(&root().join(krate).join("src"));
        assert!(!files.is_empty(), "{krate}: no sources found");
        let graph = module_graph(&files);
        let all = edges(&graph);
        // The walk sees the crate: an edge that exists is found.
        assert!(
            known.is_empty() || all.iter().any(|e| e == known),
            "{krate}: {known} missing from:\n{}",
            all.join("\n")
        );
        if let Some(cycle) = find_cycle(&graph) {
            panic!(
                "{krate}/src has an import circle: {}\nall edges:\n{}",
                cycle.join(" -> "),
                all.join("\n")
            );
        }
    }
}

/// Modules of the trainer that may import `config`: the layers above it.
const ABOVE_CONFIG: [&str; 5] = [
    "cli",
    "config_doc",
    "launch",
    "experiment",
    "experiment::table",
];

#[test]
fn nothing_below_the_trainer_config_imports_it() {
    let files = crate_files(&root().join("trainer/src"));
    let graph = module_graph(&files);
    let importers: Vec<&String> = graph
        .iter()
        .filter(|(from, tos)| tos.contains("config") && !ABOVE_CONFIG.contains(&from.as_str()))
        .map(|(from, _)| from)
        .collect();
    assert!(
        graph.get("launch").is_some_and(|t| t.contains("config")),
        "the walk should see launch -> config"
    );
    assert!(
        importers.is_empty(),
        "these trainer modules import config, which only {ABOVE_CONFIG:?} may: {importers:?}"
    );
}

/// Code tokens that name MuJoCo's bindings or types.
fn names_mujoco(text: &str) -> Vec<String> {
    modgraph::tokenize(text)
        .into_iter()
        .filter_map(|t| match t {
            modgraph::Tok::Ident(w)
                if w == "mujoco_rs"
                    || (w.starts_with("Mj")
                        && w.chars().nth(2).is_some_and(char::is_uppercase)) =>
            {
                Some(w)
            }
            _ => None,
        })
        .collect()
}

#[test]
fn only_env_ant_names_mujoco() {
    let mut seen_inside = false;
    for krate in ["core", "runtime", "trainer", "tests", "xtask"] {
        // The crates' code, not their tests and benchmarks: the ant's own tests and its
        // step benchmark measure it against MuJoCo directly.
        for dir in ["src"] {
            let path = root().join(krate).join(dir);
            if !path.is_dir() {
                continue;
            }
            for file in modgraph::rust_files(&path) {
                let text = std::fs::read_to_string(&file).unwrap();
                let found = names_mujoco(&text);
                let inside = file.starts_with(root().join("trainer/src/env/ant"));
                if inside {
                    seen_inside |= !found.is_empty();
                } else {
                    assert!(
                        found.is_empty(),
                        "{} names MuJoCo ({found:?}): only trainer/src/env/ant/ may",
                        file.display()
                    );
                }
            }
        }
    }
    assert!(seen_inside, "env/ant itself should name MuJoCo's types");
}

#[test]
fn each_algorithm_has_one_trainer_type() {
    let files = crate_files(&root().join("trainer/src"));
    let mut trainers = Vec::new();
    for (module, text) in &files {
        let tokens = modgraph::tokenize(text);
        for w in tokens.windows(2) {
            if let [modgraph::Tok::Ident(kw), modgraph::Tok::Ident(name)] = w
                && kw == "struct"
                && (name.ends_with("Trainer") || name == "Snn4hrl")
            {
                trainers.push(format!("{module}::{name}"));
            }
        }
    }
    trainers.sort();
    assert_eq!(
        trainers,
        [
            "algo::flat::FlatTrainer",
            "algo::hgr::HgrTrainer",
            "algo::hrac::HracTrainer",
            "algo::snn4hrl::Snn4hrl",
        ],
        "one generic trainer per algorithm, none per environment"
    );
}

/// The parser on a crafted file: groups, nesting, `self`, aliases, expression paths,
/// re-exported root names; nothing from comments, strings, char literals or visibility.
#[test]
fn module_references_are_read_from_code_only() {
    let files = BTreeMap::from([
        (
            ROOT.to_string(),
            "pub mod a;\npub use a::{Thing as Alias, b::Other};\n".to_string(),
        ),
        ("a".to_string(), String::new()),
        ("a::b".to_string(), String::new()),
        ("c".to_string(), String::new()),
        ("d".to_string(), String::new()),
        ("e".to_string(), String::new()),
        (
            "x".to_string(),
            concat!(
                "//! see crate::c\n",
                "/// crate::c::f\n",
                "/* crate::c /* nested crate::c */ still crate::c */\n",
                "use crate::{a::b::{self, Y}, Alias};\n",
                "pub(crate) fn f<'l>(s: &'l str) -> char { let _ = \"crate::c\"; ",
                "let _ = r#\"crate::c\"#; let _q = '\"'; crate::d::g::<u8>(); ",
                "crate :: e ::h(); crate::x::f(s); 'c' } // crate::c\n",
            )
            .to_string(),
        ),
    ]);
    let graph = module_graph(&files);
    let found: Vec<&str> = graph["x"].iter().map(String::as_str).collect();
    assert_eq!(found, ["a", "a::b", "d", "e"]);
    let circle = BTreeMap::from([
        ("a".to_string(), BTreeSet::from(["b".to_string()])),
        ("b".to_string(), BTreeSet::from(["c".to_string()])),
        ("c".to_string(), BTreeSet::from(["a".to_string()])),
    ]);
    assert_eq!(find_cycle(&circle).unwrap(), ["a", "b", "c", "a"]);
}
