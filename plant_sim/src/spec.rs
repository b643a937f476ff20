//! Plant spec files: any MuJoCo model as a plant, its observation, reward, termination and
//! reset written as data (TOML) instead of code. `docs/spec-files.md` is the user's guide;
//! `plant_sim/specs/` holds the shipped ones (gymnasium's other MuJoCo tasks, and the four
//! built-in plants written as specs, which a test holds bit-identical to the built-ins).
//!
//! A spec is parsed ([`SpecFile`]), then resolved against its compiled model
//! ([`Resolved`]): every quantity name becomes an index range into one of MuJoCo's arrays,
//! so a bad name, a slice out of range or a missing body fails at load time with the field
//! that holds it, never during an episode.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use sha2::{Digest, Sha256};

use crate::PlantError;
use crate::mujoco::{Array, Sim};

fn yes() -> bool {
    true
}

/// The file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecFile {
    /// The plant's name: what bundles, schedules and reports record.
    pub name: String,
    /// The MJCF file, relative to the spec file; `gymnasium:NAME.xml` is one of the models
    /// `tools/scripts/setup.sh` unpacked from the pinned gymnasium wheel.
    pub mjcf: String,
    /// The MJCF's sha256, checked when given.
    #[serde(default)]
    pub mjcf_sha256: Option<String>,
    /// MuJoCo steps per control step (ΔT = frame_skip · the model's timestep).
    pub frame_skip: u32,
    /// The observation: quantities in order.
    pub observation: Vec<ObservationItem>,
    /// The reward: terms summed in order.
    #[serde(default)]
    pub reward: Vec<RewardItem>,
    /// The episode ends on the first step where any of these fails (none: it never ends).
    #[serde(default)]
    pub healthy: Vec<HealthyItem>,
    /// false: an unhealthy step does not end the episode; `healthy` then only decides the
    /// terms paid `when = "healthy"` (gymnasium's `terminate_when_unhealthy=False`).
    #[serde(default = "yes")]
    pub terminate_when_unhealthy: bool,
    #[serde(default)]
    pub reset: ResetSpec,
    /// The episode's length in steps when nobody asks for another (gymnasium's
    /// `max_episode_steps`, where the TimeLimit wrapper truncates); absent: 1000.
    #[serde(default)]
    pub time_limit: Option<usize>,
    #[serde(default)]
    pub attack: AttackSpec,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObservationItem {
    /// A quantity (see the guide), e.g. `qpos[1:]`, `qvel`, `body:fingertip - body:target`.
    pub of: String,
    /// Clip every entry to ±clip, or to [low, high] for `clip = [low, high]` (after `map`).
    #[serde(default)]
    pub clip: Option<Clip>,
    /// `sin` or `cos` of every entry.
    #[serde(default)]
    pub map: Option<Map>,
}

impl SpecFile {
    /// Whether an episode can end early: a `healthy` list that terminates.
    pub fn can_fall(&self) -> bool {
        self.terminate_when_unhealthy && !self.healthy.is_empty()
    }
}

/// A clip: `c` (to ±c) or `[low, high]` (gymnasium's `contact_force_range`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Clip {
    Symmetric(f64),
    Range([f64; 2]),
}

impl Clip {
    /// (low, high), or why they bound nothing.
    pub fn bounds(self) -> Result<(f64, f64), String> {
        match self {
            Clip::Symmetric(c) if c > 0.0 => Ok((-c, c)),
            Clip::Symmetric(c) => Err(format!("{c} must be > 0")),
            Clip::Range([low, high]) if low < high => Ok((low, high)),
            Clip::Range([low, high]) => Err(format!("[{low}, {high}]: low must be below high (and neither NaN)")),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Map {
    Sin,
    Cos,
}

/// One reward term; exactly one of the kinds is given.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RewardItem {
    /// weight · (q after − q before) / the held duration, for a scalar quantity q (0 for a
    /// zero-length hold): gymnasium's forward reward.
    #[serde(default)]
    pub forward_velocity: Option<String>,
    /// A constant every step (gymnasium's healthy reward or alive bonus).
    #[serde(default)]
    pub constant: Option<f64>,
    /// −ctrl_cost · Σ aᵢ².
    #[serde(default)]
    pub ctrl_cost: Option<f64>,
    /// −weight · Σ (q − offset)² over a quantity q after the step (one entry or many, each
    /// clipped to ±`clip` first when given).
    #[serde(default)]
    pub square: Option<String>,
    /// weight · q for a scalar quantity q after the step, divided by the model's timestep with
    /// `per = "timestep"` (HumanoidStandup's `qpos[2] / timestep`).
    #[serde(default)]
    pub linear: Option<String>,
    #[serde(default)]
    pub per: Option<Per>,
    /// A cost term (`square`, `norm`, `ctrl_cost`) is at most this much (before it is
    /// subtracted): gymnasium's `min(cost, cap)` and `contact_cost_range`'s upper end.
    #[serde(default)]
    pub cap: Option<f64>,
    /// Clip each entry of `square`'s quantity to ±clip (or [low, high]) before squaring
    /// (Ant-v5's contact forces, clipped as its observation clips them).
    #[serde(default)]
    pub clip: Option<Clip>,
    /// `healthy`: pay the term only on a step that ends healthy (gymnasium v5's
    /// `healthy_reward`, InvertedPendulum-v5's reward); `always` (the default) pays it on
    /// every step, the unhealthy one that ends the episode included (v4's).
    #[serde(default)]
    pub when: Option<Paid>,
    /// −weight · ‖q‖ for a vector quantity q, `at` before or after the step.
    #[serde(default)]
    pub norm: Option<String>,
    #[serde(default)]
    pub weight: Option<f64>,
    #[serde(default)]
    pub offset: Option<f64>,
    #[serde(default)]
    pub at: Option<When>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Per {
    Timestep,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Paid {
    Always,
    Healthy,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum When {
    Before,
    After,
}

/// One condition of health, on every entry of a quantity.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HealthyItem {
    pub of: String,
    /// Entries must exceed this (or equal it, with `inclusive`).
    #[serde(default)]
    pub above: Option<f64>,
    /// Entries must stay below this (or equal it, with `inclusive`).
    #[serde(default)]
    pub below: Option<f64>,
    /// |entry| must stay below this (strictly).
    #[serde(default)]
    pub within: Option<f64>,
    /// Entries must be finite.
    #[serde(default)]
    pub finite: bool,
    #[serde(default)]
    pub inclusive: bool,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResetSpec {
    /// qpos = qpos0 + U(−s, s) per entry: one s for all, or one per qpos entry.
    #[serde(default)]
    pub position_noise: NoiseScale,
    /// qvel = U(−s, s) or s·N(0, 1) per entry (`velocity`): one s, or one per qvel entry.
    #[serde(default)]
    pub velocity_noise: NoiseScale,
    #[serde(default = "uniform")]
    pub velocity: NoiseKind,
    /// A goal drawn uniformly in the disc of `radius` (rejection from its square, as
    /// gymnasium's Reacher) into two qpos entries, whose qvel entries are zeroed.
    #[serde(default)]
    pub goal: Option<GoalSpec>,
    /// Entries drawn uniformly from a box after the noise, redrawn while closer than
    /// `min_distance` to `away_from` (Pusher's object, kept off its goal).
    #[serde(default)]
    pub draw: Vec<DrawSpec>,
    /// Quantities (qpos or qvel slices) set to 0 last (Pusher's object and goal velocities).
    #[serde(default)]
    pub zero: Vec<String>,
}

impl Default for ResetSpec {
    fn default() -> Self {
        ResetSpec {
            position_noise: NoiseScale::One(0.0),
            velocity_noise: NoiseScale::One(0.0),
            velocity: NoiseKind::Uniform,
            goal: None,
            draw: vec![],
            zero: vec![],
        }
    }
}

/// A reset noise's scale: one for every entry, or one per entry.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum NoiseScale {
    One(f64),
    PerEntry(Vec<f64>),
}

impl Default for NoiseScale {
    fn default() -> Self {
        NoiseScale::One(0.0)
    }
}

impl NoiseScale {
    /// One scale per entry of an array of `n`, or what is wrong.
    pub fn per_entry(&self, n: usize) -> Result<Vec<f64>, String> {
        let scales = match self {
            NoiseScale::One(s) => vec![*s; n],
            NoiseScale::PerEntry(v) if v.len() == n => v.clone(),
            NoiseScale::PerEntry(v) => return Err(format!("{} entries, the model has {n}", v.len())),
        };
        match scales.iter().position(|s| !(s.is_finite() && *s >= 0.0)) {
            Some(i) => Err(format!("entry {i}: {} must be a finite number ≥ 0", scales[i])),
            None => Ok(scales),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrawSpec {
    /// A qpos slice, e.g. `qpos[-4:-2]`.
    pub of: String,
    /// The box, one bound per entry.
    pub low: Vec<f64>,
    pub high: Vec<f64>,
    /// Redraw while ‖draw − away_from‖ ≤ min_distance (both given, or neither).
    #[serde(default)]
    pub away_from: Option<Vec<f64>>,
    #[serde(default)]
    pub min_distance: Option<f64>,
}

fn uniform() -> NoiseKind {
    NoiseKind::Uniform
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseKind {
    Uniform,
    Normal,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalSpec {
    /// Two qpos entries, e.g. `qpos[-2:]`.
    pub of: String,
    pub radius: f64,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttackSpec {
    /// The default observation budget ε for this plant (else `--eps` is required).
    #[serde(default)]
    pub eps: Option<f64>,
}

/// Where a quantity's values come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Source {
    Array(Array),
    /// A body's frame position (`xpos`, 3 entries).
    Body(usize),
    /// A site's position (`site_xpos`, 3 entries).
    Site(usize),
    /// The model's centre of mass, Σ mᵢ·xiposᵢ / Σ mᵢ (3 entries).
    MassCenter,
}

/// A slice of a source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Slice {
    pub source: Source,
    pub start: usize,
    pub end: usize,
}

/// A resolved quantity: a slice, or the difference of two of the same width.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Quantity {
    pub a: Slice,
    pub minus: Option<Slice>,
}

impl Quantity {
    pub fn len(&self) -> usize {
        self.a.end - self.a.start
    }

    /// Appends the values to `out`.
    pub fn read(&self, sim: &Sim, out: &mut Vec<f64>) {
        let start = out.len();
        read_slice(sim, &self.a, out);
        if let Some(b) = &self.minus {
            let mut tmp = Vec::with_capacity(self.len());
            read_slice(sim, b, &mut tmp);
            for (o, v) in out[start..].iter_mut().zip(tmp) {
                *o -= v;
            }
        }
    }
}

fn read_slice(sim: &Sim, s: &Slice, out: &mut Vec<f64>) {
    match s.source {
        Source::Array(a) => out.extend_from_slice(&sim.array(a)[s.start..s.end]),
        Source::Body(b) => out.extend_from_slice(&sim.array(Array::Xpos)[3 * b + s.start..3 * b + s.end]),
        Source::Site(i) => out.extend_from_slice(&sim.array(Array::SiteXpos)[3 * i + s.start..3 * i + s.end]),
        Source::MassCenter => {
            // gymnasium's mass_center: np.sum(mass * xipos, axis=0) / np.sum(mass).
            let (mass, xipos) = (sim.array(Array::BodyMass), sim.array(Array::Xipos));
            let total: f64 = mass.iter().sum();
            let center: Vec<f64> = (0..3)
                .map(|k| mass.iter().enumerate().map(|(b, m)| m * xipos[3 * b + k]).sum::<f64>() / total)
                .collect();
            out.extend_from_slice(&center[s.start..s.end]);
        }
    }
}

/// Parses and resolves `text`: `qpos[1:]`, `body:torso[0]`, `body:fingertip - body:target`.
pub(crate) fn quantity(sim: &Sim, text: &str) -> Result<Quantity, String> {
    let mut parts = text.split(" - ");
    let a = slice(sim, parts.next().unwrap_or("").trim())?;
    let minus = parts.next().map(|b| slice(sim, b.trim())).transpose()?;
    if parts.next().is_some() {
        return Err(format!("`{text}`: at most one difference (A - B) is supported"));
    }
    if let Some(b) = &minus
        && b.end - b.start != a.end - a.start
    {
        return Err(format!("`{text}`: the two sides have {} and {} entries", a.end - a.start, b.end - b.start));
    }
    Ok(Quantity { a, minus })
}

const ARRAYS: [(&str, Array); 9] = [
    ("qpos", Array::Qpos),
    ("qvel", Array::Qvel),
    ("ctrl", Array::Ctrl),
    ("qfrc_constraint", Array::QfrcConstraint),
    ("qfrc_actuator", Array::QfrcActuator),
    ("cinert", Array::Cinert),
    ("cvel", Array::Cvel),
    ("cfrc_ext", Array::CfrcExt),
    ("sensordata", Array::Sensordata),
];

fn slice(sim: &Sim, text: &str) -> Result<Slice, String> {
    use mujoco_rs::mujoco_c::mjtObj;
    let (head, index) = match text.find('[') {
        Some(i) if text.ends_with(']') => (&text[..i], Some(&text[i + 1..text.len() - 1])),
        Some(_) => return Err(format!("`{text}`: an index must end with `]`")),
        None => (text, None),
    };
    let (source, len) = if let Some(name) = head.strip_prefix("body:") {
        let id = sim
            .name_to_id(mjtObj::mjOBJ_BODY, name)
            .ok_or_else(|| format!("`{text}`: the model has no body named `{name}`"))?;
        (Source::Body(id), 3)
    } else if let Some(name) = head.strip_prefix("site:") {
        let id = sim
            .name_to_id(mjtObj::mjOBJ_SITE, name)
            .ok_or_else(|| format!("`{text}`: the model has no site named `{name}`"))?;
        (Source::Site(id), 3)
    } else if head == "mass_center" {
        (Source::MassCenter, 3)
    } else if let Some((_, a)) = ARRAYS.iter().find(|(n, _)| *n == head) {
        (Source::Array(*a), sim.array(*a).len())
    } else {
        let names: Vec<&str> = ARRAYS.iter().map(|(n, _)| *n).collect();
        return Err(format!(
            "`{text}`: unknown quantity `{head}` (known: {}, body:NAME, site:NAME, mass_center)",
            names.join(", ")
        ));
    };
    let (start, end) = match index {
        None => (0, len),
        Some(ix) if ix.trim().is_empty() => {
            return Err(format!("`{text}`: an empty index; give an entry, `{head}[i]`, or a slice, `{head}[a:b]`"));
        }
        Some(ix) => {
            let at = |s: &str, default: usize| -> Result<usize, String> {
                let s = s.trim();
                if s.is_empty() {
                    return Ok(default);
                }
                let i: i64 = s.parse().map_err(|_| format!("`{text}`: `{s}` is not an index"))?;
                let i = if i < 0 { len as i64 + i } else { i };
                usize::try_from(i)
                    .ok()
                    .filter(|&i| i <= len)
                    .ok_or_else(|| format!("`{text}`: index {s} is out of range: {head} has {len} entries"))
            };
            match ix.split_once(':') {
                Some((a, b)) => (at(a, 0)?, at(b, len)?),
                None => {
                    let i = at(ix, 0)?;
                    if i >= len {
                        return Err(format!("`{text}`: index {ix} is out of range: {head} has {len} entries"));
                    }
                    (i, i + 1)
                }
            }
        }
    };
    if start >= end {
        return Err(format!("`{text}`: the slice is empty ({head} has {len} entries)"));
    }
    Ok(Slice { source, start, end })
}

/// Why `gymnasium:MODEL` cannot be read: not a model of the pinned wheel (the ones it has
/// are listed), or the set-up has not unpacked them.
fn gymnasium_missing(model: &str, path: &Path, e: &std::io::Error) -> String {
    if crate::assets::GYMNASIUM_MODELS.contains(&model) {
        format!(
            "mjcf: cannot read {}: {e} (run `bash tools/scripts/setup.sh`, which unpacks gymnasium's models)",
            path.display()
        )
    } else {
        format!("mjcf: gymnasium 1.4.0 has no model `{model}` (it has {})", crate::assets::GYMNASIUM_MODELS.join(", "))
    }
}

/// A loaded spec: the file, where it is, and what it hashes to.
#[derive(Debug, Clone)]
pub struct LoadedSpec {
    pub file: SpecFile,
    /// The spec file (canonical), or `None` for a shipped spec found by name.
    pub path: PathBuf,
    pub sha256: String,
    pub mjcf_path: PathBuf,
    pub mjcf_sha256: String,
    /// Shipped with the tool (`plant_sim/specs/`).
    pub shipped: bool,
}

/// The folder of the shipped specs, as seen when this crate was built.
pub fn shipped_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("specs")
}

/// The shipped specs' names and files, sorted by name.
pub fn shipped() -> Vec<(String, PathBuf)> {
    let mut out = vec![];
    if let Ok(dir) = std::fs::read_dir(shipped_dir()) {
        for entry in dir.flatten() {
            let path = entry.path();
            if path.extension().is_some_and(|e| e == "toml")
                && let Ok(text) = std::fs::read_to_string(&path)
                && let Ok(file) = toml::from_str::<SpecFile>(&text)
            {
                out.push((file.name, path));
            }
        }
    }
    out.sort();
    out
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl LoadedSpec {
    /// Reads and parses `path` (not yet checked against its model: see `SpecPlant::new`).
    pub fn read(path: &Path) -> Result<LoadedSpec, PlantError> {
        let spec_error = |msg: String| PlantError::Spec { path: path.to_path_buf(), msg };
        let bytes = std::fs::read(path).map_err(|e| spec_error(format!("cannot read it: {e}")))?;
        let text = std::str::from_utf8(&bytes).map_err(|_| spec_error("not UTF-8 text".into()))?;
        let file: SpecFile = toml::from_str(text).map_err(|e| spec_error(e.to_string().trim_end().to_string()))?;
        if file.name.trim().is_empty() || file.name.chars().any(|c| c.is_control()) {
            return Err(spec_error("name: must be a non-empty single line".into()));
        }
        if crate::EnvId::ALL.iter().any(|e| e.name().eq_ignore_ascii_case(&file.name)) {
            return Err(spec_error(format!("name: `{}` is a built-in plant's name; choose another", file.name)));
        }
        let shipped = path.parent().is_some_and(|p| p == shipped_dir());
        let mjcf_path = match file.mjcf.strip_prefix("gymnasium:") {
            Some(model) => crate::models_dir().join(model),
            None => path.parent().unwrap_or(Path::new(".")).join(&file.mjcf),
        };
        let mjcf = std::fs::read(&mjcf_path).map_err(|e| {
            spec_error(match file.mjcf.strip_prefix("gymnasium:") {
                Some(model) => gymnasium_missing(model, &mjcf_path, &e),
                None => format!("mjcf: cannot read {}: {e}", mjcf_path.display()),
            })
        })?;
        let mjcf_sha256 = hex(&Sha256::digest(&mjcf));
        if let Some(want) = &file.mjcf_sha256
            && !want.eq_ignore_ascii_case(&mjcf_sha256)
        {
            return Err(spec_error(format!(
                "mjcf_sha256: {} hashes to {mjcf_sha256}, not {want}",
                mjcf_path.display()
            )));
        }
        Ok(LoadedSpec {
            sha256: hex(&Sha256::digest(&bytes)),
            path: path.canonicalize().unwrap_or_else(|_| path.to_path_buf()),
            file,
            mjcf_path,
            mjcf_sha256,
            shipped,
        })
    }

    /// A built-in plant's spec, from the text embedded in this crate, on its verified model.
    pub fn builtin(model: &crate::BuiltinModel, mjcf_path: PathBuf) -> Result<LoadedSpec, PlantError> {
        let path = shipped_dir().join(model.spec_file);
        let file: SpecFile = toml::from_str(model.spec_toml)
            .map_err(|e| PlantError::Spec { path: path.clone(), msg: e.to_string().trim_end().to_string() })?;
        Ok(LoadedSpec {
            sha256: hex(&Sha256::digest(model.spec_toml.as_bytes())),
            path,
            file,
            mjcf_path,
            mjcf_sha256: model.model_sha256.to_string(),
            shipped: true,
        })
    }

    /// A shipped spec by its name (case-insensitive).
    pub fn shipped_named(name: &str) -> Option<Result<LoadedSpec, PlantError>> {
        shipped().into_iter().find(|(n, _)| n.eq_ignore_ascii_case(name)).map(|(_, path)| LoadedSpec::read(&path))
    }
}
