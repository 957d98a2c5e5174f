//! Backends: the typed IR lowered to naga, validated, and written out as
//! WGSL, SPIR-V, GLSL, MSL or HLSL, plus the reflection a host needs to bind
//! parameters and textures.
//!
//! Every module is compacted and validated by `naga::valid::Validator` with
//! all flags before any writer sees it; a validation failure or a panic inside
//! a naga writer is a compiler bug and comes back as an internal-error
//! diagnostic (E9999), never as a crash.

pub mod layout;
pub mod lower;
pub mod names;
pub mod reflect;

use crate::diagnostic::{Code, Diagnostic};
use crate::span::{FileId, Span};
use crate::tir;
use std::panic::{catch_unwind, AssertUnwindSafe};

pub use lower::{EntryResources, GLOBALS, GLOBALS_BINDING, GROUP, VERTEX_ENTRY};

/// A lowered, validated naga module and what it binds.
#[derive(Clone, Debug)]
pub struct Built {
    pub module: naga::Module,
    pub info: naga::valid::ModuleInfo,
    pub resources: Vec<EntryResources>,
}

/// The output formats of `patina compile --emit`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    Wgsl,
    Spirv,
    Glsl,
    Msl,
    Hlsl,
}

/// Output of a writer: text, or SPIR-V words.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Output {
    Text(String),
    Binary(Vec<u32>),
}

/// The message a panic carried, when it carried one.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "no message".into())
}

fn internal(file: FileId, span: Span, message: String) -> Diagnostic {
    Diagnostic::new(Code::Internal, file, span, format!("internal compiler error: {message}"))
        .with_label("while compiling this")
        .with_note("this is a bug in the Patina compiler; please report it with this source")
}

/// Picks entry points by name; `None` means all of them.
pub fn select_entries(module: &tir::Module, entry: Option<&str>) -> Result<Vec<usize>, String> {
    match entry {
        Some(name) => match module.entry_points.iter().position(|e| e.name == name) {
            Some(i) => Ok(vec![i]),
            None => {
                let names: Vec<&str> = module.entry_points.iter().map(|e| e.name.as_str()).collect();
                Err(if names.is_empty() {
                    format!("no entry point `{name}`: the file has no entry points")
                } else {
                    format!("no entry point `{name}`; the file has: {}", names.join(", "))
                })
            }
        },
        None if module.entry_points.is_empty() => {
            Err("the file has no `texture` or `volume` entry point to compile".into())
        }
        None => Ok((0..module.entry_points.len()).collect()),
    }
}

/// Describes a naga error with its chain of causes.
fn describe(err: &dyn std::error::Error) -> String {
    let mut text = err.to_string();
    let mut source = err.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

/// Lowers, compacts and validates the given entry points. `file` is the root
/// file, used to place internal errors.
pub fn build(module: &tir::Module, entries: &[usize], file: FileId) -> Result<Built, Diagnostic> {
    let lowered = catch_unwind(AssertUnwindSafe(|| lower::lower(module, entries)))
        .map_err(|p| internal(file, Span::default(), format!("the naga lowering panicked: {}", panic_message(&*p))))?;
    let mut naga_module = lowered.module;
    // Compaction expects a valid module; if it panics on what the lowering
    // made, validating a fresh lowering says what is wrong with it.
    let compacted =
        catch_unwind(AssertUnwindSafe(|| naga::compact::compact(&mut naga_module, naga::compact::KeepUnused::Yes)));
    if compacted.is_err() {
        let fresh = lower::lower(module, entries).module;
        validate(&fresh, file)?;
        return Err(internal(file, Span::default(), "naga's compaction panicked on a valid module".into()));
    }
    let info = validate(&naga_module, file)?;
    Ok(Built { module: naga_module, info, resources: lowered.resources })
}

/// Runs naga's validator with every check, turning failures into diagnostics.
pub fn validate(module: &naga::Module, file: FileId) -> Result<naga::valid::ModuleInfo, Diagnostic> {
    let mut validator =
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all());
    match catch_unwind(AssertUnwindSafe(|| validator.validate(module).map_err(Box::new))) {
        Ok(Ok(info)) => Ok(info),
        Ok(Err(e)) => {
            let span =
                e.spans().next().and_then(|(s, _)| s.to_range()).map_or(Span::default(), |r| Span::new(r.start, r.end));
            let labels: Vec<String> = e.spans().map(|(_, l)| l.clone()).filter(|l| !l.is_empty()).collect();
            let mut d = internal(file, span, format!("naga rejected the lowered module: {}", describe(e.as_inner())));
            for l in labels {
                d = d.with_note(format!("naga: {l}"));
            }
            Err(d)
        }
        Err(_) => Err(internal(file, Span::default(), "the naga validator panicked".into())),
    }
}

/// Runs one naga writer, turning its errors and panics into diagnostics.
pub fn write(built: &Built, target: Target, entry: Option<&str>, file: FileId) -> Result<Output, Diagnostic> {
    let run = || -> Result<Output, String> {
        match target {
            Target::Wgsl => {
                naga::back::wgsl::write_string(&built.module, &built.info, naga::back::wgsl::WriterFlags::empty())
                    .map(Output::Text)
                    .map_err(|e| describe(&e))
            }
            Target::Spirv => {
                let options = naga::back::spv::Options::default();
                naga::back::spv::write_vec(&built.module, &built.info, &options, None)
                    .map(Output::Binary)
                    .map_err(|e| describe(&e))
            }
            Target::Glsl => {
                let fragment = fragment_name(built, entry)?;
                let options = naga::back::glsl::Options {
                    version: naga::back::glsl::Version::Desktop(450),
                    ..Default::default()
                };
                let pipeline = naga::back::glsl::PipelineOptions {
                    shader_stage: naga::ShaderStage::Fragment,
                    entry_point: fragment,
                    multiview: None,
                };
                let mut text = String::new();
                let mut writer = naga::back::glsl::Writer::new(
                    &mut text,
                    &built.module,
                    &built.info,
                    &options,
                    &pipeline,
                    naga::proc::BoundsCheckPolicies::default(),
                )
                .map_err(|e| describe(&e))?;
                writer.write().map_err(|e| describe(&e))?;
                Ok(Output::Text(text))
            }
            Target::Msl => write_msl(built).map(|(text, _)| Output::Text(text)).map_err(|e| describe(&e)),
            Target::Hlsl => write_hlsl(built).map(|(text, _)| Output::Text(text)).map_err(|e| describe(&e)),
        }
    };
    match catch_unwind(AssertUnwindSafe(run)) {
        Ok(Ok(out)) => Ok(out),
        Ok(Err(msg)) => Err(internal(file, Span::default(), format!("the {target:?} writer failed: {msg}"))),
        Err(_) => Err(internal(file, Span::default(), format!("the {target:?} writer panicked"))),
    }
}

/// The fragment entry point for GLSL, which writes one stage of one entry point.
fn fragment_name(built: &Built, entry: Option<&str>) -> Result<String, String> {
    match (entry, built.resources.as_slice()) {
        (_, [one]) => Ok(one.fragment.clone()),
        (Some(name), all) => all
            .iter()
            .find(|r| r.name == name)
            .map(|r| r.fragment.clone())
            .ok_or_else(|| format!("no entry point `{name}`")),
        (None, _) => Err("GLSL holds one entry point per file: choose one with --entry".into()),
    }
}

/// Metal's argument slots for every fragment entry point: `[[buffer(0)]]` the
/// globals, `[[buffer(1)]]` the parameter block, and the k-th texture
/// parameter (in the reflection's order) at `[[texture(k)]]` with its sampler
/// at `[[sampler(k)]]` (docs/EMBEDDING.md).
fn msl_bindings(built: &Built) -> naga::back::msl::EntryPointResourceMap {
    use naga::back::msl::{BindSamplerTarget, BindTarget, EntryPointResources};
    let at = |binding: u32| naga::ResourceBinding { group: GROUP, binding };
    let buffer = |slot: u8| BindTarget { buffer: Some(slot), ..Default::default() };
    built
        .resources
        .iter()
        .map(|r| {
            let mut resources = naga::back::msl::BindingMap::new();
            resources.insert(at(GLOBALS_BINDING), buffer(0));
            if let Some(b) = r.params_binding {
                resources.insert(at(b), buffer(1));
            }
            for (k, &(_, texture, sampler)) in r.textures.iter().enumerate() {
                let slot = u8::try_from(k).unwrap_or(u8::MAX);
                resources.insert(at(texture), BindTarget { texture: Some(slot), ..Default::default() });
                let s = BindTarget { sampler: Some(BindSamplerTarget::Resource(slot)), ..Default::default() };
                resources.insert(at(sampler), s);
            }
            (r.fragment.clone(), EntryPointResources { resources, immediates_buffer: None, sizes_buffer: None })
        })
        .collect()
}

/// MSL 2.4 with the argument slots of [`msl_bindings`], and what the writer says of its entry points.
fn write_msl(built: &Built) -> Result<(String, naga::back::msl::TranslationInfo), naga::back::msl::Error> {
    let options = naga::back::msl::Options {
        lang_version: (2, 4),
        per_entry_point_map: msl_bindings(built),
        // Every resource has a slot; a missing one is an error, never a placeholder.
        fake_missing_bindings: false,
        ..Default::default()
    };
    naga::back::msl::write_string(&built.module, &built.info, &options, &naga::back::msl::PipelineOptions::default())
}

/// HLSL (shader model 5.1), and what the writer says of its entry points.
fn write_hlsl(built: &Built) -> Result<(String, naga::back::hlsl::ReflectionInfo), naga::back::hlsl::Error> {
    let options = naga::back::hlsl::Options { fake_missing_bindings: true, ..Default::default() };
    let mut text = String::new();
    let pipeline = naga::back::hlsl::PipelineOptions::default();
    let info = naga::back::hlsl::Writer::new(&mut text, &options, &pipeline).write(&built.module, &built.info, None)?;
    Ok((text, info))
}

/// The names the MSL and HLSL writers give each entry point of `built`, by
/// its naga name (`None` where a writer failed). They rename their own
/// reserved words; the tests check that the `fs_` fragment entry points keep
/// the name the reflection gives them in every language.
pub fn foreign_entry_names(built: &Built) -> Vec<(String, Option<String>, Option<String>)> {
    let msl: Vec<Option<String>> = match catch_unwind(AssertUnwindSafe(|| write_msl(built))) {
        Ok(Ok((_, info))) => info.entry_point_names.into_iter().map(Result::ok).collect(),
        _ => Vec::new(),
    };
    let hlsl: Vec<Option<String>> = match catch_unwind(AssertUnwindSafe(|| write_hlsl(built))) {
        Ok(Ok((_, info))) => info.entry_point_names.into_iter().map(Result::ok).collect(),
        _ => Vec::new(),
    };
    built
        .module
        .entry_points
        .iter()
        .enumerate()
        .map(|(k, ep)| (ep.name.clone(), msl.get(k).cloned().flatten(), hlsl.get(k).cloned().flatten()))
        .collect()
}
