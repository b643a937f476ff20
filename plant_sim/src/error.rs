use std::path::PathBuf;

use schedules::timing::TimingError;

/// Everything that can go wrong building or driving a plant. Messages name the field,
/// the value and the bound, and say what to run where a set-up step is missing.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    #[error("unknown environment '{name}' (known: {known})")]
    UnknownEnv { name: String, known: String },
    #[error("MuJoCo model {} is missing; run `bash tools/scripts/setup.sh` to fetch it", path.display())]
    ModelMissing { path: PathBuf },
    #[error(
        "MuJoCo model {} has sha256 {got}, expected {want} (gymnasium 1.4.0's); \
         run `rm -rf .deps && bash tools/scripts/setup.sh`", path.display()
    )]
    ModelChecksum { path: PathBuf, got: String, want: String },
    #[error("cannot read {}: {source}", path.display())]
    ModelRead { path: PathBuf, source: std::io::Error },
    #[error("MuJoCo could not compile {}: {msg}", path.display())]
    ModelCompile { path: PathBuf, msg: String },
    #[error("{field} has {got} entries but {env} needs {want}")]
    Dimension { field: String, got: usize, want: usize, env: &'static str },
    #[error("{field}[{index}] = {value} is not a finite number")]
    NonFinite { field: String, index: usize, value: f64 },
    #[error("{field}[{index}] = {value} is outside the control range [{low}, {high}] of actuator '{actuator}'")]
    ActionOutOfRange { field: String, index: usize, value: f64, low: f64, high: f64, actuator: String },
    #[error("{field}[{index}] = {value} is outside [{low}, {high}], the bounds of the {what}")]
    OutOfBounds { field: String, index: usize, value: f64, low: f64, high: f64, what: &'static str },
    #[error("{env} does not support {what}")]
    Unsupported { env: &'static str, what: &'static str },
    #[error("{env} is not a MuJoCo environment")]
    NotMujoco { env: &'static str },
    #[error("gamma has {got} entries; a {steps}-step episode needs {steps} (final instant on the grid) or {} (γ_0..γ_N)", steps + 1)]
    GammaLength { got: usize, steps: usize },
    #[error("{}: {msg}", path.display())]
    Spec { path: PathBuf, msg: String },
    #[error(transparent)]
    Timing(#[from] TimingError),
}
