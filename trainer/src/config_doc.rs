//! `trainer config --defaults`: every key of a run's config file with its default and its
//! meaning, as a commented TOML file that is itself a valid config.
//!
//! The meanings are the config types' doc comments, which `schemars` records as JSON Schema
//! descriptions; the values are [`RunConfig::defaults_for`] the environment. docs/config.md
//! holds this output for both environments, and a test fails when the two disagree.
use std::fmt::Write as _;

use serde_json::{Map, Value};

use crate::config::{EnvName, RunConfig};

/// The commented default config of a run on `env`.
pub fn commented_defaults(env: EnvName) -> String {
    let schema = schemars::schema_for!(RunConfig);
    let root = schema.as_value();
    // Through JSON text, so an f32 default prints as written (0.001, not 0.0010000000474…).
    let defaults: Value = serde_json::to_string(&RunConfig::defaults_for(env))
        .ok()
        .and_then(|text| serde_json::from_str(&text).ok())
        .unwrap_or(Value::Null);
    let mut out = format!(
        "# The defaults of a run on {}: `trainer config --defaults{}`. A config file\n\
         # (`trainer train --config FILE`) sets any of these keys; the keys it leaves out keep\n\
         # these values, and unknown keys are errors. Commented-out keys have no default.\n",
        match env {
            EnvName::Maze => "MazeBase",
            EnvName::Ant => "AntGather",
        },
        match env {
            EnvName::Maze => "",
            EnvName::Ant => " --env ant",
        }
    );
    if let Value::Object(values) = &defaults {
        table(&mut out, root, root, values, "");
    }
    out
}

/// Writes the keys of one table (its plain values, then its sub-tables) under `path`.
fn table(out: &mut String, root: &Value, schema: &Value, values: &Map<String, Value>, path: &str) {
    let schema = resolve(root, schema);
    let Some(props) = schema.get("properties").and_then(Value::as_object) else {
        return;
    };
    let mut subtables = Vec::new();
    for (key, prop) in props {
        let value = values.get(key).unwrap_or(&Value::Null);
        if let Value::Object(inner) = value {
            subtables.push((key, prop, inner));
            continue;
        }
        out.push('\n');
        comment(out, &description(root, prop));
        if let Some(choices) = choices(root, prop) {
            comment(out, &format!("One of: {choices}."));
        }
        match toml_value(value) {
            Some(v) => {
                let _ = writeln!(out, "{key} = {v}");
            }
            None => {
                let _ = writeln!(out, "# {key} = (unset)");
            }
        }
    }
    for (key, prop, inner) in subtables {
        let name = if path.is_empty() {
            key.clone()
        } else {
            format!("{path}.{key}")
        };
        let _ = write!(out, "\n[{name}]\n");
        comment(out, &description(root, prop));
        table(out, root, prop, inner, &name);
    }
}

/// The schema `schema` stands for: a `$ref` (possibly inside `allOf` or `anyOf`, as
/// schemars writes a described or optional reference) resolved in `root`'s `$defs`.
fn resolve<'a>(root: &'a Value, schema: &'a Value) -> &'a Value {
    if let Some(r) = schema.get("$ref").and_then(Value::as_str) {
        let name = r.rsplit('/').next().unwrap_or(r);
        if let Some(def) = root.get("$defs").and_then(|d| d.get(name)) {
            return resolve(root, def);
        }
    }
    for key in ["allOf", "anyOf", "oneOf"] {
        if let Some(list) = schema.get(key).and_then(Value::as_array) {
            let refs: Vec<&Value> = list.iter().filter(|s| s.get("$ref").is_some()).collect();
            if let [one] = refs.as_slice() {
                return resolve(root, one);
            }
        }
    }
    schema
}

/// A key's meaning: its own doc comment, else its type's.
fn description(root: &Value, prop: &Value) -> String {
    let own = prop.get("description").and_then(Value::as_str);
    let text = own.or_else(|| {
        resolve(root, prop)
            .get("description")
            .and_then(Value::as_str)
    });
    plain(text.unwrap_or(""))
}

/// Rustdoc links read as plain code in a TOML comment.
fn plain(doc: &str) -> String {
    doc.replace("[`", "`").replace("`]", "`")
}

/// The values an enum-typed key takes, with their meanings.
fn choices(root: &Value, prop: &Value) -> Option<String> {
    let schema = resolve(root, prop);
    let variants = schema.get("oneOf").and_then(Value::as_array)?;
    let names: Vec<String> = variants
        .iter()
        .filter_map(|v| {
            let name = v
                .get("const")
                .or_else(|| v.get("enum").and_then(|e| e.get(0)))?
                .as_str()?;
            let what = v.get("description").and_then(Value::as_str).unwrap_or("");
            // The first clause, without a parenthesis it would cut in two.
            let what = what.replace('\n', " ");
            let end = what
                .find(". ")
                .or_else(|| what.find(';'))
                .unwrap_or(what.len());
            let mut first = what[..end].trim_end_matches('.').trim();
            if first.matches('(').count() != first.matches(')').count() {
                first = what.trim().trim_end_matches('.');
            }
            Some(if first.is_empty() {
                format!("`{name}`")
            } else {
                format!("`{name}` ({})", plain(first))
            })
        })
        .collect();
    (!names.is_empty()).then(|| names.join(", "))
}

/// `text` as `# ` comment lines (the doc comment's own line breaks joined and re-wrapped
/// at 92 columns).
fn comment(out: &mut String, text: &str) {
    let words: Vec<&str> = text.split_whitespace().collect();
    let mut line = String::from("#");
    for w in words {
        if line.len() + 1 + w.len() > 92 && line.len() > 1 {
            out.push_str(&line);
            out.push('\n');
            line = String::from("#");
        }
        line.push(' ');
        line.push_str(w);
    }
    if line.len() > 1 {
        out.push_str(&line);
        out.push('\n');
    }
}

/// A plain value in TOML; `None` for an unset (null) one.
fn toml_value(v: &Value) -> Option<String> {
    Some(match v {
        Value::Null => return None,
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => n.to_string(),
        Value::String(s) => toml::Value::String(s.clone()).to_string(),
        Value::Array(items) => {
            let parts: Vec<String> = items.iter().filter_map(toml_value).collect();
            format!("[{}]", parts.join(", "))
        }
        Value::Object(_) => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The output is a config file, and reading it gives the defaults it lists.
    #[test]
    fn the_commented_defaults_read_back_as_the_defaults() {
        for env in [EnvName::Maze, EnvName::Ant] {
            let text = commented_defaults(env);
            let read = RunConfig::parse_for(&text, false, Some(env)).unwrap();
            assert_eq!(read, RunConfig::defaults_for(env), "{text}");
            // Every key has a meaning.
            let mut last_comment = false;
            for line in text.lines() {
                let key = !line.starts_with('#') && line.contains(" = ");
                assert!(!key || last_comment, "{line}: no doc comment");
                last_comment = line.starts_with('#');
            }
            assert!(text.contains("\n[hgr.student_finetune]\n"), "{text}");
            assert!(text.contains("ent_coef = 0.001\n") || env == EnvName::Ant);
        }
    }
}

#[cfg(test)]
mod doc_tests {
    use super::*;

    /// docs/config.md holds both outputs verbatim, so a default or a doc comment changed
    /// without the doc fails here.
    #[test]
    fn docs_config_md_lists_the_current_defaults() {
        let doc = include_str!("../../docs/config.md");
        for (marker, env) in [
            ("<!-- trainer config --defaults -->\n", EnvName::Maze),
            (
                "<!-- trainer config --defaults --env ant -->\n",
                EnvName::Ant,
            ),
        ] {
            let at = doc.find(marker).expect(marker) + marker.len();
            let block = doc[at..]
                .strip_prefix("```toml\n")
                .and_then(|b| b.split_once("```\n"))
                .map(|(b, _)| b)
                .expect("a ```toml block after the marker");
            assert!(
                block == commented_defaults(env),
                "docs/config.md's block after {marker:?} is not `trainer config --defaults` \
                 for {env:?}: paste the command's output there again"
            );
        }
    }
}
