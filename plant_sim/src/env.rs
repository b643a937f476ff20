//! The benchmark environments and the constants gymnasium 1.4 gives the MuJoCo ones.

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

/// How gymnasium draws the initial velocity around zero (positions are always uniform).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VelocityNoise {
    Uniform,
    Normal,
}

/// Constants of one environment class (gymnasium/envs/mujoco/*_v4.py).
#[derive(Debug, Clone, Copy)]
pub struct EnvSpec {
    pub id: EnvId,
    pub model_file: &'static str,
    /// sha256 of the model file in the gymnasium 1.4.0 wheel.
    pub model_sha256: &'static str,
    pub frame_skip: u32,
    pub obs_dim: usize,
    /// Leading qpos entries left out of the observation (the global x, or x and y).
    pub obs_skip_qpos: usize,
    /// Hopper and Walker2d clip the observed qvel to ±10.
    pub obs_clip_qvel: Option<f64>,
    pub reset_noise_scale: f64,
    pub velocity_noise: VelocityNoise,
    pub ctrl_cost_weight: f64,
}

impl EnvId {
    /// The gymnasium MuJoCo locomotion benchmarks.
    pub const MUJOCO: [EnvId; 4] = [EnvId::HalfCheetahV4, EnvId::HopperV4, EnvId::Walker2dV4, EnvId::AntV4];

    /// The gymnasium id (`as_str`).
    pub fn name(self) -> &'static str {
        self.as_str()
    }

    /// The MuJoCo constants (`None` for the native plants).
    pub fn mujoco_spec(self) -> Option<&'static EnvSpec> {
        match self {
            EnvId::HalfCheetahV4 => Some(&HALF_CHEETAH),
            EnvId::HopperV4 => Some(&HOPPER),
            EnvId::Walker2dV4 => Some(&WALKER2D),
            EnvId::AntV4 => Some(&ANT),
            EnvId::DubinsRejoin => None,
        }
    }

    pub fn is_mujoco(self) -> bool {
        self.mujoco_spec().is_some()
    }
}

static HALF_CHEETAH: EnvSpec = EnvSpec {
    id: EnvId::HalfCheetahV4,
    model_file: "half_cheetah.xml",
    model_sha256: "11797a5d69e8ac955e89ca6fdd3a0087f1c990094fda401ac51420de1b6c5494",
    frame_skip: 5,
    obs_dim: 17,
    obs_skip_qpos: 1,
    obs_clip_qvel: None,
    reset_noise_scale: 0.1,
    velocity_noise: VelocityNoise::Normal,
    ctrl_cost_weight: 0.1,
};

static HOPPER: EnvSpec = EnvSpec {
    id: EnvId::HopperV4,
    model_file: "hopper.xml",
    model_sha256: "3ce93a055ffdcd83c0c701d2400768e40d2cbb9532f3c4ae33377c27f8b39f9e",
    frame_skip: 4,
    obs_dim: 11,
    obs_skip_qpos: 1,
    obs_clip_qvel: Some(10.0),
    reset_noise_scale: 5e-3,
    velocity_noise: VelocityNoise::Uniform,
    ctrl_cost_weight: 1e-3,
};

static WALKER2D: EnvSpec = EnvSpec {
    id: EnvId::Walker2dV4,
    model_file: "walker2d.xml",
    model_sha256: "ac13373c7ac9003a5311c4704b314ed11149b3dd7600bbc02770487300f9ad2d",
    frame_skip: 4,
    obs_dim: 17,
    obs_skip_qpos: 1,
    obs_clip_qvel: Some(10.0),
    reset_noise_scale: 5e-3,
    velocity_noise: VelocityNoise::Uniform,
    ctrl_cost_weight: 1e-3,
};

static ANT: EnvSpec = EnvSpec {
    id: EnvId::AntV4,
    model_file: "ant.xml",
    model_sha256: "cd5f83ef0ea35b0969e65d360c5bacd5b74ccaef6b27e4433b5168c605e3e2be",
    frame_skip: 5,
    obs_dim: 27,
    obs_skip_qpos: 2,
    obs_clip_qvel: None,
    reset_noise_scale: 0.1,
    velocity_noise: VelocityNoise::Normal,
    ctrl_cost_weight: 0.5,
};
