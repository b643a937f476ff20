//! The benchmark environments (the MuJoCo ones: gymnasium 1.4's model and the shipped spec
//! that describes it), and [`EnvRef`], what `--env` names: a built-in plant or a spec file.

use std::sync::Arc;

use crate::PlantError;
use crate::spec::LoadedSpec;

schedules::named_enum! {
    /// A benchmark plant by its gymnasium id.
    "environment", pub enum EnvId {
        HalfCheetahV4 = "HalfCheetah-v4",
        HopperV4 = "Hopper-v4",
        Walker2dV4 = "Walker2d-v4",
        AntV4 = "Ant-v4",
        /// SafeRL's 2-D Dubins aircraft rejoin task (native, see [`crate::DubinsRejoin`]).
        DubinsRejoin = "DubinsRejoin",
    }
}

/// A built-in MuJoCo plant: gymnasium 1.4's model file, pinned by its hash, and the shipped
/// spec file (`plant_sim/specs/`, embedded here) that says everything else — observation,
/// reward, health, reset. The built-in plant *is* that spec ([`crate::SpecPlant`]); the
/// parity tests hold it to gymnasium's own class.
#[derive(Debug, Clone, Copy)]
pub struct BuiltinModel {
    pub id: EnvId,
    pub model_file: &'static str,
    /// sha256 of the model file in the gymnasium 1.4.0 wheel.
    pub model_sha256: &'static str,
    /// The shipped spec's file name, and its text.
    pub spec_file: &'static str,
    pub spec_toml: &'static str,
}

impl EnvId {
    /// The gymnasium MuJoCo locomotion benchmarks.
    pub const MUJOCO: [EnvId; 4] = [EnvId::HalfCheetahV4, EnvId::HopperV4, EnvId::Walker2dV4, EnvId::AntV4];

    /// The gymnasium id (`as_str`).
    pub fn name(self) -> &'static str {
        self.as_str()
    }

    /// The model and spec of a MuJoCo plant (`None` for the native plants).
    pub fn model(self) -> Option<&'static BuiltinModel> {
        match self {
            EnvId::HalfCheetahV4 => Some(&HALF_CHEETAH),
            EnvId::HopperV4 => Some(&HOPPER),
            EnvId::Walker2dV4 => Some(&WALKER2D),
            EnvId::AntV4 => Some(&ANT),
            EnvId::DubinsRejoin => None,
        }
    }

    pub fn is_mujoco(self) -> bool {
        self.model().is_some()
    }
}

/// A built-in MuJoCo plant from its file stem (`half_cheetah`: the model `half_cheetah.xml`,
/// the spec `specs/half_cheetah.toml`) and its model's hash.
macro_rules! builtin_model {
    ($id:ident, $stem:literal, $sha256:literal) => {
        BuiltinModel {
            id: EnvId::$id,
            model_file: concat!($stem, ".xml"),
            model_sha256: $sha256,
            spec_file: concat!($stem, ".toml"),
            spec_toml: include_str!(concat!("../specs/", $stem, ".toml")),
        }
    };
}

static HALF_CHEETAH: BuiltinModel =
    builtin_model!(HalfCheetahV4, "half_cheetah", "11797a5d69e8ac955e89ca6fdd3a0087f1c990094fda401ac51420de1b6c5494");
static HOPPER: BuiltinModel =
    builtin_model!(HopperV4, "hopper", "3ce93a055ffdcd83c0c701d2400768e40d2cbb9532f3c4ae33377c27f8b39f9e");
static WALKER2D: BuiltinModel =
    builtin_model!(Walker2dV4, "walker2d", "ac13373c7ac9003a5311c4704b314ed11149b3dd7600bbc02770487300f9ad2d");
static ANT: BuiltinModel =
    builtin_model!(AntV4, "ant", "cd5f83ef0ea35b0969e65d360c5bacd5b74ccaef6b27e4433b5168c605e3e2be");

/// A plant as the user names it: a built-in id (`Hopper-v4`), a shipped spec by its name
/// (`Reacher-v4`) or a spec file (`my_robot.toml`).
#[derive(Debug, Clone)]
pub enum EnvRef {
    Builtin(EnvId),
    Spec(Arc<LoadedSpec>),
}

impl From<EnvId> for EnvRef {
    fn from(env: EnvId) -> EnvRef {
        EnvRef::Builtin(env)
    }
}

impl From<&EnvRef> for EnvRef {
    fn from(env: &EnvRef) -> EnvRef {
        env.clone()
    }
}

impl EnvRef {
    /// Resolves what a user wrote: a built-in id (case-insensitive), a shipped spec's name,
    /// else a path to a spec file.
    pub fn parse(text: &str) -> Result<EnvRef, PlantError> {
        if let Ok(env) = text.parse::<EnvId>() {
            return Ok(EnvRef::Builtin(env));
        }
        if let Some(env) = EnvId::ALL.iter().find(|e| e.name().eq_ignore_ascii_case(text)) {
            return Ok(EnvRef::Builtin(*env));
        }
        if let Some(spec) = LoadedSpec::shipped_named(text) {
            return Ok(EnvRef::Spec(Arc::new(spec?)));
        }
        let path = std::path::Path::new(text);
        if path.extension().is_some_and(|e| e == "toml") || path.exists() {
            return Ok(EnvRef::Spec(Arc::new(LoadedSpec::read(path)?)));
        }
        let mut known: Vec<String> = EnvId::ALL.iter().map(|e| e.name().to_string()).collect();
        known.extend(crate::spec::shipped().into_iter().map(|(n, _)| n));
        Err(PlantError::UnknownEnv {
            name: text.to_string(),
            known: format!("{}, or a spec file NAME.toml", known.join(", ")),
        })
    }

    /// What bundles, schedules and reports record: the id or the spec's name.
    pub fn name(&self) -> &str {
        match self {
            EnvRef::Builtin(e) => e.name(),
            EnvRef::Spec(s) => &s.file.name,
        }
    }

    pub fn builtin(&self) -> Option<EnvId> {
        match self {
            EnvRef::Builtin(e) => Some(*e),
            EnvRef::Spec(_) => None,
        }
    }

    pub fn spec(&self) -> Option<&LoadedSpec> {
        match self {
            EnvRef::Builtin(_) => None,
            EnvRef::Spec(s) => Some(s),
        }
    }

    /// What a schedule records to find this plant again (`None` for a built-in).
    pub fn record(&self) -> Option<schedules::schedule::EnvSpecRecord> {
        self.spec().map(|s| schedules::schedule::EnvSpecRecord {
            path: (!s.shipped).then(|| s.path.display().to_string()),
            sha256: s.sha256.clone(),
            mjcf_sha256: s.mjcf_sha256.clone(),
        })
    }

    /// The plant a schedule was made on: a built-in by its name, or the spec file it
    /// records, refused if the spec or its MJCF changed since.
    pub fn from_header(header: &schedules::schedule::Header) -> Result<EnvRef, PlantError> {
        let Some(record) = &header.env_spec else {
            return match EnvRef::parse(&header.env)? {
                EnvRef::Builtin(e) => Ok(EnvRef::Builtin(e)),
                EnvRef::Spec(_) => Err(PlantError::UnknownEnv {
                    name: header.env.clone(),
                    known: "a built-in plant (the schedule records no spec file for it)".into(),
                }),
            };
        };
        let spec = match &record.path {
            Some(path) => LoadedSpec::read(std::path::Path::new(path))?,
            None => LoadedSpec::shipped_named(&header.env).ok_or_else(|| PlantError::UnknownEnv {
                name: header.env.clone(),
                known: "the shipped specs (this schedule was made on a shipped spec no longer here)".into(),
            })??,
        };
        let changed = |what: &str, got: &str, want: &str| PlantError::Spec {
            path: spec.path.clone(),
            msg: format!("{what} hashes to {got}, but the schedule was made with {want}: it changed since"),
        };
        if spec.file.name != header.env {
            return Err(PlantError::Spec {
                path: spec.path.clone(),
                msg: format!("name: `{}`, but the schedule was made on `{}`", spec.file.name, header.env),
            });
        }
        if spec.sha256 != record.sha256 {
            return Err(changed("the spec", &spec.sha256, &record.sha256));
        }
        if spec.mjcf_sha256 != record.mjcf_sha256 {
            return Err(changed("its MJCF", &spec.mjcf_sha256, &record.mjcf_sha256));
        }
        Ok(EnvRef::Spec(Arc::new(spec)))
    }

    /// How to name it again on a command line: the id, a shipped spec's name, or the
    /// spec file's path.
    pub fn argument(&self) -> String {
        match self {
            EnvRef::Builtin(e) => e.name().to_string(),
            EnvRef::Spec(s) if s.shipped => s.file.name.clone(),
            EnvRef::Spec(s) => s.path.display().to_string(),
        }
    }
}

impl std::fmt::Display for EnvRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for EnvRef {
    type Err = PlantError;
    fn from_str(s: &str) -> Result<EnvRef, PlantError> {
        EnvRef::parse(s)
    }
}
