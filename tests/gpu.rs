//! CPU-GPU agreement: every valid test case and every example (each material
//! in its declared scene and on every scene shape) is rendered on the GPU and judged against the
//! interpreter's bounded render (docs/ACCURACY.md): every stable pixel within
//! its bound. The snapshot holds, per entry point, the bounds' median and 99th
//! percentile and the share of unstable and unspecified pixels (the
//! interpreter's, exact) and the worst error over bound, rounded to its order
//! of magnitude (the driver's), so drift in either shows in review.
//!
//! Without a GPU adapter these tests print one line and pass, unless
//! `PATINA_REQUIRE_GPU=1` (as in CI), which makes a missing adapter a failure.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_runtime::{compare, Backend, Error, Profile, Program, Request, Runtime, SceneOptions, Tolerance};
use patina_tests::{cases_dir, check_file, ptn_files};
use std::path::Path;

/// The GPU these tests share (see `Runtime::shared_for_tests`).
fn gpu() -> Option<&'static Runtime> {
    Runtime::shared_for_tests()
}

fn agree(path: &Path, report: &mut String) -> Result<(), String> {
    let gpu = gpu().ok_or("no GPU")?;
    let (_, c) = check_file(path);
    let dir = path.parent().and_then(Path::file_name).map(|d| d.to_string_lossy().into_owned()).unwrap_or_default();
    let name = format!("{dir}/{}", path.file_stem().unwrap().to_string_lossy());
    let fail = |e: Error| format!("{name}: {e}");
    let mut program = Program::from_compilation(c, path.parent().map(Path::to_path_buf)).map_err(fail)?;
    let tolerance = Tolerance::declared(program.directives());
    // Images a `// bind:` line names, else generated test patterns.
    program.bind_declared().map_err(fail)?;
    program.bind_test_patterns();
    // Every entry point, and each material in the scene its `// scene:` lines declare.
    let declared = program.entry_points().len();
    let mut entries: Vec<usize> = (0..declared).collect();
    for i in 0..declared {
        let shown = program.prepare(i, &SceneOptions::default(), 64, 64).map_err(fail)?;
        if shown != i {
            entries.push(shown);
        }
    }
    for &i in &entries {
        agree_entry(gpu, &program, i, &name, &tolerance, report)?;
    }
    // Each material on every scene shape, each in a program of its own (a scene entry is named after its material).
    for i in (0..declared).filter(|&i| program.is_material(i)) {
        for shape in SHAPES {
            let (_, c) = check_file(path);
            let mut p = Program::from_compilation(c, path.parent().map(Path::to_path_buf)).map_err(fail)?;
            p.bind_declared().map_err(fail)?;
            p.bind_test_patterns();
            let given = SceneOptions { scene: Some(shape.to_string()), ..SceneOptions::default() };
            let shown = p.prepare(i, &given, 48, 48).map_err(fail)?;
            agree_entry(gpu, &p, shown, &format!("{name}@{shape}"), &tolerance, report)?;
        }
    }
    Ok(())
}

/// The scene shapes every material is rendered on.
const SHAPES: [&str; 5] = ["sphere", "plane", "cube", "torus", "quad"];

fn agree_entry(
    gpu: &Runtime,
    program: &Program,
    i: usize,
    name: &str,
    tolerance: &Tolerance,
    report: &mut String,
) -> Result<(), String> {
    let label = format!("{name}::{}", program.entry_points()[i]);
    let r = if program.is_volume(i) {
        Request { depth: 4, ..program.request_at(i, 32, 32) }
    } else {
        program.request_at(i, 64, 64)
    };
    let on_gpu = program.render(gpu, Backend::Gpu, &r).map_err(|e| format!("{label}: GPU: {e}"))?;
    let bounded = program.render_bounded(&r, Profile::Practical).map_err(|e| format!("{label}: bounded: {e}"))?;
    let v = bounded.judge(&on_gpu).map_err(|e| format!("{label}: {e}"))?;
    if !tolerance.reason.is_empty() {
        // An explicit override: the flat rule it declares.
        let cmp = compare(&bounded.image, &on_gpu);
        if !cmp.passes(tolerance) {
            return Err(format!("{label}: CPU and GPU differ beyond {}: {cmp:?}", tolerance.max_abs));
        }
    } else if !v.passes() {
        let causes: Vec<String> =
            bounded.causes.iter().take(3).map(|c| format!("{} ({})", c.function, c.reason)).collect();
        return Err(format!(
            "{label}: {} stable pixels beyond their bound; worst {:?}; causes {causes:?}",
            v.failures, v.worst
        ));
    }
    report.push_str(&format!("{label}: {}\n", patina_tests::verdict_line(&v)));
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
