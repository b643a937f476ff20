//! How `zo` classifies the libraries' errors: the shared [`Failure`] (bad input exits 2,
//! anything else 1), and the `zo` flag each attack setting is named by in messages.

pub use schedules::process::{Classify, CmdResult, Failure, bad_input};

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
        Setting::Continuation => "--continuation",
        Setting::Robust => "--robust-draws",
        Setting::RobustReplay => "--robust-replay",
        Setting::TimeAmplitude => "--time-amplitude",
        Setting::Integration => "--timing",
        Setting::TimePrior => "--time-prior",
        Setting::Env => "--env",
        Setting::Objective => "--objective",
    }
}

/// Bad input, worded with the flag: `--eps 0: the observation budget must be …`.
pub fn config_failure(e: adversary::search::ConfigError) -> Failure {
    Failure::bad(format!("{} {}: {}", flag(e.setting), e.value, e.reason))
}

/// A search's failure: a setting out of range is bad input (worded with its flag), the
/// rest happened at run time.
pub fn attack_failure(e: adversary::search::AttackError) -> Failure {
    match e {
        adversary::search::AttackError::Config(c) => config_failure(c),
        other => Failure::Runtime(other.into()),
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
