//! Failures sorted by whose fault they are: bad input exits 2, anything else 1.

use std::fmt::Display;

#[derive(Debug)]
pub enum Failure {
    /// The user's data or arguments are wrong; nothing was run or written.
    BadInput(anyhow::Error),
    /// The input was fine but the work failed (missing set-up, I/O, simulator).
    Runtime(anyhow::Error),
}

impl Failure {
    pub fn error(&self) -> &anyhow::Error {
        match self {
            Failure::BadInput(e) | Failure::Runtime(e) => e,
        }
    }

    /// Bad input from a plain message.
    pub fn bad(message: impl Display) -> Failure {
        Failure::BadInput(anyhow::anyhow!("{message}"))
    }

    pub fn exit_code(&self) -> u8 {
        match self {
            Failure::BadInput(_) => 2,
            Failure::Runtime(_) => 1,
        }
    }
}

pub type CmdResult<T = ()> = Result<T, Failure>;

/// `.bad_input()` / `.runtime()` with a context line, on any displayable error.
pub trait Classify<T> {
    fn bad_input(self, context: impl Display) -> CmdResult<T>;
    fn runtime(self, context: impl Display) -> CmdResult<T>;
}

impl<T, E: Into<anyhow::Error>> Classify<T> for Result<T, E> {
    fn bad_input(self, context: impl Display) -> CmdResult<T> {
        self.map_err(|e| Failure::BadInput(e.into().context(context.to_string())))
    }
    fn runtime(self, context: impl Display) -> CmdResult<T> {
        self.map_err(|e| Failure::Runtime(e.into().context(context.to_string())))
    }
}

pub fn bad_input<T>(msg: impl Display) -> CmdResult<T> {
    Err(Failure::BadInput(anyhow::anyhow!("{msg}")))
}

/// The `zo` flag that sets an attack setting (the library names settings, not flags).
pub fn flag(setting: adversary::search::Setting) -> &'static str {
    use adversary::search::{Knob, Setting};
    match setting {
        Setting::Eps => "--eps",
        Setting::Tau => "--tau",
        Setting::Budget => "--budget",
        Setting::Steps => "--steps",
        Setting::Threads => "--threads",
        Setting::Batch => "--batch",
        Setting::Search => "--search",
        Setting::Optimizer => "--optimizer",
        Setting::PgdIterations => "--pgd-iters",
        Setting::PgdStep => "--pgd-step",
        Setting::Tuning(knob) => match knob {
            Knob::CemGenerations => "--cem-generations",
            Knob::CemMinPopulation => "--cem-min-population",
            Knob::CemElite => "--cem-elite",
            Knob::CemSmoothing => "--cem-smoothing",
            Knob::CemStd => "--cem-std",
            Knob::CemMinStd => "--cem-min-std",
            Knob::CmaPopulation => "--cma-population",
            Knob::CmaSigma => "--cma-sigma",
        },
        Setting::WarmStart => "--warm-start",
        Setting::Lookahead => "--lookahead",
        Setting::Integration => "--timing",
        Setting::TimePrior => "--time-prior",
        Setting::Env => "--env",
        Setting::Objective => "--objective",
    }
}

impl From<adversary::search::ConfigError> for Failure {
    /// Bad input, worded with the flag: `--eps 0: the observation budget must be …`.
    fn from(e: adversary::search::ConfigError) -> Failure {
        Failure::bad(format!("{} {}: {}", flag(e.setting), e.value, e.reason))
    }
}

impl From<adversary::search::AttackError> for Failure {
    fn from(e: adversary::search::AttackError) -> Failure {
        match e {
            adversary::search::AttackError::Config(c) => c.into(),
            other => Failure::Runtime(other.into()),
        }
    }
}

/// Builds the plant `env` names. A spec file that does not fit its model (an unknown
/// quantity, a slice out of range, an MJCF that does not compile) is bad input; a
/// built-in that cannot be built is a set-up problem.
pub fn build_plant(env: &plant_sim::EnvRef) -> CmdResult<plant_sim::AnyPlant> {
    plant_sim::AnyPlant::new(env).map_err(|e| match e {
        plant_sim::PlantError::Spec { .. } => Failure::BadInput(e.into()),
        e => Failure::Runtime(anyhow::Error::from(e).context(format!("cannot build {env}"))),
    })
}
