//! Reference documentation generated from doc comments: `patina doc` writes
//! the standard library's reference (`docs/STDLIB.md`) with it.
//!
//! Each module's leading `///` lines describe the module; every public
//! function, struct and constant is listed with its signature as written in
//! the source and its doc comment. Private items are left out.

use crate::ast::{Item, SourceFile};
use crate::span::FileId;

/// Whether a public item of a module lacks a doc comment: `(module, item)`.
pub fn undocumented(modules: &[(&str, &str)]) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for (name, source) in modules {
        for item in parse(source).items {
            let (is_pub, ident, doc) = match &item {
                Item::Fn(f) => (f.is_pub, &f.name.name, &f.doc),
                Item::Struct(s) => (s.is_pub, &s.name.name, &s.doc),
                Item::Const(c) => (c.is_pub, &c.name.name, &c.doc),
                _ => continue,
            };
            if is_pub && doc.as_deref().is_none_or(|d| d.trim().is_empty()) {
                out.push((name.to_string(), ident.clone()));
            }
        }
    }
    out
}

fn parse(source: &str) -> SourceFile {
    let mut diags = Vec::new();
    crate::parser::parse(FileId(0), source, &mut diags)
}

/// The module's description: its leading `///` lines.
fn module_doc(source: &str) -> String {
    source
        .lines()
        .take_while(|l| l.trim_start().starts_with("///"))
        .map(|l| l.trim_start().trim_start_matches("///").trim())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Markdown for `modules` (name, source), in the order given.
pub fn markdown(title: &str, intro: &str, modules: &[(&str, &str)]) -> String {
    let mut out = format!("# {title}\n\n{intro}\n\n");
    for (name, _) in modules {
        out.push_str(&format!("- [`{name}`](#{name})\n"));
    }
    for (name, source) in modules {
        out.push_str(&format!("\n## {name}\n\n"));
        let about = module_doc(source);
        if !about.is_empty() {
            out.push_str(&format!("{about}\n\n"));
        }
        out.push_str(&format!("`use {name}::{{...}};`\n"));
        let file = parse(source);
        let text = |a: u32, b: u32| source.get(a as usize..b as usize).unwrap_or("").trim().to_string();
        let lead: Vec<&str> = about.split(' ').collect();
        for item in &file.items {
            // A module without `use` lines lends its description to the first item's doc comment.
            let doc = |d: &Option<String>| {
                let d = d.as_deref().map(str::trim).unwrap_or("");
                let words: Vec<&str> = d.split_whitespace().collect();
                let own = if !about.is_empty() && words.starts_with(&lead) {
                    words[lead.len()..].join(" ")
                } else {
                    d.to_string()
                };
                own.trim().to_string()
            };
            match item {
                Item::Const(c) if c.is_pub => {
                    let sig = text(c.span.start, c.span.end);
                    out.push_str(&format!("\n```patina\n{}\n```\n{}\n", sig.trim_end_matches(';'), doc(&c.doc)));
                }
                Item::Fn(f) if f.is_pub => {
                    let sig = text(f.span.start, f.body.span().start);
                    let sig = sig.split_whitespace().collect::<Vec<_>>().join(" ");
                    out.push_str(&format!("\n```patina\n{sig}\n```\n{}\n", doc(&f.doc)));
                }
                Item::Struct(s) if s.is_pub => {
                    out.push_str(&format!("\n```patina\npub struct {}\n```\n{}\n\n", s.name.name, doc(&s.doc)));
                    for fd in &s.fields {
                        let ty = text(fd.ty.span.start, fd.ty.span.end);
                        out.push_str(&format!("- `{}: {ty}`: {}\n", fd.name.name, doc(&fd.doc)));
                    }
                }
                _ => {}
            }
        }
    }
    out
}
