//! The scene renderer's options, as the command line and example headers
//! give them, turned into the entry point to render (see
//! `patina_compiler::scene`, which builds it).
//!
//! - `--scene sphere|plane|cube|torus|quad` renders a material on a shape;
//! - `--camera EYE` or `--camera eye=X,Y,Z:target=X,Y,Z:fov=DEG`;
//! - `--light KIND[:key=value]...` (repeatable), KIND `directional`, `point`
//!   or `spot`; keys `pos`, `dir`, `color` (a colour or `#rrggbb`),
//!   `intensity` (multiplies the colour), `cone=INNER,OUTER` (degrees) and
//!   `filter=ENTRY` (a gobo for a spot, a cube map for a point light);
//! - `--ambient R,G,B`, `--background R,G,B`;
//! - `--channel NAME` bakes one channel of a material flat instead;
//!   `--scene flat` renders the material's flat preview (base colour and
//!   alpha), as with no options.
//!
//! An example declares the same in comment lines: `// scene: sphere`,
//! `// camera: ...`, `// light: ...` (one per light), `// ambient: ...`,
//! `// background: ...`, `// channel: ...`. Options given on the command line
//! replace the declared ones of the same kind.

use crate::error::Error;
use patina_compiler::ast::EntryKind;
pub use patina_compiler::directives::SceneOptions;
use patina_compiler::scene::{compose_channel, compose_scene, Camera, Light, LightKind, Scene, Shape};
use patina_compiler::tir::Module;

/// Three numbers `X,Y,Z` or a colour `#rrggbb` (see [`crate::render::parse_floats`]).
fn vec3(text: &str, what: &str) -> Result<[f32; 3], String> {
    match crate::render::parse_floats(text, 3).map_err(|e| format!("{what}: {e}"))?[..] {
        [x, y, z] => Ok([x, y, z]),
        _ => Err(format!("{what}: `{text}` is not three numbers")),
    }
}

fn number(text: &str, what: &str) -> Result<f32, String> {
    text.trim().parse::<f32>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("{what}: `{text}` is not a number"))
}

/// `key=value` fields separated by `:`.
fn fields(text: &str) -> impl Iterator<Item = Result<(&str, &str), String>> {
    text.split(':')
        .filter(|f| !f.trim().is_empty())
        .map(|f| f.split_once('=').map(|(k, v)| (k.trim(), v.trim())).ok_or_else(|| format!("`{f}` is not KEY=VALUE")))
}

/// `EYE` or `eye=X,Y,Z:target=X,Y,Z:fov=DEG`, over the shape's default camera.
pub(crate) fn parse_camera(text: &str, default: Camera) -> Result<Camera, String> {
    let mut c = default;
    let shorthand = !text.contains('=');
    if shorthand {
        c.eye = vec3(text, "camera")?;
    }
    for f in fields(text).filter(|_| !shorthand) {
        let (k, v) = f.map_err(|e| format!("camera: {e}"))?;
        match k {
            "eye" => c.eye = vec3(v, "camera eye")?,
            "target" => c.target = vec3(v, "camera target")?,
            "fov" => c.fov = number(v, "camera fov")?,
            _ => return Err(format!("camera: unknown key `{k}`; the keys are eye, target, fov")),
        }
    }
    // The scene's values are checked where every scene is built, `compose_scene`.
    Ok(c)
}

/// `KIND[:key=value]...`: see the module documentation.
pub(crate) fn parse_light(text: &str) -> Result<Light, String> {
    let (kind, rest) = text.split_once(':').unwrap_or((text, ""));
    let kind = match kind.trim() {
        "directional" | "sun" => LightKind::Directional,
        "point" => LightKind::Point,
        "spot" => LightKind::Spot,
        other => return Err(format!("light: unknown kind `{other}`; the kinds are directional, point, spot")),
    };
    let mut l = Light {
        kind,
        position: [0.0, 2.0, 2.0],
        direction: [0.0, -1.0, -1.0],
        color: [1.0; 3],
        cone: [20.0, 30.0],
        filter: None,
    };
    let mut intensity = 1.0;
    for f in fields(rest) {
        let (k, v) = f.map_err(|e| format!("light: {e}"))?;
        match k {
            "pos" | "position" => l.position = vec3(v, "light position")?,
            "dir" | "direction" => l.direction = vec3(v, "light direction")?,
            "color" | "colour" => l.color = vec3(v, "light color")?,
            "intensity" => intensity = number(v, "light intensity")?,
            "cone" => {
                let c: Vec<&str> = v.split(',').collect();
                let [inner, outer] = c[..] else { return Err(format!("light cone: `{v}` is not INNER,OUTER")) };
                l.cone = [number(inner, "light cone")?, number(outer, "light cone")?];
            }
            "filter" | "gobo" | "cube" => l.filter = Some(v.to_string()),
            _ => {
                return Err(format!("light: unknown key `{k}`; the keys are pos, dir, color, intensity, cone, filter"))
            }
        }
    }
    l.color = l.color.map(|c| c * intensity);
    Ok(l)
}

/// The entry point to render for entry `entry` of `module` at `width` x
/// `height`: a material wrapped in a scene or a channel bake as `options`
/// say (a new module and index), or `None` to render the entry as it is.
/// Scene and channel options on an entry that is not a material are an error.
pub(crate) fn prepare(
    module: &Module,
    entry: usize,
    options: &SceneOptions,
    width: u32,
    height: u32,
) -> Result<Option<(Module, usize)>, Error> {
    let ep = module.entry_points.get(entry).ok_or_else(|| Error::Request("no such entry point".into()))?;
    if options.is_flat() {
        return Ok(None);
    }
    if ep.kind != EntryKind::Material {
        return Err(Error::Request(format!("`{}` is not a material: --scene and --channel render materials", ep.name)));
    }
    if let Some(channel) = &options.channel {
        if options.scene.as_deref().is_some_and(|s| s != "flat") {
            return Err(Error::Request("choose --scene or --channel, not both".into()));
        }
        return Ok(Some(compose_channel(module, &ep.name, channel)?));
    }
    let shape_name = options.scene.as_deref().unwrap_or_default();
    let shape = Shape::from_name(shape_name).ok_or_else(|| {
        let names: Vec<&str> = Shape::ALL.iter().map(|s| s.name()).collect();
        Error::Request(format!("unknown scene `{shape_name}`; the shapes are: {}", names.join(", ")))
    })?;
    let mut scene = Scene::new(shape);
    if let Some(c) = &options.camera {
        scene.camera = parse_camera(c, scene.camera.clone()).map_err(Error::Request)?;
    }
    if !options.lights.is_empty() {
        scene.lights =
            options.lights.iter().map(|l| parse_light(l)).collect::<Result<_, _>>().map_err(Error::Request)?;
    }
    if let Some(a) = &options.ambient {
        scene.ambient = vec3(a, "ambient").map_err(Error::Request)?;
    }
    if let Some(b) = &options.background {
        scene.background = vec3(b, "background").map_err(Error::Request)?;
    }
    scene.aspect = width as f32 / height.max(1) as f32;
    Ok(Some(compose_scene(module, &ep.name, &scene)?))
}
