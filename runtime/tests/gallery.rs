//! The gallery (`examples/`): every CPU
//! render equal to its committed reference image (`examples/ref/`, as
//! `patina gallery` renders them) within one 8-bit step, with the image
//! statistics snapshotted. Checking, WGSL/SPIR-V validation and CPU-GPU
//! agreement of the examples are in `tests/backends.rs` and `tests/gpu.rs`.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_runtime::{Backend, FileFormat, Program, Request, Runtime, SceneOptions};
use std::path::{Path, PathBuf};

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
fn every_example_matches_its_reference_image() {
    let mut stats = String::new();
    let mut failures = Vec::new();
    for f in examples() {
        let name = f.file_stem().unwrap().to_string_lossy().into_owned();
        let mut program = Program::load(&f).unwrap();
        // As `patina gallery` renders it: a material in its declared scene, images from `// bind:` lines.
        program.bind_declared().unwrap();
        let material = (0..program.entry_points().len()).find(|e| program.is_material(*e)).unwrap_or(0);
        let entry = program.prepare(material, &SceneOptions::default(), 256, 256).unwrap();
        let r = if program.is_volume(entry) {
            Request { depth: 16, ..program.request_at(entry, 64, 64) }
        } else {
            program.request_at(entry, 256, 256)
        };
        let img = program.render(&Runtime::cpu(), Backend::Cpu, &r).unwrap();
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
