//! The names a host sees: the callable function, the fragment entry point, the
//! parameter block and its fields. Each is spelled the same in WGSL, MSL, GLSL
//! and HLSL, so that the reflection can name them once.
//!
//! Every naga writer passes each name through its `Namer`: it folds `__` to
//! `_`, drops trailing underscores, appends `_` to a name that ends in a digit
//! or is one of *that language's* reserved words, and prefixes `gen_` to a name
//! that starts with one of its reserved prefixes. The rename for a reserved word
//! therefore differs between languages (`kernel` stays `kernel` in WGSL and
//! becomes `kernel_` in MSL). [`host_name`] picks, before any writer runs, a
//! name that every writer keeps: the folded name, with a suffix when the name
//! is reserved in *any* language and `gen_` when it starts with any reserved
//! prefix. Only the trailing `_` for a final digit is left to the writers, and
//! that rule is the same in all of them.
//!
//! naga keeps its MSL, GLSL and HLSL word lists private; `reserved_words.txt`
//! holds a copy taken from naga's source, and `tests/backends.rs` checks that
//! copy against the naga the build uses and every word against each writer's
//! output (`PATINA_BLESS=1` rewrites it).

use std::collections::HashSet;
use std::sync::LazyLock;

/// The copied word lists: `[section]` lines, then one word per line.
pub const RESERVED_WORDS: &str = include_str!("reserved_words.txt");

/// The prefixes that the writers' namers reserve (passed to `Namer::reset` in
/// naga's WGSL, MSL, GLSL and HLSL writers).
pub const RESERVED_PREFIXES: &[&str] = &[
    // WGSL
    "__",
    "_naga",
    // MSL
    "clamped_lod_e",
    "ray_query_get_intersection",
    "naga_query_init_tracker_for_",
    "naga_query_tmax_tracker_for_",
    // GLSL
    "gl_",
    "_group",
    "_immediates_binding_",
    // HLSL
    "__dynamic_buffer_offsets",
    "LoadedStorageValueFrom",
    "naga_",
];

/// One section of [`RESERVED_WORDS`].
pub fn section(name: &str) -> impl Iterator<Item = &'static str> + '_ {
    let header = format!("[{name}]");
    RESERVED_WORDS
        .lines()
        .skip_while(move |l| *l != header)
        .skip(1)
        .take_while(|l| !l.starts_with('['))
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
}

struct Reserved {
    exact: HashSet<&'static str>,
    /// HLSL's words that FXC reserves in any case, lower-cased.
    any_case: HashSet<String>,
}

static RESERVED: LazyLock<Reserved> = LazyLock::new(|| {
    let mut exact: HashSet<&'static str> = HashSet::new();
    exact.extend(naga::keywords::wgsl::RESERVED.iter().copied());
    exact.extend(naga::keywords::wgsl::BUILTIN_IDENTIFIERS.iter().copied());
    for lang in ["msl", "glsl", "hlsl"] {
        exact.extend(section(lang));
    }
    let any_case = section("hlsl-any-case").map(str::to_ascii_lowercase).collect();
    Reserved { exact, any_case }
});

/// Whether some writer renames `name` as a reserved word or prefix of its language.
pub fn reserved_anywhere(name: &str) -> bool {
    let r = &*RESERVED;
    r.exact.contains(name)
        || r.any_case.contains(&name.to_ascii_lowercase())
        || RESERVED_PREFIXES.iter().any(|p| name.starts_with(p))
}

/// What a name is, for the suffix a reserved one gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NameKind {
    /// A function or entry point: a reserved word gets `_fn` (`filter` -> `filter_fn`).
    Function,
    /// A field of the parameter block: a reserved word gets `_field`.
    Field,
}

/// `name` as every naga writer keeps it (module docs): `t2` -> `t2_`,
/// `filter` -> `filter_fn`, `a__b` -> `a_b`, `gl_x` -> `gen_gl_x`.
pub fn host_name(name: &str, kind: NameKind) -> String {
    // Fold runs of `_` as naga's `Namer::sanitize` does, and drop trailing ones.
    let mut base = String::with_capacity(name.len() + 6);
    for c in name.chars() {
        if !(c == '_' && base.ends_with('_')) {
            base.push(c);
        }
    }
    let trimmed = base.trim_end_matches('_').len();
    base.truncate(trimmed);
    if base.is_empty() {
        base.push_str("unnamed");
    }
    if RESERVED_PREFIXES.iter().any(|p| base.starts_with(p)) {
        base.insert_str(0, "gen_");
    }
    if reserved_anywhere(&base) {
        base.push_str(match kind {
            NameKind::Function => "_fn",
            NameKind::Field => "_field",
        });
    }
    if base.ends_with(|c: char| c.is_ascii_digit()) {
        base.push('_');
    }
    base
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_every_writer_keeps() {
        assert_eq!(host_name("marble", NameKind::Function), "marble");
        assert_eq!(host_name("t2", NameKind::Function), "t2_");
        assert_eq!(host_name("filter", NameKind::Function), "filter_fn");
        assert_eq!(host_name("kernel", NameKind::Function), "kernel_fn");
        assert_eq!(host_name("half", NameKind::Field), "half_field");
        assert_eq!(host_name("a__b_", NameKind::Function), "a_b");
        assert_eq!(host_name("gl_x", NameKind::Function), "gen_gl_x");
        assert_eq!(host_name("Pass", NameKind::Function), "Pass_fn");
    }

    #[test]
    fn every_section_is_filled() {
        for s in ["msl", "glsl", "hlsl", "hlsl-any-case"] {
            assert!(section(s).count() >= 8, "section {s} is empty");
        }
    }
}
