//! The Patina standard library: modules written in Patina, embedded at build
//! time so the compiler never reads files. A program imports them with `use`,
//! for example `use noise::{fbm};` or `use std::math::{remap};`.

/// Every module: its name and its source.
pub const MODULES: &[(&str, &str)] = &[
    ("math", include_str!("../math.ptn")),
    ("hash", include_str!("../hash.ptn")),
    ("noise", include_str!("../noise.ptn")),
    ("cellular", include_str!("../cellular.ptn")),
    ("color", include_str!("../color.ptn")),
    ("pattern", include_str!("../pattern.ptn")),
    ("tex", include_str!("../tex.ptn")),
    ("surface", include_str!("../surface.ptn")),
    ("scene", include_str!("../scene.ptn")),
];

/// The source of the module called `name`, if there is one.
pub fn source(name: &str) -> Option<&'static str> {
    MODULES.iter().find(|(n, _)| *n == name).map(|(_, s)| *s)
}
