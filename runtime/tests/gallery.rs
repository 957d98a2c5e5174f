//! The gallery (`examples/`): at least 12 programs, each with a header comment;
//! `examples/README.md` as `patina gallery examples` writes it; every CPU
//! render equal to its committed reference image (`examples/ref/`, as
//! `patina gallery` renders them) within one 8-bit step, with the image
//! statistics snapshotted. Checking, WGSL/SPIR-V validation and CPU-GPU
//! agreement of the examples are in `tests/backends.rs` and `tests/gpu.rs`.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_compiler::ast::EntryKind;
use patina_runtime::render::{bind_declared, render_cpu, FileFormat, Request};
use std::path::{Path, PathBuf};
use std::process::Command;

fn examples() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "ptn"))
        .collect();
    v.sort();
    v
}

#[test]
fn the_gallery_readme_is_current() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let out = Command::new(env!("CARGO_BIN_EXE_patina")).args(["gallery", "--markdown"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let current = std::fs::read_to_string(dir.join("README.md")).unwrap_or_default();
    assert!(
        current == String::from_utf8_lossy(&out.stdout),
        "examples/README.md is out of date: run `patina gallery examples`"
    );
    let files = examples();
    assert!(files.len() >= 12, "the gallery has {} examples", files.len());
    for f in &files {
        let src = std::fs::read_to_string(f).unwrap();
        assert!(src.starts_with("///"), "{} needs a header comment saying what it shows", f.display());
    }
}

#[test]
fn every_example_matches_its_reference_image() {
    let mut stats = String::new();
    let mut failures = Vec::new();
    for f in examples() {
        let name = f.file_stem().unwrap().to_string_lossy().into_owned();
        let src = std::fs::read_to_string(&f).unwrap();
        let c = patina_compiler::check(&name, &src, &mut patina_compiler::NoModules);
        assert!(!c.has_errors(), "{}", c.render());
        // As `patina gallery` renders it: a material in its declared scene.
        let entry = patina_runtime::scene::example_entry(&c.module);
        let prepared = patina_runtime::scene::prepare_declared(&c.module, entry, &src, 256, 256).unwrap();
        let (module, entry) = match &prepared {
            Some((m, i)) => (m, *i),
            None => (&c.module, entry),
        };
        let textures = bind_declared(module, entry, &src, f.parent().unwrap(), false, &[]).unwrap();
        let r = if module.entry_points[entry].kind == EntryKind::Volume {
            Request { depth: 16, textures, ..Request::new(entry, 64, 64) }
        } else {
            Request { textures, ..Request::new(entry, 256, 256) }
        };
        let img = render_cpu(module, &r).unwrap();
        // Encoded exactly as `patina gallery` writes the reference.
        let tmp = std::env::temp_dir().join(format!("patina-gallery-{}-{name}.png", std::process::id()));
        img.save(&tmp, FileFormat::Png).unwrap();
        let ours = image::open(&tmp).unwrap().to_rgba8();
        let reference = f.parent().unwrap().join("ref").join(format!("{name}.png"));
        let Ok(reference) = image::open(&reference) else {
            failures.push(format!("{name}: no reference image; run `patina gallery examples`"));
            continue;
        };
        let reference = reference.to_rgba8();
        if reference.dimensions() != ours.dimensions() {
            failures.push(format!(
                "{name}: reference is {:?}, render is {:?}",
                reference.dimensions(),
                ours.dimensions()
            ));
            continue;
        }
        let worst = ours.as_raw().iter().zip(reference.as_raw()).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0);
        if worst > 1 {
            failures.push(format!("{name}: differs from its reference by {worst} 8-bit steps"));
        }
        stats.push_str(&format!("{name}:"));
        for (k, ch) in ["r", "g", "b"].iter().enumerate() {
            let v: Vec<f32> = img.pixels.iter().map(|p| p[k]).collect();
            let mean = v.iter().sum::<f32>() / v.len() as f32;
            let lo = v.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            stats.push_str(&format!(" {ch} {mean:.3} [{lo:.3}, {hi:.3}]"));
        }
        stats.push('\n');
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    insta::assert_snapshot!("gallery_statistics", stats);
}
