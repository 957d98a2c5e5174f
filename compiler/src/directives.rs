//! Directives: the `// KEY: value` comment lines a source file may carry for
//! the tools that render it.
//!
//! They are part of the source file format (see `docs/LANGUAGE.md`): the
//! command line, the gallery and the test suites read them, and so can any
//! host, through [`Directives::parse`]. To the language they are comments;
//! only lines whose first word after `//` is one of [`KEYS`] followed by a
//! colon are directives, so `// note: ...` stays an ordinary comment, and
//! doc comments (`///`) never are directives.
//!
//! | key | value | meaning |
//! | --- | --- | --- |
//! | `bind` | `NAME=PATH` | the image bound to texture parameter `NAME`, a path relative to the source file |
//! | `tolerance` | `NUMBER REASON` | a wider CPU/GPU tolerance, with the reason it is needed |
//! | `scene` | a shape or `flat` | how a material is shown |
//! | `camera` | `X,Y,Z` or `eye=..:target=..:fov=..` | the scene's camera |
//! | `light` | `KIND[:key=value]...` | one light of the scene (repeatable) |
//! | `ambient`, `background` | `R,G,B` | the scene's ambient light and background |
//! | `channel` | a channel name | bake one channel of a material flat |
//! | `expect` | codes (`E0200 W0001`) or `at(U, V) = VALUES +- TOL` | a test case's expectation (read by the test harness) |
//!
//! A key given twice keeps its last value, except `bind` (one line per
//! texture), `light` (one line per light) and `expect`. The values are
//! checked here only as far as their form goes (a `bind` needs `=`, a
//! tolerance a positive number and a reason); what they name is checked by
//! whoever uses them.

/// Every directive key, in the order of the table above.
pub const KEYS: &[&str] =
    &["bind", "tolerance", "scene", "camera", "light", "ambient", "background", "channel", "expect"];

/// One directive line, as written.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Directive {
    /// The key, one of [`KEYS`].
    pub key: String,
    /// The value after the colon, trimmed.
    pub value: String,
    /// The line, counted from 1.
    pub line: usize,
}

/// A `// bind: NAME=PATH` line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Binding {
    pub parameter: String,
    /// As written: relative to the source file's directory.
    pub path: String,
    pub line: usize,
}

/// A `// tolerance: NUMBER REASON` line.
#[derive(Clone, Debug, PartialEq)]
pub struct Tolerance {
    /// The largest error accepted per channel.
    pub max_abs: f32,
    /// Why the default is not enough.
    pub reason: String,
    pub line: usize,
}

/// How a material is shown: a scene (shape, camera, lights) or a channel
/// bake, as its scene directives declare it and the command line's
/// `--scene`, `--camera`, `--light`, `--ambient`, `--background` and
/// `--channel` give it. All empty for the flat preview. The values are
/// text, as written; the runtime parses them when it builds the scene.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SceneOptions {
    /// A shape: sphere, plane, cube, torus, quad (or flat).
    pub scene: Option<String>,
    /// The camera: EYE as X,Y,Z, or eye=X,Y,Z:target=X,Y,Z:fov=DEGREES.
    pub camera: Option<String>,
    /// The lights, each KIND[:key=value]... with KIND directional, point or spot.
    pub lights: Vec<String>,
    /// Ambient light, R,G,B.
    pub ambient: Option<String>,
    /// Where rays miss the shape, R,G,B.
    pub background: Option<String>,
    /// A channel to bake flat: base_color, alpha, metallic, roughness, normal, emission, occlusion, shadow.
    pub channel: Option<String>,
}

impl SceneOptions {
    /// These options, with those of `over` replacing them where given. A
    /// scene given replaces a declared channel and a channel given a declared
    /// scene: they are two ways of rendering a material.
    pub fn overridden_by(&self, over: &SceneOptions) -> SceneOptions {
        let (scene, channel) = match (&over.scene, &over.channel) {
            (None, None) => (self.scene.clone(), self.channel.clone()),
            (s, c) => (s.clone(), c.clone()),
        };
        SceneOptions {
            scene,
            camera: over.camera.clone().or_else(|| self.camera.clone()),
            lights: if over.lights.is_empty() { self.lights.clone() } else { over.lights.clone() },
            ambient: over.ambient.clone().or_else(|| self.ambient.clone()),
            background: over.background.clone().or_else(|| self.background.clone()),
            channel,
        }
    }

    /// Whether any option other than the scene and the channel is given.
    pub fn has_scene_details(&self) -> bool {
        self.camera.is_some() || !self.lights.is_empty() || self.ambient.is_some() || self.background.is_some()
    }

    /// Whether these options show the entry as it is: no channel, and no
    /// scene or the scene `flat`.
    pub fn is_flat(&self) -> bool {
        self.channel.is_none() && self.scene.as_deref().is_none_or(|s| s == "flat")
    }
}

/// A directive whose value has the wrong form.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DirectiveError {
    /// The line, counted from 1.
    pub line: usize,
    pub message: String,
}

impl std::fmt::Display for DirectiveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "line {}: {}", self.line, self.message)
    }
}

impl std::error::Error for DirectiveError {}

/// Every directive of a source file, read once.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Directives {
    /// All directive lines in order, whatever their key.
    pub all: Vec<Directive>,
    pub bindings: Vec<Binding>,
    pub tolerance: Option<Tolerance>,
    /// The scene directives: how a material is shown.
    pub scene: SceneOptions,
}

/// The key and value of a directive line, or `None` for any other line.
fn directive_of(line: &str) -> Option<(&'static str, &str)> {
    let rest = line.trim().strip_prefix("//")?;
    if rest.starts_with('/') {
        return None;
    }
    let rest = rest.trim_start();
    KEYS.iter().find_map(|key| Some((*key, rest.strip_prefix(key)?.strip_prefix(':')?.trim())))
}

impl Directives {
    /// Reads the directives of `source`; a `bind` without `=` or a tolerance
    /// without a positive number and a reason is an error.
    pub fn parse(source: &str) -> Result<Directives, DirectiveError> {
        let mut d = Directives::default();
        for (n, text) in source.lines().enumerate() {
            let Some((key, value)) = directive_of(text) else { continue };
            let line = n + 1;
            let err = |message: String| DirectiveError { line, message };
            let owned = || Some(value.to_string());
            match key {
                "bind" => {
                    let (name, path) = value
                        .split_once('=')
                        .map(|(n, p)| (n.trim(), p.trim()))
                        .filter(|(n, p)| !n.is_empty() && !p.is_empty())
                        .ok_or_else(|| err(format!("`// bind:` takes NAME=PATH, got `{value}`")))?;
                    d.bindings.push(Binding { parameter: name.to_string(), path: path.to_string(), line });
                }
                "tolerance" => {
                    let (num, reason) = value.split_once(char::is_whitespace).unwrap_or((value, ""));
                    let max_abs = num
                        .parse::<f32>()
                        .ok()
                        .filter(|v| v.is_finite() && *v > 0.0)
                        .ok_or_else(|| err(format!("`{num}` is not a positive tolerance")))?;
                    let reason = reason.trim();
                    if reason.is_empty() {
                        return Err(err("a tolerance needs a reason after the number".into()));
                    }
                    d.tolerance = Some(Tolerance { max_abs, reason: reason.to_string(), line });
                }
                "scene" => d.scene.scene = owned(),
                "camera" => d.scene.camera = owned(),
                "light" => d.scene.lights.push(value.to_string()),
                "ambient" => d.scene.ambient = owned(),
                "background" => d.scene.background = owned(),
                "channel" => d.scene.channel = owned(),
                // Read by the test harness, through `all`.
                _ => {}
            }
            d.all.push(Directive { key: key.to_string(), value: value.to_string(), line });
        }
        Ok(d)
    }

    /// The values of every line with `key`, in order.
    pub fn values<'d>(&'d self, key: &'d str) -> impl Iterator<Item = &'d str> + 'd {
        self.all.iter().filter(move |d| d.key == key).map(|d| d.value.as_str())
    }

    /// The path `// bind:` names for texture parameter `parameter`: the last line naming it.
    pub fn binding(&self, parameter: &str) -> Option<&Binding> {
        self.bindings.iter().rev().find(|b| b.parameter == parameter)
    }
}

#[cfg(test)]
#[allow(clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn reads_each_kind() {
        let src = "/// doc\n// bind: img = images/a.png\n// tolerance: 2e-3 because\n// scene: sphere\n\
                   // light: point:pos=0,1,0\n  // light: sun\n// note: a comment\n///tolerance: 1 doc\n";
        let d = Directives::parse(src).expect("valid");
        assert_eq!(d.bindings, vec![Binding { parameter: "img".into(), path: "images/a.png".into(), line: 2 }]);
        assert_eq!(d.tolerance, Some(Tolerance { max_abs: 2e-3, reason: "because".into(), line: 3 }));
        assert_eq!(d.scene.scene.as_deref(), Some("sphere"));
        assert_eq!(d.scene.lights, vec!["point:pos=0,1,0".to_string(), "sun".to_string()]);
        assert_eq!(d.all.len(), 5);
    }

    #[test]
    fn refuses_malformed_values() {
        assert_eq!(Directives::parse("\n// bind: img").map_err(|e| e.line), Err(2));
        assert!(Directives::parse("// tolerance: 1e-3").is_err());
        assert!(Directives::parse("// tolerance: -1 why").is_err());
        assert!(Directives::parse("// tolerance: nan why").is_err());
    }

    #[test]
    fn last_scene_value_wins() {
        let d = Directives::parse("// scene: sphere\n// scene: plane\n").expect("valid");
        assert_eq!(d.scene.scene.as_deref(), Some("plane"));
        assert_eq!(d.values("scene").collect::<Vec<_>>(), ["sphere", "plane"]);
    }
}
