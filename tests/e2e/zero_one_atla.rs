//! A short Zero-One attack on the paper's own HalfCheetah Nominal victim (ATLA release):
//! every threat lowers the reward against the clean episode from the same start, and the
//! schedule it writes replays to the same total, bit for bit. The paper-strength runs
//! (budget 1500, 1000 steps, 10 seeds) are `zo report paper` and `zo report strength`
//! (docs/results/paper-1500, docs/results/strength), too long for CI.

use adversary::eval::{Baseline, evaluate};
use adversary::objective::Reward;
use adversary::optim::OptimizerKind;
use adversary::replay::replay;
use adversary::search::{AttackConfig, TimePrior, optimize};
use controller::BundlePolicy;
use controller::atla::{EnvInfo, import};
use plant_sim::{AnyPlant, EnvId, Plant};
use schedules::protocol::Protocol;
use schedules::schedule::{Schedule, Threat};
use zo_tests::{atla_dir_or_skip, scratch_dir};

#[test]
fn short_attack_on_the_paper_nominal_cheetah_lowers_reward_and_replays() {
    let Some(dir) = atla_dir_or_skip("short_attack_on_the_paper_nominal_cheetah_lowers_reward_and_replays") else {
        return;
    };
    let env = EnvId::HalfCheetahV4;
    let mut plant = AnyPlant::new(env).unwrap();
    let info = EnvInfo {
        name: plant.env_name().into(),
        obs_dim: plant.obs_dim(),
        action_low: plant.action_low().to_vec(),
        action_high: plant.action_high().to_vec(),
    };
    let bundle = import(&dir.join("PPO/model-ppo-halfcheetah.model"), &info, None).unwrap();
    let victim = BundlePolicy::new(&bundle);
    let (seed, steps) = (3, 60);
    let clean = evaluate(&mut plant, &victim, &Baseline::None, &[seed], steps).mean;
    let scratch = scratch_dir("zero_one_atla");
    for threat in [Threat::Observation, Threat::Timing, Threat::Combined] {
        // SRACOS in pairs without look-ahead or time prior: the short search this test sizes.
        let strongest = adversary::strongest::Search::strongest(Protocol::Design, &env.into(), threat, 0.15, 20, 40);
        let cfg = AttackConfig {
            optimizer: OptimizerKind::Sracos,
            batch: 2,
            lookahead: 0,
            prior: TimePrior::None,
            ..strongest.config(seed, steps, 2)
        };
        let out = optimize(env, &victim, &bundle.sha256, &cfg, &Reward, |_| {}).unwrap();
        let attacked = out.schedule.summary.total_reward;
        eprintln!("{threat:<8}: clean {clean:8.1} → attacked {attacked:8.1} over {steps} steps");
        assert!(attacked < clean - 20.0, "{threat}: {attacked} is not below clean {clean}");
        let path = scratch.join(format!("{threat}.json"));
        out.schedule.write(&path).unwrap();
        let back = Schedule::read(&path).unwrap();
        back.check_target(env.name(), &bundle.sha256, &plant.period()).unwrap();
        let episode = replay(&mut plant, &victim, &back).unwrap();
        assert_eq!(episode.total_reward.to_bits(), attacked.to_bits(), "{threat}: replay differs");
    }
}
