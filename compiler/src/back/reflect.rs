//! Reflection: what a host needs to bind and fill in for each entry point.

use super::layout::Stored;
use super::names::{host_name, NameKind};
use super::{Built, GLOBALS, GLOBALS_BINDING, GROUP, VERTEX_ENTRY};
use crate::tir::{self, Type};
use serde_json::{json, Value};

fn kind_name(k: crate::ast::EntryKind) -> &'static str {
    match k {
        crate::ast::EntryKind::Texture => "texture",
        crate::ast::EntryKind::Volume => "volume",
        crate::ast::EntryKind::Material => "material",
    }
}

/// A constant as JSON: numbers, booleans, and arrays for vectors (matrices as arrays of columns).
fn const_json(v: &tir::ConstValue) -> Value {
    match v {
        tir::ConstValue::Bool(b) => json!(b),
        tir::ConstValue::Int(i) => json!(i),
        tir::ConstValue::Uint(u) => json!(u),
        tir::ConstValue::Float(f) => json!(f),
        tir::ConstValue::Composite(_, parts) => Value::Array(parts.iter().map(const_json).collect()),
    }
}

/// A JSON description of the module's interface.
pub fn reflect(module: &tir::Module, built: &Built) -> Value {
    let entries: Vec<Value> = built
        .resources
        .iter()
        .map(|r| {
            let ep = &module.entry_points[r.entry];
            let params: Vec<Value> = r
                .params
                .slots
                .iter()
                .map(|s| {
                    let p = &ep.params[s.param];
                    let stored = match s.stored {
                        Stored::Plain => module.type_name(p.ty),
                        Stored::BoolAsUint => "uint".to_string(),
                        Stored::BoolVecAsUvec(n) => format!("uvec{n}"),
                        Stored::Mat2AsVec4 => "vec4".to_string(),
                    };
                    json!({
                        "name": p.name,
                        "field": host_name(&p.name, NameKind::Field),
                        "type": module.type_name(p.ty),
                        "stored_as": stored,
                        "offset": s.offset,
                        "size": s.size,
                        "align": s.align,
                        "default": p.default.as_ref().map(const_json),
                        "range": p.range.map(|(lo, hi)| json!([lo as f32, hi as f32])),
                        "color": p.is_color,
                        "doc": p.doc,
                    })
                })
                .collect();
            let textures: Vec<Value> = r
                .textures
                .iter()
                .map(|&(i, binding, sampler)| {
                    let p = &ep.params[i];
                    json!({
                        "name": p.name,
                        "type": module.type_name(p.ty),
                        "group": GROUP,
                        "binding": binding,
                        "sampler_binding": sampler,
                        "color_space": p.color_space.name(),
                        "doc": p.doc,
                    })
                })
                .collect();
            let output = module.type_name(ep.output);
            json!({
                "name": ep.name,
                "kind": kind_name(ep.kind),
                "doc": ep.doc,
                "function": r.callable,
                "fragment_entry": r.fragment,
                "vertex_entry": VERTEX_ENTRY,
                "output": { "type": if ep.output_is_color { "color".to_string() } else { output }, "is_color": ep.output_is_color,
                            // A material's fragment writes its flat preview: base colour and alpha.
                            "components": match (ep.kind, module.ty(ep.output)) {
                                (crate::ast::EntryKind::Material, _) => 4,
                                (_, Type::Vector { size, .. }) => u32::from(size),
                                _ => 1,
                            } },
                "params": {
                    "group": GROUP,
                    "binding": r.params_binding,
                    "struct": r.params_struct,
                    "size": r.params.size,
                    "members": params,
                },
                "textures": textures,
            })
        })
        .collect();
    json!({
        "globals": {
            "group": GROUP,
            "binding": GLOBALS_BINDING,
            "struct": "PatinaGlobals",
            "size": 32,
            "members": GLOBALS.iter().map(|&(name, offset)| json!({
                "name": name,
                "type": if offset < 16 { "vec2" } else { "float" },
                "offset": offset,
            })).collect::<Vec<_>>(),
        },
        "entry_points": entries,
    })
}
