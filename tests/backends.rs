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

/// Whether `text` has `name` as a whole identifier followed by one of `next`.
fn has_ident(text: &str, name: &str, next: &[char]) -> bool {
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    text.match_indices(name).any(|(i, _)| {
        let before = text[..i].chars().next_back();
        let after = text[i + name.len()..].trim_start().chars().next();
        !before.is_some_and(ident) && after.is_some_and(|c| next.contains(&c))
    })
}

/// Every name that naga's WGSL, MSL, GLSL or HLSL writer reserves (its
/// keywords, reserved words and built-ins, and HLSL's any-case words in
/// capitals too) that Patina takes as a name, as an entry point, a parameter
/// (a field of the parameter block), a struct and its field, and with a digit
/// after it. In every language the module is written, and each name the
/// reflection gives (the callable function, the fragment entry point, the
/// parameter block's struct and fields) is in the output as that identifier.
#[test]
fn reserved_words_as_names_in_every_language() {
    use patina_compiler::back::names::section;
    let file = patina_compiler::span::FileId(0);
    let mut words: Vec<String> = naga::keywords::wgsl::RESERVED
        .iter()
        .chain(naga::keywords::wgsl::BUILTIN_IDENTIFIERS)
        .copied()
        .chain(["msl", "glsl", "hlsl", "hlsl-any-case"].into_iter().flat_map(section))
        .map(str::to_string)
        .chain(section("hlsl-any-case").map(|w| w.to_ascii_uppercase()))
        .collect();
    words.sort();
    words.dedup();
    let entry = |w: &str| {
        format!("texture {w}({w}2: float = 0.25, {w}: float = 0.5) -> float {{ {w}2 + {w} }}\n\ntexture {w}3() -> float {{ 1.0 }}\n")
    };
    let structure = |w: &str, k: usize| {
        format!(
            "struct {w} {{\n    {w}: float,\n}}\n\ntexture t{k}(p: float = 0.5) -> float {{\n    \
             let s = {w}({w} = p);\n    s.{w}\n}}\n\ntexture u{k}({w}: float = 0.5) -> float {{ {w} }}\n"
        )
    };
    let accepted = |src: &str| !patina_compiler::check("w.ptn", src, &mut patina_compiler::NoModules).has_errors();
    // A Patina keyword or built-in name is not a name in Patina either.
    let names: Vec<&String> = words.iter().filter(|w| accepted(&entry(w)) && accepted(&structure(w, 0))).collect();
    let mut failures = Vec::new();
    for batch in names.chunks(40) {
        for src in [
            batch.iter().map(|w| entry(w)).collect::<String>(),
            batch.iter().enumerate().map(|(k, w)| structure(w, k)).collect::<String>(),
        ] {
            let c = patina_compiler::check("w.ptn", &src, &mut patina_compiler::NoModules);
            if c.has_errors() {
                failures.push(c.render().to_string());
                continue;
            }
            let all: Vec<usize> = (0..c.module.entry_points.len()).collect();
            let built = match back::build(&c.module, &all, file) {
                Ok(b) => b,
                Err(d) => {
                    failures.push(format!("{batch:?}: {}", d.message));
                    continue;
                }
            };
            let text = |t: Target, e: Option<&str>| match back::write(&built, t, e, file) {
                Ok(Output::Text(s)) => s,
                other => panic!("{batch:?}: no {t:?}: {other:?}"),
            };
            let wgsl = text(Target::Wgsl, None);
            if let Err(e) = naga::front::wgsl::parse_str(&wgsl) {
                failures.push(format!("{batch:?}: the WGSL does not parse: {}", e.emit_to_string(&wgsl)));
            }
            let (msl, hlsl) = (text(Target::Msl, None), text(Target::Hlsl, None));
            let r = back::reflect::reflect(&c.module, &built);
            for e in r["entry_points"].as_array().into_iter().flatten() {
                let glsl = text(Target::Glsl, e["name"].as_str());
                let str_of = |v: &serde_json::Value| v.as_str().unwrap_or_default().to_string();
                let function = str_of(&e["function"]);
                for (lang, out) in [("WGSL", &wgsl), ("MSL", &msl), ("HLSL", &hlsl), ("GLSL", &glsl)] {
                    if !has_ident(out, &function, &['(']) {
                        failures.push(format!("function `{function}` is not in the {lang}"));
                    }
                }
                if let Some(members) = e["params"]["members"].as_array().filter(|m| !m.is_empty()) {
                    let st = str_of(&e["params"]["struct"]);
                    for (lang, out) in [("WGSL", &wgsl), ("MSL", &msl), ("HLSL", &hlsl)] {
                        if !has_ident(out, &st, &['{']) {
                            failures.push(format!("struct `{st}` is not in the {lang}"));
                        }
                    }
                    if !glsl.contains(&format!("{st}_block_")) {
                        failures.push(format!("uniform block `{st}_block_…` is not in the GLSL"));
                    }
                    for m in members {
                        let field = str_of(&m["field"]);
                        for (lang, out, next) in
                            [("WGSL", &wgsl, ':'), ("MSL", &msl, ';'), ("HLSL", &hlsl, ';'), ("GLSL", &glsl, ';')]
                        {
                            if !has_ident(out, &field, &[next]) {
                                failures.push(format!("field `{field}` of `{st}` is not in the {lang}"));
                            }
                        }
                    }
                }
            }
            failures.extend(renamed_fragments(&built, &r));
        }
    }
    eprintln!("{} reserved words tried as names", names.len());
    assert!(names.len() > 1000, "only {} reserved words are Patina names", names.len());
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures.join("\n"));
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

/// naga's source directory, from `cargo metadata` (the naga this build uses).
fn naga_source() -> PathBuf {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    // Only this platform's packages: others' (notify's kqueue on BSD) need not be downloaded.
    let rustc = std::process::Command::new(std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into()))
        .arg("-vV")
        .output()
        .expect("rustc -vV runs");
    let host = String::from_utf8_lossy(&rustc.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: ").map(str::to_string))
        .expect("rustc -vV names the host");
    let out = std::process::Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--offline", "--filter-platform", &host])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo metadata runs");
    assert!(out.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON");
    let naga =
        meta["packages"].as_array().and_then(|p| p.iter().find(|p| p["name"] == "naga")).expect("naga is a dependency");
    let manifest = PathBuf::from(naga["manifest_path"].as_str().unwrap());
    manifest.parent().unwrap().join("src")
}

/// The text between `start` and the next `end` in `text`.
fn block<'t>(text: &'t str, start: &str, end: &str) -> &'t str {
    let from = text.find(start).unwrap_or_else(|| panic!("naga's source has no `{start}`")) + start.len();
    let len = text[from..].find(end).unwrap_or_else(|| panic!("no `{end}` after `{start}`"));
    &text[from..from + len]
}

/// The words of one of naga's keyword arrays: its string literals, and its
/// `super::…::NAME` constants looked up in the backend's other files.
fn array_words(body: &str, backend: &Path) -> Vec<String> {
    let sources: Vec<String> =
        std::fs::read_dir(backend).unwrap().filter_map(|e| std::fs::read_to_string(e.ok()?.path()).ok()).collect();
    let constant = |name: &str| {
        let key = format!("const {name}: &str =");
        sources.iter().find_map(|s| {
            let after = &s[s.find(&key)? + key.len()..];
            after.trim_start().strip_prefix('"')?.split('"').next().map(str::to_string)
        })
    };
    let mut words = Vec::new();
    for line in body.lines() {
        let code = line.split("//").next().unwrap_or_default();
        let mut rest = code;
        while let Some(i) = rest.find('"') {
            let after = &rest[i + 1..];
            let Some(j) = after.find('"') else { break };
            words.push(after[..j].to_string());
            rest = &after[j + 1..];
        }
        for token in code.split(|c: char| c == ',' || c.is_whitespace()) {
            if let Some(path) = token.strip_prefix("super::") {
                let name = path.rsplit("::").next().unwrap();
                // naga's own helpers (`naga_modf`, ...) fall under HLSL's reserved prefix `naga_` in
                // any case; one defined out of reach of this search is left to that.
                words.extend(constant(name));
            }
        }
    }
    // Names that end in a digit are renamed alike by every writer; format strings are not names.
    words.retain(|w| {
        w.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && w.starts_with(|c: char| !c.is_ascii_digit())
            && !w.ends_with(|c: char| c.is_ascii_digit())
    });
    words.sort();
    words.dedup();
    words
}

/// `reserved_words.txt` as naga's source gives it.
fn reserved_words_from_naga() -> String {
    let src = naga_source();
    let read = |p: &str| std::fs::read_to_string(src.join(p)).unwrap();
    let (msl, glsl, hlsl) =
        (read("back/msl/keywords.rs"), read("back/glsl/keywords.rs"), read("back/hlsl/keywords.rs"));
    let sections = [
        ("msl", array_words(block(&msl, "const RESERVED: &[&str] = &[", "\n];"), &src.join("back/msl"))),
        ("glsl", array_words(block(&glsl, "const RESERVED_KEYWORDS: &[&str] = &[", "\n];"), &src.join("back/glsl"))),
        ("hlsl", {
            let mut w = array_words(block(&hlsl, "pub const RESERVED: &[&str] = &[", "\n];"), &src.join("back/hlsl"));
            w.extend(array_words(block(&hlsl, "pub const TYPES: &[&str] = &{", "\n};"), &src.join("back/hlsl")));
            w.sort();
            w.dedup();
            w
        }),
        (
            "hlsl-any-case",
            array_words(block(&hlsl, "RESERVED_CASE_INSENSITIVE: &[&str] = &[", "\n];"), &src.join("back/hlsl")),
        ),
    ];
    let version = src.parent().unwrap().file_name().unwrap().to_string_lossy().into_owned();
    let mut out = format!(
        "# The reserved words of naga's MSL, GLSL and HLSL writers, copied from the source of {version}\n\
         # (names ending in a digit left out: every writer renames those alike). Checked and\n\
         # regenerated by tests/backends.rs (`PATINA_BLESS=1 cargo test -p patina-tests --test backends reserved`).\n"
    );
    for (name, words) in sections {
        out.push_str(&format!("[{name}]\n"));
        for w in words {
            out.push_str(&w);
            out.push('\n');
        }
    }
    out
}

/// The copy of naga's private word lists is the one this build's naga has.
#[test]
fn reserved_words_are_nagas() {
    let fresh = reserved_words_from_naga();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../compiler/src/back/reserved_words.txt");
    if std::env::var_os("PATINA_BLESS").is_some() {
        std::fs::write(&path, &fresh).unwrap();
    }
    assert!(
        fresh == back::names::RESERVED_WORDS,
        "compiler/src/back/reserved_words.txt is not naga's list; rerun with PATINA_BLESS=1 and rebuild"
    );
}

/// A program's check reaches only the standard-library functions it calls
/// (`check_called`); checking every imported body instead must give the same
/// diagnostics and the same WGSL, for every case and example.
#[test]
fn checking_called_library_bodies_only_changes_nothing() {
    let mut compared = 0;
    let mut files = programs();
    files.extend(ptn_files(&cases_dir().join("err")));
    for path in files {
        let text = std::fs::read_to_string(&path).unwrap();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let dir = path.parent().unwrap().to_path_buf();
        let called = patina_compiler::check(&name, &text, &mut patina_tests::DirLoader(dir.clone()));
        let all = patina_compiler::check_all_bodies(&name, &text, &mut patina_tests::DirLoader(dir));
        assert_eq!(called.render(), all.render(), "{}", path.display());
        if called.has_errors() {
            continue;
        }
        let wgsl = |c: &patina_compiler::Compilation| {
            let entries = back::select_entries(&c.module, None).ok()?;
            let file = patina_compiler::span::FileId(0);
            let built = back::build(&c.module, &entries, file).ok()?;
            match back::write(&built, Target::Wgsl, None, file).ok()? {
                Output::Text(t) => Some(t),
                Output::Binary(_) => None,
            }
        };
        assert_eq!(wgsl(&called), wgsl(&all), "{}", path.display());
        compared += 1;
    }
    assert!(compared > 50, "only {compared} programs compared");
}
