//! Differential testing on random well-typed programs (`tests/gen.rs`): each
//! is checked, lowered through every naga writer, re-validated by naga's WGSL
//! front end, `spirv-val` and `glslangValidator`, and rendered on the
//! interpreter and the GPU. A crash, an internal error (E9999), a validator's
//! rejection, a GPU fault or a message without a stable code fails the test,
//! with the program minimised to the lines that still fail; so does a stable
//! pixel of the GPU's image beyond the bound the interpreter gives it from
//! WGSL's accuracy rules (docs/ACCURACY.md).
//!
//! `PATINA_FUZZ_COUNT` (default 200) and `PATINA_FUZZ_SEED` (default 1) choose
//! the programs; a long campaign is
//! `PATINA_FUZZ_COUNT=100000 PATINA_FUZZ_SEED=7 cargo test --release -p patina-tests --test random -- --nocapture`.
//! Program `k` of a run is generated from seed `SEED + k`, so a failure
//! reported with its seed is reproduced with `PATINA_FUZZ_COUNT=1 PATINA_FUZZ_SEED=<seed>`.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_compiler::back::Target;
use patina_compiler::naga;
use patina_runtime::{Backend, Emit, Emitted, Error, Profile, Program, Request, Runtime};
use patina_tests::gen::{minimise, Gen};
use patina_tests::tool;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

/// What one program did.
#[derive(Debug, Default)]
struct Outcome {
    /// The checker accepted it.
    accepted: bool,
    /// What broke, with a short kind first (`panic:`, `E9999:`, `spirv-val:`, ...).
    failure: Option<String>,
    /// The largest CPU/GPU difference of a channel, when both rendered.
    difference: Option<f32>,
    /// Pixels stable, unstable and unspecified in the bounded render.
    states: (u64, u64, u64),
}

fn env_number(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("patina-random-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Every error message carries a stable code.
fn coded(e: &Error) -> Result<(), String> {
    let code = e.code();
    if code.len() == 5 && code.starts_with(['E', 'W']) {
        Ok(())
    } else {
        Err(format!("uncoded: {e}"))
    }
}

fn run(source: &str, gpu: Option<&Runtime>, dir: &Path) -> Outcome {
    let mut out = Outcome::default();
    let checked = catch_unwind(|| patina_compiler::check("random.ptn", source, &mut patina_compiler::NoModules));
    let c = match checked {
        Ok(c) => c,
        Err(_) => {
            out.failure = Some("panic: the checker panicked".into());
            return out;
        }
    };
    if c.diagnostics.iter().any(|d| d.code == patina_compiler::Code::Internal) {
        out.failure = Some(format!("E9999: {}", c.render()));
        return out;
    }
    if c.has_errors() {
        return out;
    }
    out.accepted = true;
    let program = match Program::from_compilation(c, None) {
        Ok(p) => p,
        Err(e) => {
            out.failure = Some(format!("load: {e}"));
            return out;
        }
    };
    if let Err(f) = writers(&program, dir) {
        out.failure = Some(f);
        return out;
    }
    let Some(gpu) = gpu else { return out };
    let request = Request::new(0, 8, 8);
    let cpu = catch_unwind(AssertUnwindSafe(|| program.render(gpu, Backend::Cpu, &request)));
    let on_gpu = catch_unwind(AssertUnwindSafe(|| program.render(gpu, Backend::Gpu, &request)));
    match (cpu, on_gpu) {
        (Err(_), _) | (_, Err(_)) => out.failure = Some("panic: a render panicked".into()),
        (Ok(Err(e)), _) | (_, Ok(Err(e))) => {
            out.failure = Some(match coded(&e) {
                Err(u) => u,
                Ok(()) => format!("render {}: {e}", e.code()),
            })
        }
        (Ok(Ok(a)), Ok(Ok(b))) => {
            out.difference = Some(patina_runtime::compare(&a, &b).max_abs);
            // The GPU judged against the interpreter's per-pixel bounds (docs/ACCURACY.md).
            match catch_unwind(AssertUnwindSafe(|| program.render_bounded(&request, Profile::Practical))) {
                Err(_) => out.failure = Some("panic: the bounded render panicked".into()),
                Ok(Err(e)) => out.failure = Some(format!("bounded {}: {e}", e.code())),
                Ok(Ok(bounded)) => {
                    let v = bounded.judge(&b).unwrap();
                    out.states = (v.stable, v.unstable, v.unspecified);
                    if !v.passes() {
                        out.failure = Some(format!(
                            "bounds: {} stable pixels beyond their bound; worst {:?}",
                            v.failures, v.worst
                        ));
                    }
                }
            }
        }
    }
    out
}

/// Every writer, naga's re-validation of the WGSL, spirv-val and glslangValidator.
fn writers(program: &Program, dir: &Path) -> Result<(), String> {
    let emit = |t| {
        catch_unwind(AssertUnwindSafe(|| program.emit(Emit::Shader(t), Some("t"))))
            .map_err(|_| format!("panic: the {t:?} writer panicked"))?
            .map_err(|e| format!("{} {t:?}: {e}", e.code()))
    };
    for t in [Target::Msl, Target::Hlsl] {
        emit(t)?;
    }
    let Emitted::Text(wgsl) = emit(Target::Wgsl)? else { return Err("WGSL: not text".into()) };
    // WGSL evaluates operations on constants when the shader is created and refuses results
    // that overflow or leave a built-in's domain; the lowering reads such operands from
    // variables, so a WGSL compiler must accept every program.
    let module = naga::front::wgsl::parse_str(&wgsl).map_err(|e| format!("naga WGSL: {}", e.emit_to_string(&wgsl)))?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .map_err(|e| format!("naga WGSL validation: {e:?}"))?;
    let Emitted::Spirv(words) = emit(Target::Spirv)? else { return Err("SPIR-V: not binary".into()) };
    let spv = dir.join("random.spv");
    std::fs::write(&spv, words.iter().flat_map(|w| w.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
    tool("spirv-val", &[&spv.display().to_string()], "spirv-tools").map_err(|e| format!("spirv-val: {e}"))?;
    let Emitted::Text(glsl) = emit(Target::Glsl)? else { return Err("GLSL: not text".into()) };
    let frag = dir.join("random.frag");
    std::fs::write(&frag, glsl).unwrap();
    tool("glslangValidator", &["-S", "frag", &frag.display().to_string()], "glslang-tools")
        .map_err(|e| format!("glslangValidator: {e}"))?;
    Ok(())
}

/// The kind of a failure: what the minimiser keeps failing the same way.
fn kind(failure: &str) -> &str {
    failure.split(':').next().unwrap_or(failure)
}

#[test]
fn random_programs_compile_validate_and_render() {
    let count = env_number("PATINA_FUZZ_COUNT", 200);
    let seed = env_number("PATINA_FUZZ_SEED", 1);
    let gpu = Runtime::shared_for_tests();
    let dir = scratch();
    let (mut accepted, mut failures, mut differences) = (0u64, Vec::new(), Vec::new());
    let mut states = (0u64, 0u64, 0u64);
    for k in 0..count {
        let source = Gen::new(seed + k).program();
        let outcome = run(&source, gpu, &dir);
        accepted += u64::from(outcome.accepted);
        if let Some(d) = outcome.difference {
            differences.push((d, seed + k));
        }
        states = (states.0 + outcome.states.0, states.1 + outcome.states.1, states.2 + outcome.states.2);
        if let Some(f) = outcome.failure {
            let want = kind(&f).to_string();
            let small = minimise(&source, &mut |s| run(s, gpu, &dir).failure.is_some_and(|g| kind(&g) == want));
            failures.push(format!("seed {}: {f}\nminimised program:\n{small}", seed + k));
        }
    }
    differences.sort_by(|a, b| b.0.total_cmp(&a.0));
    let beyond = differences.iter().filter(|d| d.0 > 1e-4).count();
    eprintln!(
        "{count} programs from seed {seed}: {accepted} accepted by the checker; {} rendered on both backends, \
         {beyond} differ by more than 1e-4 (largest: {:?}); pixels {} stable, {} unstable, {} unspecified, \
         every stable one within its bound",
        differences.len(),
        &differences[..differences.len().min(5)],
        states.0,
        states.1,
        states.2
    );
    assert!(failures.is_empty(), "{} failing program(s):\n\n{}", failures.len(), failures.join("\n\n"));
    // The generator writes well-typed programs; a low rate means it drifted from the language.
    assert!(accepted * 100 >= count * 90, "only {accepted} of {count} generated programs were accepted");
}
