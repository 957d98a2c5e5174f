//! Every valid case and every example compiles through naga to each target,
//! and independent tools accept the output: naga's own WGSL front end and
//! validator re-read the WGSL, `spirv-val` checks the SPIR-V and
//! `glslangValidator` checks the GLSL. The WGSL and the reflection of every
//! case are snapshot-tested so each change to generated code is reviewed.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_compiler::back::{self, Output, Target};
use patina_compiler::naga;
use patina_tests::{cases_dir, check_file, ptn_files, tool};
use std::path::{Path, PathBuf};

fn programs() -> Vec<PathBuf> {
    let mut files = ptn_files(&cases_dir().join("ok"));
    files.extend(ptn_files(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")));
    // Snapshots are named by file stem: a case and an example of one name would share one.
    let mut stems: Vec<_> = files.iter().filter_map(|f| f.file_stem()).collect();
    stems.sort();
    let before = stems.len();
    stems.dedup();
    assert_eq!(before, stems.len(), "a case and an example share a file name");
    files
}

fn scratch_dir() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("patina-backends-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

struct Compiled {
    name: String,
    wgsl: String,
    reflect: String,
    spirv: Vec<u32>,
    glsl: Vec<(String, String)>,
    /// Fragment entry points whose MSL or HLSL name differs from the reflection's.
    renamed: Vec<String>,
}

/// The reflection's fragment entry points that the MSL or HLSL writer names otherwise.
fn renamed_fragments(built: &back::Built, reflection: &serde_json::Value) -> Vec<String> {
    let foreign = back::foreign_entry_names(built);
    let mut out = Vec::new();
    for e in reflection["entry_points"].as_array().into_iter().flatten() {
        let f = e["fragment_entry"].as_str().unwrap_or_default();
        match foreign.iter().find(|(n, ..)| n == f) {
            Some((_, Some(m), Some(h))) if m == f && h == f => {}
            other => out.push(format!("`{f}` is {other:?} in MSL and HLSL")),
        }
    }
    out
}

fn compile(path: &Path) -> Result<Compiled, String> {
    let (_, c) = check_file(path);
    if c.has_errors() {
        return Err(c.render());
    }
    let name = path.file_stem().unwrap().to_string_lossy().into_owned();
    let entries = back::select_entries(&c.module, None).map_err(|e| format!("{name}: {e}"))?;
    let file = patina_compiler::span::FileId(0);
    let built = back::build(&c.module, &entries, file).map_err(|d| c.render_one(&d))?;
    let text = |o: Output| match o {
        Output::Text(t) => t,
        Output::Binary(_) => String::new(),
    };
    let wgsl = text(back::write(&built, Target::Wgsl, None, file).map_err(|d| c.render_one(&d))?);
    let spirv = match back::write(&built, Target::Spirv, None, file).map_err(|d| c.render_one(&d))? {
        Output::Binary(words) => words,
        Output::Text(_) => Vec::new(),
    };
    let mut glsl = Vec::new();
    for ep in &c.module.entry_points {
        let g = text(back::write(&built, Target::Glsl, Some(&ep.name), file).map_err(|d| c.render_one(&d))?);
        glsl.push((ep.name.clone(), g));
    }
    for t in [Target::Msl, Target::Hlsl] {
        back::write(&built, t, None, file).map_err(|d| c.render_one(&d))?;
    }
    let reflection = back::reflect::reflect(&c.module, &built);
    let renamed = renamed_fragments(&built, &reflection);
    let reflect = serde_json::to_string_pretty(&reflection).unwrap();
    Ok(Compiled { name, wgsl, reflect, spirv, glsl, renamed })
}

fn for_each_program(check: impl Fn(&Compiled) -> Result<(), String>) {
    let files = programs();
    assert!(files.len() >= 20, "too few programs: {}", files.len());
    let failures: Vec<String> = files
        .iter()
        .filter_map(|f| match compile(f) {
            Ok(c) => check(&c).err().map(|e| format!("{}: {e}", c.name)),
            Err(e) => Some(format!("{}: {e}", f.display())),
        })
        .collect();
    assert!(failures.is_empty(), "{} failing:\n{}", failures.len(), failures.join("\n\n"));
}

#[test]
fn wgsl_reparses_and_validates_in_naga() {
    for_each_program(|c| {
        let module = naga::front::wgsl::parse_str(&c.wgsl).map_err(|e| e.emit_to_string(&c.wgsl))?;
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
            .validate(&module)
            .map_err(|e| e.emit_to_string(&c.wgsl))?;
        Ok(())
    });
}

#[test]
fn spirv_passes_spirv_val() {
    let dir = scratch_dir();
    for_each_program(|c| {
        let path = dir.join(format!("{}.spv", c.name));
        let bytes: Vec<u8> = c.spirv.iter().flat_map(|w| w.to_le_bytes()).collect();
        std::fs::write(&path, bytes).map_err(|e| e.to_string())?;
        tool("spirv-val", &["--target-env", "vulkan1.1", &path.display().to_string()], "spirv-tools")
    });
}

#[test]
fn glsl_passes_glslang() {
    let dir = scratch_dir();
    for_each_program(|c| {
        for (entry, text) in &c.glsl {
            let path = dir.join(format!("{}_{entry}.frag", c.name));
            std::fs::write(&path, text).map_err(|e| e.to_string())?;
            tool("glslangValidator", &["-S", "frag", &path.display().to_string()], "glslang-tools")?;
        }
        Ok(())
    });
}

/// Every WGSL keyword and reserved word that Patina takes as a name, as an entry
/// point, a parameter (a member of the parameter block), a struct and its field,
/// and with a digit after it: the WGSL is valid, the reflection names functions
/// the WGSL defines, and the fragment entry point is named alike in MSL and HLSL.
#[test]
fn wgsl_reserved_words_as_names() {
    let (mut tried, mut failures) = (0, Vec::new());
    let sources = |w: &str| {
        [
            format!("texture {w}({w}2: float = 0.25) -> float {{ {w}2 }}\n\ntexture {w}3() -> float {{ 1.0 }}\n"),
            format!(
                "struct {w} {{\n    {w}: float,\n}}\n\ntexture t(p: float = 0.5) -> float {{\n    \
                 let s = {w}({w} = p);\n    s.{w}\n}}\n\ntexture u({w}: float = 0.5) -> float {{ {w} }}\n"
            ),
        ]
    };
    for w in naga::keywords::wgsl::RESERVED.iter().flat_map(|w| sources(w).map(|s| (w, s))) {
        let (w, src) = w;
        let c = patina_compiler::check("w.ptn", &src, &mut patina_compiler::NoModules);
        if c.has_errors() {
            continue; // A Patina keyword or built-in name: not a name in Patina either.
        }
        tried += 1;
        let all: Vec<usize> = (0..c.module.entry_points.len()).collect();
        let built = match back::build(&c.module, &all, patina_compiler::span::FileId(0)) {
            Ok(b) => b,
            Err(d) => {
                failures.push(format!("{w}: {}", d.message));
                continue;
            }
        };
        let Ok(Output::Text(wgsl)) = back::write(&built, Target::Wgsl, None, patina_compiler::span::FileId(0)) else {
            failures.push(format!("{w}: no WGSL"));
            continue;
        };
        if let Err(e) = naga::front::wgsl::parse_str(&wgsl) {
            failures.push(format!("{w}: the WGSL does not parse: {}", e.emit_to_string(&wgsl)));
        }
        let r = back::reflect::reflect(&c.module, &built);
        for e in r["entry_points"].as_array().into_iter().flatten() {
            for key in ["function", "fragment_entry"] {
                let name = e[key].as_str().unwrap_or_default();
                if !wgsl.contains(&format!("fn {name}(")) {
                    failures.push(format!("{w}: {key} `{name}` is not in the WGSL"));
                }
            }
        }
        failures.extend(renamed_fragments(&built, &r).into_iter().map(|x| format!("{w}: {x}")));
    }
    assert!(tried > 50, "only {tried} reserved words are Patina names");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The MSL binds real argument slots (docs/EMBEDDING.md), never naga's placeholders.
#[test]
fn msl_has_real_binding_slots() {
    let mut failures = Vec::new();
    for f in programs() {
        let (_, c) = check_file(&f);
        let all: Vec<usize> = (0..c.module.entry_points.len()).collect();
        let built = back::build(&c.module, &all, patina_compiler::span::FileId(0)).unwrap();
        let Ok(Output::Text(msl)) = back::write(&built, Target::Msl, None, patina_compiler::span::FileId(0)) else {
            failures.push(format!("{}: no MSL", f.display()));
            continue;
        };
        if msl.contains("fake") || !msl.contains("[[buffer(0)]]") {
            failures.push(format!("{}: placeholder or missing bindings", f.display()));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Every function and entry point the reflection names is in the WGSL by that
/// name (names ending in digits, WGSL's reserved words, and names that a
/// parameter of another function also has).
#[test]
fn reflection_names_what_the_wgsl_defines() {
    let mut failures = Vec::new();
    for f in programs() {
        let c = compile(&f).unwrap_or_else(|e| panic!("{e}"));
        let r: serde_json::Value = serde_json::from_str(&c.reflect).unwrap();
        for e in r["entry_points"].as_array().into_iter().flatten() {
            for key in ["function", "fragment_entry", "vertex_entry"] {
                let name = e[key].as_str().unwrap_or_default();
                if !c.wgsl.contains(&format!("fn {name}(")) {
                    failures.push(format!("{}: {key} `{name}` is not a function of the WGSL", c.name));
                }
            }
        }
        // The fragment entry point has one name in every language (`fs_` is no language's keyword).
        failures.extend(c.renamed.iter().map(|r| format!("{}: {r}", c.name)));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn wgsl_and_reflection_snapshots() {
    let failures: Vec<String> = programs()
        .iter()
        .filter_map(|f| {
            let c = match compile(f) {
                Ok(c) => c,
                Err(e) => return Some(e),
            };
            let text = format!("REFLECT:\n{}\n\nWGSL:\n{}", c.reflect, c.wgsl);
            let name = format!("wgsl__{}", c.name);
            std::panic::catch_unwind(|| {
                insta::with_settings!({ snapshot_path => "snapshots", prepend_module_to_snapshot => false, omit_expression => true }, {
                    insta::assert_snapshot!(name, text);
                });
            })
            .err()
            .map(|_| format!("{}: WGSL snapshot differs", c.name))
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
