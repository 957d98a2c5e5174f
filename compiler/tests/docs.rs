//! Doc comments reach the typed IR, for the reference and the gallery.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use patina_compiler::{check, NoModules};

#[test]
fn doc_comments_attach_to_items_and_parameters() {
    let src = "
/// Adds one.
/// Second line.
pub fn inc(x: float) -> float { x + 1.0 }

/// A layer.
struct Layer {
    /// Its colour.
    tint: color,
}

/// Stripes across the texture.
texture stripes(
    /// How many stripes.
    count: float = 8.0,
    // An ordinary comment is not documentation.
    width: float = 0.5,
) -> float {
    let l = Layer(#ffffff);
    inc(step(width, fract(uv.x * count))) * l.tint.r
}
";
    let c = check("docs.ptn", src, &mut NoModules);
    assert!(!c.has_errors(), "{}", c.render());
    let m = &c.module;
    let ep = m.entry_point("stripes").expect("entry point");
    assert_eq!(ep.doc.as_deref(), Some("Stripes across the texture."));
    assert_eq!(ep.params[0].doc.as_deref(), Some("How many stripes."));
    assert_eq!(ep.params[1].doc, None);
    let inc = m.functions.iter().find(|(_, f)| f.name == "inc").expect("inc").1;
    assert_eq!(inc.doc.as_deref(), Some("Adds one.\nSecond line."));
    let layer = m.structs.iter().next().expect("struct").1;
    assert_eq!(layer.doc.as_deref(), Some("A layer."));
    assert_eq!(layer.fields[0].doc.as_deref(), Some("Its colour."));
}
