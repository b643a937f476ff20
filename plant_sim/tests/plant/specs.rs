//! Spec files: the four built-in MuJoCo plants are their shipped specs (`plant_sim/specs/`,
//! embedded in the crate and run by `SpecPlant`; tests/e2e/gym_parity.rs holds them to
//! gymnasium's own classes), the same file read from disk as a user's spec steps bit for bit
//! like the built-in — resets, observations, rewards, terminations, any held duration,
//! snapshots — and bad specs are refused naming the field.

use std::path::PathBuf;
use std::sync::Arc;

use plant_sim::spec::LoadedSpec;
use plant_sim::{AnyPlant, EnvId, EnvRef, Plant, PlantError, SpecPlant, random_actions};
use schedules::timing::Integration;

fn spec(file: &str) -> Arc<LoadedSpec> {
    Arc::new(LoadedSpec::read(&plant_sim::spec::shipped_dir().join(file)).unwrap())
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn the_builtin_plants_are_their_shipped_specs_and_step_as_the_files_do() {
    for (env, file) in [
        (EnvId::HalfCheetahV4, "half_cheetah.toml"),
        (EnvId::HopperV4, "hopper.toml"),
        (EnvId::Walker2dV4, "walker2d.toml"),
        (EnvId::AntV4, "ant.toml"),
    ] {
        let mut builtin = AnyPlant::new(env).unwrap();
        let mut spec = SpecPlant::new(spec(file)).unwrap();
        // Named as the built-in, not as the file (schedules and reports say `Hopper-v4`).
        assert_eq!((builtin.env_name(), builtin.env()), (env.name(), Some(env)));
        assert!(matches!(builtin.env_ref(), EnvRef::Builtin(e) if e == env));
        let AnyPlant::Spec(inner) = &builtin else { panic!("{env} is not run from its spec") };
        assert_eq!(inner.spec().sha256, spec.spec().sha256, "{env}: the embedded spec is not {file}");
        assert_eq!((spec.obs_dim(), spec.act_dim()), (builtin.obs_dim(), builtin.act_dim()), "{env}");
        assert_eq!(spec.action_low(), builtin.action_low());
        assert_eq!(spec.period(), builtin.period());
        let (mut a, mut b) = (vec![0.0; builtin.obs_dim()], vec![0.0; builtin.obs_dim()]);
        let mut compared = 0;
        for seed in 0..3u64 {
            builtin.reset_from_seed(seed);
            spec.reset_from_seed(seed);
            assert_eq!(builtin.joint_state(), spec.joint_state(), "{env} seed {seed}: reset");
            // Gentler actions on later seeds keep the hoppers up longer.
            let scale = [1.0, 0.3, 0.1][seed as usize];
            let actions: Vec<Vec<f64>> = random_actions(&builtin, 120, seed)
                .into_iter()
                .map(|a| a.into_iter().map(|v| v * scale).collect())
                .collect();
            let (mut snap_b, mut snap_s) = (builtin.new_snapshot(), spec.new_snapshot());
            let period = builtin.period().dt();
            for (k, act) in actions.iter().enumerate() {
                // Held durations across [0, 2ΔT] and both timing models, a restore midway.
                let held = [1.0, 0.5, 1.5, 0.0, 2.0][k % 5] * period;
                let mode = if k % 2 == 0 { Integration::Exact } else { Integration::Scaled };
                if k == 40 {
                    builtin.save(&mut snap_b);
                    spec.save(&mut snap_s);
                    for p in [&mut builtin as &mut dyn Plant, &mut spec] {
                        for a in &actions[..10] {
                            p.step(a, period, Integration::Exact);
                        }
                    }
                    builtin.restore(&snap_b);
                    spec.restore(&snap_s);
                }
                let (ob, os) = (builtin.step(act, held, mode), spec.step(act, held, mode));
                builtin.observe(&mut a);
                spec.observe(&mut b);
                let at = format!("{env} seed {seed} step {k}");
                assert_eq!(bits(&a), bits(&b), "{at}: observation");
                assert_eq!(ob.reward.to_bits(), os.reward.to_bits(), "{at}: reward {} vs {}", ob.reward, os.reward);
                assert_eq!(ob.terminated, os.terminated, "{at}: terminated");
                compared += 1;
                if ob.terminated {
                    break;
                }
            }
        }
        println!("{env}: {compared} steps bit-identical");
    }
}

#[test]
fn shipped_specs_load_and_are_found_by_name() {
    let names: Vec<String> = plant_sim::spec::shipped().into_iter().map(|(n, _)| n).collect();
    for want in ["Humanoid-v4", "InvertedDoublePendulum-v4", "InvertedPendulum-v4", "Reacher-v4", "Swimmer-v4"] {
        assert!(names.iter().any(|n| n == want), "{want} not shipped: {names:?}");
        let env = EnvRef::parse(&want.to_lowercase()).unwrap();
        assert_eq!(env.name(), want);
        let plant = AnyPlant::new(env).unwrap();
        let dims = (plant.obs_dim(), plant.act_dim());
        let expected = match want {
            "Humanoid-v4" => (376, 17),
            "InvertedDoublePendulum-v4" => (11, 1),
            "InvertedPendulum-v4" => (4, 1),
            "Reacher-v4" => (11, 2),
            _ => (8, 2),
        };
        assert_eq!(dims, expected, "{want}");
    }
    assert!(matches!(EnvRef::parse("hopper-v4").unwrap(), EnvRef::Builtin(EnvId::HopperV4)));
}

fn write(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("zo-spec-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn bad_specs_are_refused_naming_the_field() {
    let hopper = plant_sim::models_dir().join("hopper.xml");
    let base = |rest: &str| format!("name = \"MyHopper\"\nmjcf = \"{}\"\nframe_skip = 4\n{rest}", hopper.display());
    let cases = [
        (
            "unknown.toml",
            base("observation = [{ of = \"qacc\" }]"),
            "observation[0].of: `qacc`: unknown quantity `qacc`",
        ),
        ("range.toml", base("observation = [{ of = \"qpos[3:20]\" }]"), "index 20 is out of range: qpos has 6 entries"),
        ("body.toml", base("observation = [{ of = \"body:nose\" }]"), "the model has no body named `nose`"),
        (
            "two.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ constant = 1.0, ctrl_cost = 0.1 }]"),
            "reward[0]: give exactly one of",
        ),
        (
            "scalar.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ forward_velocity = \"qpos[0:2]\" }]"),
            "reward[0].forward_velocity: needs one entry",
        ),
        ("field.toml", base("observation = [{ of = \"qpos\" }]\ncolour = 3"), "unknown field `colour`"),
        (
            "missing.toml",
            "name = \"X\"\nmjcf = \"nowhere.xml\"\nframe_skip = 1\nobservation = [{ of = \"qpos\" }]".to_string(),
            "mjcf: cannot read",
        ),
        (
            "builtin.toml",
            base("observation = [{ of = \"qpos\" }]").replace("MyHopper", "hopper-v4"),
            "is a built-in plant's name",
        ),
        // The terms and resets gymnasium's tasks need, misused.
        (
            "cap.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ constant = 1.0, cap = 2.0 }]"),
            "reward[0].cap: 2: a cap bounds a cost term",
        ),
        (
            "clip.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ ctrl_cost = 0.1, clip = 1.0 }]"),
            "reward[0].clip: clips a square term's entries",
        ),
        (
            "clip_range.toml",
            base("observation = [{ of = \"qpos\", clip = [1.0, -1.0] }]"),
            "observation[0].clip: [1, -1]: low must be below high",
        ),
        ("clip_zero.toml", base("observation = [{ of = \"qpos\", clip = 0.0 }]"), "observation[0].clip: 0 must be > 0"),
        (
            "square_clip_nan.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ square = \"qpos\", clip = [nan, 1.0] }]"),
            "reward[0].clip: [NaN, 1]: low must be below high",
        ),
        (
            "keep_going.toml",
            base("terminate_when_unhealthy = false\nobservation = [{ of = \"qpos\" }]"),
            "terminate_when_unhealthy = false: no healthy list",
        ),
        (
            "per.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ constant = 1.0, per = \"timestep\" }]"),
            "reward[0].per: belongs to a linear term",
        ),
        (
            "linear.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ linear = \"qvel\" }]"),
            "reward[0].linear: needs one entry",
        ),
        (
            "when.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ constant = 1.0, when = \"sometimes\" }]"),
            "unknown variant `sometimes`",
        ),
        (
            "draw.toml",
            base(
                "observation = [{ of = \"qpos\" }]\n[reset]\ndraw = [{ of = \"qvel[0:2]\", low = [0, 0], high = [1, 1] }]",
            ),
            "reset.draw[0].of: must name qpos entries",
        ),
        (
            "box.toml",
            base(
                "observation = [{ of = \"qpos\" }]\n[reset]\ndraw = [{ of = \"qpos[0:2]\", low = [0, 0], high = [0.1, 0.1], away_from = [0, 0], min_distance = 1.0 }]",
            ),
            "reset.draw[0].min_distance: no point of the box is farther than 1",
        ),
        (
            "width.toml",
            base(
                "observation = [{ of = \"qpos\" }]\n[reset]\ndraw = [{ of = \"qpos[0:2]\", low = [0], high = [1, 1] }]",
            ),
            "reset.draw[0].low: 1 entries, `qpos[0:2]` has 2",
        ),
        (
            "zero.toml",
            base("observation = [{ of = \"qpos\" }]\n[reset]\nzero = [\"ctrl\"]"),
            "reset.zero[0]: `ctrl` must be a qpos or qvel slice",
        ),
        (
            "noise.toml",
            base("observation = [{ of = \"qpos\" }]\n[reset]\nposition_noise = [0.1, 0.2]"),
            "reset.position_noise: 2 entries, the model has 6",
        ),
        (
            "negative.toml",
            base("observation = [{ of = \"qpos\" }]\n[reset]\nvelocity_noise = -1.0"),
            "reset.velocity_noise: entry 0: -1 must be a finite number ≥ 0",
        ),
        (
            "limit.toml",
            base("time_limit = 0\nobservation = [{ of = \"qpos\" }]"),
            "time_limit: an episode needs at least one step",
        ),
        // Values that parse but would make every reward or episode wrong.
        (
            "nan_cost.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ ctrl_cost = nan }]"),
            "reward[0].ctrl_cost: NaN: a cost's weight must be a finite number ≥ 0",
        ),
        (
            "inf_cost.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ ctrl_cost = inf }]"),
            "reward[0].ctrl_cost: inf: a cost's weight",
        ),
        (
            "negative_cost.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ ctrl_cost = -0.1 }]"),
            "reward[0].ctrl_cost: -0.1: a cost's weight must be a finite number ≥ 0",
        ),
        (
            "nan_constant.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ constant = nan }]"),
            "reward[0].constant: NaN is not a finite number",
        ),
        (
            "nan_offset.toml",
            base("observation = [{ of = \"qpos\" }]\nreward = [{ square = \"qpos[0]\", offset = inf }]"),
            "reward[0].offset: inf is not a finite number",
        ),
        (
            "nan_bound.toml",
            base("observation = [{ of = \"qpos\" }]\nhealthy = [{ of = \"qpos[1]\", above = nan }]"),
            "healthy[0].above: NaN is not a bound",
        ),
        (
            "empty_bound.toml",
            base("observation = [{ of = \"qpos\" }]\nhealthy = [{ of = \"qpos[1]\", above = 2.0, below = 1.0 }]"),
            "healthy[0]: above 2 and below 1 leave no healthy value",
        ),
        (
            "within.toml",
            base("observation = [{ of = \"qpos\" }]\nhealthy = [{ of = \"qpos[1]\", within = 0.0 }]"),
            "healthy[0].within: 0 must be > 0",
        ),
        ("empty_index.toml", base("observation = [{ of = \"qpos[]\" }]"), "`qpos[]`: an empty index"),
        (
            "wide.toml",
            base(&format!("observation = [{}]", vec!["{ of = \"qvel\" }"; 65].join(", "))),
            "observation: 390 entries; the real-time messages carry at most 384",
        ),
        (
            "min_distance.toml",
            base(
                "observation = [{ of = \"qpos\" }]\n[reset]\ndraw = [{ of = \"qpos[0:2]\", low = [0, 0], high = [1, 1], away_from = [0, 0], min_distance = nan }]",
            ),
            "reset.draw[0].min_distance: NaN must be a finite number ≥ 0",
        ),
        (
            // One ulp below the farthest corner's distance, √2: a sliver no draw would hit.
            "sliver.toml",
            base(
                "observation = [{ of = \"qpos\" }]\n[reset]\ndraw = [{ of = \"qpos[0:2]\", low = [0, 0], high = [1, 1], away_from = [0, 0], min_distance = 1.414213562373095 }]",
            ),
            "is too small to draw from (0 of 100000 uniform draws landed there)",
        ),
        (
            "gym.toml",
            "name = \"G\"\nmjcf = \"gymnasium:pusher_v4.xml\"\nframe_skip = 1\nobservation = [{ of = \"qpos\" }]"
                .to_string(),
            "gymnasium 1.4.0 has no model `pusher_v4.xml` (it has ant.xml,",
        ),
    ];
    for (file, text, want) in cases {
        let path = write(file, &text);
        let err = EnvRef::parse(path.to_str().unwrap()).and_then(AnyPlant::new).map(|_| ()).unwrap_err();
        assert!(matches!(err, PlantError::Spec { .. }), "{file}: {err}");
        let msg = err.to_string();
        assert!(msg.contains(want), "{file}: {msg}");
        assert!(msg.contains(file), "{file}: the message names the file: {msg}");
    }
    // An MJCF that does not compile.
    let xml = write("broken.xml", "<mujoco><worldbody><body></mujoco>");
    let path = write(
        "broken.toml",
        &format!("name = \"B\"\nmjcf = \"{}\"\nframe_skip = 1\nobservation = [{{ of = \"qpos\" }}]", xml.display()),
    );
    let msg = EnvRef::parse(path.to_str().unwrap()).and_then(AnyPlant::new).map(|_| ()).unwrap_err().to_string();
    assert!(msg.contains("mjcf: MuJoCo could not compile"), "{msg}");
    let err = EnvRef::parse("NoSuchPlant-v9").unwrap_err().to_string();
    assert!(err.contains("Reacher-v4") && err.contains("NAME.toml"), "{err}");
}

/// `tools/scripts/setup.sh` unpacks exactly the models `plant_sim` knows the wheel has.
#[test]
fn setup_unpacks_every_gymnasium_model() {
    let setup = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/scripts/setup.sh")).unwrap();
    let line = setup.lines().find(|l| l.starts_with("MODELS=\"")).expect("setup.sh sets MODELS");
    let listed: Vec<&str> = line.trim_start_matches("MODELS=\"").trim_end_matches('"').split_whitespace().collect();
    assert_eq!(listed, plant_sim::GYMNASIUM_MODELS.to_vec());
    for model in plant_sim::GYMNASIUM_MODELS {
        assert!(plant_sim::models_dir().join(model).is_file(), "{model} is not unpacked");
    }
}

/// Per-entry reset noise: a zero scale leaves that entry at the model's pose.
#[test]
fn reset_noise_can_be_given_per_entry() {
    let hopper = plant_sim::models_dir().join("hopper.xml");
    let text = format!(
        "name = \"MyHopper\"\nmjcf = \"{}\"\nframe_skip = 4\nobservation = [{{ of = \"qpos\" }}]\n\
         [reset]\nposition_noise = [0, 0, 0, 0, 0, 0.1]\nvelocity_noise = 0.01",
        hopper.display()
    );
    let path = write("per_entry.toml", &text);
    let mut plant = AnyPlant::new(EnvRef::parse(path.to_str().unwrap()).unwrap()).unwrap();
    let mut last = vec![];
    for seed in 0..5 {
        plant.reset_from_seed(seed);
        let s = plant.joint_state();
        assert_eq!(&s.qpos[..5], &[0.0, 1.25, 0.0, 0.0, 0.0], "seed {seed}: the unscaled entries moved");
        assert!(s.qpos[5] != 0.0 && s.qpos[5].abs() <= 0.1, "seed {seed}: {}", s.qpos[5]);
        assert!(s.qvel.iter().all(|v| v.abs() <= 0.01 && *v != 0.0), "seed {seed}: {:?}", s.qvel);
        last.push(s.qpos[5]);
    }
    last.dedup();
    assert_eq!(last.len(), 5, "each seed draws its own");
}
