//! CPU-GPU agreement: every valid test case and every example is rendered on
//! both backends and must agree within its tolerance (`runtime/src/compare.rs`:
//! 1e-4 by default, wider only with a `// tolerance:` comment that says why),
//! with NaN at the same pixels. The measured worst error of each entry point
//! is snapshotted, rounded to its order of magnitude, so drift shows in review.
//!
//! Without a GPU adapter these tests print one line and pass, unless
//! `PATINA_REQUIRE_GPU=1` (as in CI), which makes a missing adapter a failure.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_compiler::ast::EntryKind;
use patina_runtime::compare::{compare, declared_tolerance};
use patina_runtime::gpu::{self, Gpu};
use patina_runtime::render::{bind_declared, render_cpu, Request};
use patina_tests::{cases_dir, check_file, ptn_files};
use std::path::Path;

fn gpu() -> Option<&'static Gpu> {
    patina_runtime::gpu::gpu_for_tests()
}

/// Orders of magnitude read better in a snapshot than digits that vary by driver.
fn magnitude(e: f32) -> String {
    if e == 0.0 {
        "0 (identical)".into()
    } else {
        format!("< 1e{}", e.log10().floor() as i32 + 1)
    }
}

fn agree(path: &Path, report: &mut String) -> Result<(), String> {
    let gpu = gpu().ok_or("no GPU")?;
    let (source, c) = check_file(path);
    let dir = path.parent().and_then(Path::file_name).map(|d| d.to_string_lossy().into_owned()).unwrap_or_default();
    let name = format!("{dir}/{}", path.file_stem().unwrap().to_string_lossy());
    let tolerance = declared_tolerance(&source).map_err(|e| format!("{name}: {e}"))?;
    // Every entry point, and each material in the scene its `// scene:` lines declare.
    let mut modules = vec![(c.module.clone(), (0..c.module.entry_points.len()).collect::<Vec<_>>())];
    for i in 0..c.module.entry_points.len() {
        if let Some((m, e)) = patina_runtime::scene::prepare_declared(&c.module, i, &source, 64, 64)
            .map_err(|e| format!("{name}: {e}"))?
        {
            modules.push((m, vec![e]));
        }
    }
    for (module, entries) in &modules {
        agree_entries(gpu, module, entries, &source, path, &name, &tolerance, report)?;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn agree_entries(
    gpu: &Gpu,
    module: &patina_compiler::tir::Module,
    entries: &[usize],
    source: &str,
    path: &Path,
    name: &str,
    tolerance: &patina_runtime::compare::Tolerance,
    report: &mut String,
) -> Result<(), String> {
    for &i in entries {
        let ep = &module.entry_points[i];
        let label = format!("{name}::{}", ep.name);
        // Images a `// bind:` line names, else generated test patterns.
        let textures =
            bind_declared(module, i, source, path.parent().unwrap(), true, &[]).map_err(|e| format!("{label}: {e}"))?;
        let r = match ep.kind {
            EntryKind::Volume => Request { depth: 4, textures, ..Request::new(i, 32, 32) },
            _ => Request { textures, ..Request::new(i, 64, 64) },
        };
        let cpu = render_cpu(module, &r).map_err(|e| format!("{label}: CPU: {e}"))?;
        let p = gpu::pipeline(gpu, module, i).map_err(|e| format!("{label}: {e}"))?;
        let (on_gpu, _) = gpu::render(gpu, module, &p, &r).map_err(|e| format!("{label}: GPU: {e}"))?;
        let cmp = compare(&cpu, &on_gpu);
        // Integer results (hashes, counts, conversions) must be exact: wherever the
        // interpreter produced a whole number below 2^24, the GPU must produce it too.
        let inexact = cpu
            .pixels
            .iter()
            .zip(&on_gpu.pixels)
            .flat_map(|(a, b)| a.iter().zip(b))
            .filter(|(a, b)| a.fract() == 0.0 && a.abs() < 16_777_216.0 && a.to_bits() != b.to_bits() && **a != **b)
            .count();
        if inexact > 0 {
            return Err(format!("{label}: {inexact} whole-number results differ on the GPU"));
        }
        if !cmp.passes(tolerance) {
            return Err(format!("{label}: CPU and GPU differ beyond {}: {cmp:?}", tolerance.max_abs));
        }
        let why =
            if tolerance.reason.is_empty() { String::new() } else { format!(" (tolerance {})", tolerance.max_abs) };
        report.push_str(&format!("{label}: max abs error {}{why}\n", magnitude(cmp.max_abs)));
    }
    Ok(())
}

#[test]
fn cases_and_examples_agree_on_cpu_and_gpu() {
    if gpu().is_none() {
        return;
    }
    let mut files = ptn_files(&cases_dir().join("ok"));
    files.extend(ptn_files(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")));
    let mut report = String::new();
    let failures: Vec<String> = files.iter().filter_map(|f| agree(f, &mut report).err()).collect();
    assert!(failures.is_empty(), "{} disagreement(s):\n{}", failures.len(), failures.join("\n"));
    insta::with_settings!({ snapshot_path => "snapshots", prepend_module_to_snapshot => false, omit_expression => true }, {
        insta::assert_snapshot!("gpu_agreement", report);
    });
}
