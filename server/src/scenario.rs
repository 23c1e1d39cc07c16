//! Scenario files: a session written down. A name, how long to run, and a
//! timed list of commands, each exactly a `twill.v1.ClientMessage` in the
//! proto3 JSON mapping (field names as in the `.proto` or lowerCamelCase,
//! enum values by name), in TOML or JSON. `twill bake` and `twill export`
//! run them offline; `server/scenarios/` has examples.
//!
//! ```toml
//! name = "drape over a sphere"
//! seconds = 3.0
//!
//! [[command]]
//! at_s = 0.0
//! create_fabric = { warp_count = 64, weft_count = 64, placement = { kind = "PLACEMENT_KIND_FLAT", origin = { x = -0.16, y = 0.8, z = 0.16 } } }
//!
//! [[command]]
//! add_collider = { collider = { sphere = { center = { y = 0.5 }, radius = 0.15 }, friction = 0.5 } }
//! ```

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;
use twill_proto::v1 as pb;

use crate::api;

/// Longest scenario, simulated seconds.
pub const MAX_SECONDS: f64 = 3600.0;

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Simulated seconds to run.
    pub seconds: f64,
    /// Ticks per simulated second (default 60).
    #[serde(default = "default_rate")]
    pub tick_rate_hz: f32,
    /// The solver: `capped` (the default) or `faithful`.
    #[serde(default)]
    pub solver: twill_sim::Method,
    /// Bodies the commands may place as colliders by name
    /// (`add_collider = { collider = { mesh = { body = "NAME" } } }`).
    #[serde(default, rename = "body")]
    pub bodies: Vec<BodySource>,
    /// In order of `at_s`; commands at the same time in file order.
    #[serde(default, rename = "command")]
    pub commands: Vec<Timed>,
    /// The folder body paths are relative to (the scenario file's).
    #[serde(skip)]
    pub base: PathBuf,
}

/// A body of a scenario: a mesh file (glb, gltf or obj, metres, y up;
/// relative to the scenario file) or twill's mannequin.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySource {
    pub name: String,
    #[serde(default)]
    pub path: Option<PathBuf>,
    #[serde(default)]
    pub mannequin: bool,
    /// The mannequin's arms, degrees out from straight down (its own pose
    /// about 13°; `mannequin::TRYON_ARMS_DEG`, 42, dresses a T-shirt).
    #[serde(default)]
    pub arms_deg: Option<f32>,
    /// The distance grid's cell, m (default 4 mm).
    #[serde(default)]
    pub cell_m: Option<f32>,
}

fn default_rate() -> f32 {
    60.0
}

/// One command and when it is sent.
#[derive(Clone, Debug)]
pub struct Timed {
    /// Simulated time it is applied at, s (before that tick is stepped).
    pub at_s: f64,
    pub message: pb::ClientMessage,
    /// A `create_garment`'s `pattern_file` (relative to the scenario file),
    /// read into its `pattern_json` when the scenario loads.
    pub pattern_file: Option<PathBuf>,
}

/// By hand rather than `#[serde(flatten)]`: a flattened struct silently
/// skips keys it does not know, and a misspelt command must be an error.
impl<'de> Deserialize<'de> for Timed {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Timed, D::Error> {
        use serde::de::Error;
        let mut map = serde_json::Map::<String, serde_json::Value>::deserialize(d)?;
        let at_s = match map.remove("at_s") {
            None => 0.0,
            Some(v) => v
                .as_f64()
                .ok_or_else(|| D::Error::custom(format!("at_s = {v}: expected seconds")))?,
        };
        let pattern_file = match map
            .get_mut("create_garment")
            .and_then(|g| g.as_object_mut())
            .and_then(|g| g.remove("pattern_file"))
        {
            None => None,
            Some(serde_json::Value::String(p)) => Some(PathBuf::from(p)),
            Some(v) => {
                return Err(D::Error::custom(format!(
                    "create_garment.pattern_file = {v}: expected a path"
                )));
            }
        };
        let message = pb::ClientMessage::deserialize(serde_json::Value::Object(map))
            .map_err(D::Error::custom)?;
        Ok(Timed {
            at_s,
            message,
            pattern_file,
        })
    }
}

impl Scenario {
    /// Reads a `.toml` or `.json` scenario and checks every command the way
    /// the API would.
    pub fn load(path: &Path) -> Result<Scenario> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let scenario: Scenario = match path.extension().and_then(|e| e.to_str()) {
            Some("json") => serde_json::from_str(&text)
                .with_context(|| format!("parsing {}", path.display()))?,
            Some("toml") => {
                toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?
            }
            _ => bail!("{}: a scenario is a .toml or .json file", path.display()),
        };
        let mut scenario = scenario;
        scenario.base = path.parent().map(Path::to_owned).unwrap_or_default();
        for (i, c) in scenario.commands.iter_mut().enumerate() {
            if let (Some(file), Some(pb::client_message::Command::CreateGarment(g))) =
                (&c.pattern_file, &mut c.message.command)
            {
                let at = scenario.base.join(file);
                g.pattern_json = std::fs::read_to_string(&at).with_context(|| {
                    format!("command[{i}]: create_garment.pattern_file {}", at.display())
                })?;
            }
        }
        scenario
            .validate()
            .with_context(|| format!("in {}", path.display()))?;
        Ok(scenario)
    }

    /// Reads and builds each of the scenario's bodies, each with its skin
    /// where it has one (the mannequin's own; a glTF file's).
    pub fn load_bodies(&self) -> Result<Vec<(twill_sim::Body, Option<twill_sim::body::Skin>)>> {
        use twill_sim::body::{Body, DEFAULT_CELL_M, mannequin};
        self.bodies
            .iter()
            .map(|b| {
                if b.arms_deg.is_some() && !b.mannequin {
                    bail!("body {:?}: arms_deg is for the mannequin", b.name);
                }
                let (mesh, skin) = match (&b.path, b.mannequin) {
                    (None, true) => {
                        let arms = b.arms_deg.unwrap_or(mannequin::ARMS_DEG);
                        if !mannequin::ARMS_RANGE_DEG.contains(&arms) {
                            bail!("body {:?}: arms_deg {arms} is outside 0..=90", b.name);
                        }
                        let mesh = mannequin::mesh_with_arms(mannequin::CELL_M, arms)?;
                        let skin = mannequin::skin_with_arms(&mesh, arms)?;
                        (mesh, Some(skin))
                    }
                    (Some(p), false) => {
                        let path = self.base.join(p);
                        let bytes = std::fs::read(&path).with_context(|| {
                            format!("body {:?}: reading {}", b.name, path.display())
                        })?;
                        let (mesh, _, _, skin) = crate::body::read_skinned_body(&bytes)
                            .with_context(|| format!("body {:?}: {}", b.name, path.display()))?;
                        (mesh, skin)
                    }
                    _ => bail!(
                        "body {:?}: give a path or mannequin = true, not both",
                        b.name
                    ),
                };
                let body = Body::new(&b.name, mesh, b.cell_m.unwrap_or(DEFAULT_CELL_M))?;
                Ok((body, skin))
            })
            .collect()
    }

    pub fn validate(&self) -> Result<()> {
        if !(self.seconds > 0.0 && self.seconds <= MAX_SECONDS) {
            bail!("seconds = {} is outside (0, {MAX_SECONDS}]", self.seconds);
        }
        if !api::TICK_RATE_RANGE.contains(&self.tick_rate_hz) {
            bail!("tick_rate_hz = {} is outside 1..=240", self.tick_rate_hz);
        }
        for (i, c) in self.commands.iter().enumerate() {
            if !(c.at_s >= 0.0 && c.at_s <= self.seconds) {
                bail!(
                    "command[{i}]: at_s = {} is outside 0..={}",
                    c.at_s,
                    self.seconds
                );
            }
            let cmd = api::validate(&c.message)
                .map_err(|e| anyhow::anyhow!("command[{i}] (at {} s): {e}", c.at_s))?;
            if let api::Command::AddCollider(api::ColliderSpec::Body { name, .. })
            | api::Command::MoveCollider(_, api::ColliderSpec::Body { name, .. }) = &cmd
                && !self.bodies.iter().any(|b| &b.name == name)
            {
                bail!("command[{i}] (at {} s): no [[body]] named {name:?}", c.at_s);
            }
        }
        Ok(())
    }

    /// Ticks to run.
    pub fn ticks(&self) -> u64 {
        (self.seconds * self.tick_rate_hz as f64).round() as u64
    }

    /// The tick before which a command at `at_s` is applied: the tick its
    /// time falls in (`⌊at_s · rate⌋`), the last one for `at_s = seconds`.
    pub fn due_tick(&self, at_s: f64) -> u64 {
        ((at_s * self.tick_rate_hz as f64 + 1e-9).floor() as u64)
            .min(self.ticks().saturating_sub(1))
    }

    /// The commands applied before tick `tick + 1` is stepped, in order of
    /// time, then file order.
    pub fn due(&self, tick: u64) -> impl Iterator<Item = (usize, &Timed)> {
        let mut order: Vec<(usize, &Timed)> = self
            .commands
            .iter()
            .enumerate()
            .filter(|(_, c)| self.due_tick(c.at_s) == tick)
            .collect();
        order.sort_by(|a, b| a.1.at_s.total_cmp(&b.1.at_s).then(a.0.cmp(&b.0)));
        order.into_iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_scenarios_load() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
            assert!(
                s.commands.iter().any(|c| matches!(
                    c.message.command,
                    Some(pb::client_message::Command::CreateFabric(_))
                        | Some(pb::client_message::Command::CreateGarment(_))
                )),
                "{}",
                path.display()
            );
            n += 1;
        }
        assert!(n >= 3, "{n} scenarios");
    }

    #[test]
    fn commands_are_the_api_messages() {
        let text = r#"
            name = "t"
            seconds = 1.0
            [[command]]
            create_fabric = { warp_count = 8, weft_count = 8, placement = { kind = "PLACEMENT_KIND_FLAT" } }
            [[command]]
            at_s = 0.5
            set_wind = { wind = { velocity = { z = 2.0 } } }
        "#;
        let s: Scenario = toml::from_str(text).unwrap();
        s.validate().unwrap();
        let Some(pb::client_message::Command::CreateFabric(c)) = &s.commands[0].message.command
        else {
            panic!("{:?}", s.commands[0])
        };
        assert_eq!(
            (c.warp_count, c.placement.as_ref().unwrap().kind),
            (8, pb::PlacementKind::Flat as i32)
        );
        // Each command once, at the tick its time falls in.
        let at: Vec<Vec<usize>> = (0..s.ticks())
            .map(|t| s.due(t).map(|(i, _)| i).collect())
            .collect();
        assert_eq!(at[0], vec![0]);
        assert_eq!(at[30], vec![1]);
        assert_eq!(at.iter().map(Vec::len).sum::<usize>(), 2);
    }

    #[test]
    fn bad_commands_name_the_field() {
        let text = "name = \"t\"\nseconds = 1.0\n[[command]]\ncreate_fabric = { warp_count = 1, weft_count = 8 }\n";
        let s: Scenario = toml::from_str(text).unwrap();
        let e = format!("{:#}", s.validate().unwrap_err());
        assert!(e.contains("command[0]") && e.contains("warp_count"), "{e}");
        let unknown = "name = \"t\"\nseconds = 1.0\n[[command]]\ncreate_fabrik = {}\n";
        let e = toml::from_str::<Scenario>(unknown)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("create_fabrik"), "{e}");
        let misspelt_field =
            "name = \"t\"\nseconds = 1.0\n[[command]]\ncreate_fabric = { warp_cont = 8 }\n";
        let e = toml::from_str::<Scenario>(misspelt_field)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("warp_cont"), "{e}");
    }

    #[test]
    fn the_mannequins_arms_are_checked() {
        let body = |extra: &str| {
            let text = format!("name = \"t\"\nseconds = 1.0\n[[body]]\nname = \"b\"\n{extra}\n");
            let s: Scenario = toml::from_str(&text).unwrap();
            s.load_bodies().map(|_| ()).map_err(|e| format!("{e:#}"))
        };
        let e = body("mannequin = true\narms_deg = 120.0").unwrap_err();
        assert!(e.contains("arms_deg 120 is outside 0..=90"), "{e}");
        let e = body("path = \"scan.obj\"\narms_deg = 42.0").unwrap_err();
        assert!(e.contains("arms_deg is for the mannequin"), "{e}");
    }
}
