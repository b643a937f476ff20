//! `zo train`: Augmented Random Search (Mania, Guy & Recht 2018, "ARS V2-t") on our own
//! plants, the trainer of the shipped default victims.
//!
//! The policy is a = clip(net(z)) with z the bundle normalizer's output, so what is trained
//! is exactly what the bundle runs. Each iteration perturbs the flat parameter vector θ
//! along N Gaussian directions δ_k, runs one episode at θ ± νδ_k for each, keeps the b best
//! directions and steps θ += α/(b·σ_R) Σ (r⁺ − r⁻) δ_k; the normalizer's running mean and
//! variance absorb every state visited. Episodes are spread over threads by index and
//! merged in index order, so a seed gives the same bundle for any thread count.

use crate::output::say;
use std::io::IsTerminal;
use std::time::Instant;

use controller::bundle::{Activation, Bundle, BundleMeta, Layer, Network, Normalizer, Role};
use controller::{BundlePolicy, Policy};
use plant_sim::{AnyPlant, EnvId, EnvRef, Plant};
use schedules::rng::{Rng, Stream};

use crate::cli::TrainArgs;
use crate::failure::{Classify, CmdResult, Failure, bad_input};

/// Shapes of the trained network: `hidden` tanh units per hidden layer (none = linear).
fn shapes(obs: usize, act: usize, hidden: &[usize]) -> Vec<(usize, usize)> {
    let widths: Vec<usize> = std::iter::once(obs).chain(hidden.iter().copied()).chain(std::iter::once(act)).collect();
    widths.windows(2).map(|w| (w[0], w[1])).collect()
}

fn network(theta: &[f64], shapes: &[(usize, usize)]) -> Network {
    let mut at = 0;
    let last = shapes.len() - 1;
    let layers = shapes
        .iter()
        .enumerate()
        .map(|(k, &(i, o))| {
            let weight = theta[at..at + i * o].iter().map(|&v| v as f32).collect();
            at += i * o;
            let bias = theta[at..at + o].iter().map(|&v| v as f32).collect();
            at += o;
            let activation = if k == last { Activation::Identity } else { Activation::Tanh };
            Layer::Dense { inputs: i, outputs: o, weight, bias, activation }
        })
        .collect();
    Network { pad: vec![], layers }
}

/// Welford running statistics of observations.
#[derive(Clone)]
struct Stats {
    n: f64,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl Stats {
    fn new(dim: usize) -> Stats {
        Stats { n: 0.0, mean: vec![0.0; dim], m2: vec![0.0; dim] }
    }
    fn push(&mut self, x: &[f64]) {
        self.n += 1.0;
        for ((m, s), v) in self.mean.iter_mut().zip(&mut self.m2).zip(x) {
            let d = v - *m;
            *m += d / self.n;
            *s += d * (v - *m);
        }
    }
    /// Chan et al.'s parallel merge.
    fn merge(&mut self, o: &Stats) {
        if o.n == 0.0 {
            return;
        }
        let n = self.n + o.n;
        for k in 0..self.mean.len() {
            let d = o.mean[k] - self.mean[k];
            self.m2[k] += o.m2[k] + d * d * self.n * o.n / n;
            self.mean[k] += d * o.n / n;
        }
        self.n = n;
    }
    /// Statistics equivalent to `count` states with the normalizer's mean and std.
    fn from_normalizer(norm: &Normalizer, count: f64) -> Stats {
        let m2 = norm.std.iter().map(|s| s * s * (count - 1.0)).collect();
        Stats { n: count, mean: norm.mean.clone(), m2 }
    }

    fn normalizer(&self) -> Normalizer {
        let std = self
            .m2
            .iter()
            .map(|s| if self.n > 1.0 { (s / (self.n - 1.0)).sqrt() } else { 1.0 })
            .map(|s| if s < 1e-8 { 1.0 } else { s })
            .collect();
        Normalizer { mean: self.mean.clone(), std, eps: 1e-8, clip: 10.0 }
    }
}

struct Episode {
    /// Training return (survival bonus removed where the benchmark pays one).
    shaped: f64,
    stats: Stats,
}

fn bundle(
    env: &EnvRef,
    plant: &AnyPlant,
    theta: &[f64],
    shapes: &[(usize, usize)],
    norm: Normalizer,
    source: String,
) -> Bundle {
    let meta = BundleMeta {
        role: Role::Victim,
        env: env.name().into(),
        normalizer: norm,
        action_low: plant.action_low().to_vec(),
        action_high: plant.action_high().to_vec(),
        source,
    };
    Bundle::new(meta, network(theta, shapes)).expect("a trained network is a valid bundle")
}

fn run_episode(plant: &mut AnyPlant, policy: &mut BundlePolicy, seed: u64, steps: usize, alive_bonus: f64) -> Episode {
    let mut stats = Stats::new(plant.obs_dim());
    let mut obs = vec![0.0; plant.obs_dim()];
    let mut action = vec![0.0; plant.act_dim()];
    plant.reset_from_seed(seed);
    policy.reset();
    let mut shaped = 0.0;
    for _ in 0..steps {
        plant.observe(&mut obs);
        stats.push(&obs);
        policy.act(&obs, &mut action);
        let out = plant.step_nominal(&action);
        shaped += out.reward - alive_bonus;
        if out.terminated {
            break;
        }
    }
    Episode { shaped, stats }
}

/// ARS subtracts the survival bonus of the envs that can fall (Mania et al. §3): what a
/// training return leaves out. The rejoin task pays none; a spec plant that can fall, its
/// constant reward terms.
fn alive_bonus(env: &EnvRef) -> f64 {
    match env {
        EnvRef::Builtin(e) if matches!(e, EnvId::HopperV4 | EnvId::Walker2dV4 | EnvId::AntV4) => 1.0,
        EnvRef::Spec(s) if s.file.can_fall() => s.file.reward.iter().filter_map(|r| r.constant).sum(),
        _ => 0.0,
    }
}

/// One ARS V2-t step: the `top` directions by max(r⁺, r⁻) (ties by index), θ += α/(b·σ_R)
/// Σ (r⁺ − r⁻) δ_k, σ_R the population std of the selected returns.
fn ars_update(theta: &mut [f64], deltas: &[Vec<f64>], plus: &[f64], minus: &[f64], top: usize, step_size: f64) {
    let mut order: Vec<usize> = (0..plus.len()).collect();
    order.sort_by(|&a, &b| plus[b].max(minus[b]).total_cmp(&plus[a].max(minus[a])).then(a.cmp(&b)));
    let top = &order[..top];
    let selected: Vec<f64> = top.iter().flat_map(|&k| [plus[k], minus[k]]).collect();
    let (_, sigma) = adversary::eval::mean_std(&selected);
    let scale = step_size / (top.len() as f64 * if sigma > 0.0 { sigma } else { 1.0 });
    for &k in top {
        let w = scale * (plus[k] - minus[k]);
        for (p, d) in theta.iter_mut().zip(&deltas[k]) {
            *p += w * d;
        }
    }
}

/// The bundle's `source` line: how it was trained.
fn source_line(args: &TrainArgs) -> String {
    let mut source = format!(
        "zo train --env {} --seed {} --iterations {} --directions {} --top {} --step-size {} --noise {} --hidden {:?} (ARS V2-t)",
        args.env, args.seed, args.iterations, args.directions, args.top, args.step_size, args.noise, args.hidden
    );
    if let Some(path) = &args.init {
        let name = path.file_name().map_or(String::new(), |n| n.to_string_lossy().into_owned());
        source.push_str(&format!(", lifted from {name}"));
    }
    source
}

pub fn run(args: TrainArgs) -> CmdResult {
    if args.directions == 0 || args.top == 0 || args.top > args.directions {
        return bad_input(format!("--top {} must be between 1 and --directions {}", args.top, args.directions));
    }
    if !(args.step_size > 0.0 && args.noise > 0.0) {
        return bad_input("--step-size and --noise must be > 0");
    }
    crate::output::check_writable("--out", &args.out)?;
    let env = &args.env;
    let threads = args.threads.max(1);
    let mut plants: Vec<AnyPlant> = (0..threads).map(|_| crate::failure::build_plant(env)).collect::<Result<_, _>>()?;
    let (obs, act) = (plants[0].obs_dim(), plants[0].act_dim());
    let steps = args.steps.unwrap_or_else(|| plants[0].episode_steps());
    let shapes = shapes(obs, act, &args.hidden);
    let dim: usize = shapes.iter().map(|(i, o)| i * o + o).sum();
    let alive_bonus = alive_bonus(env);
    let mut init = Rng::new(args.seed, Stream::Optimizer);
    // Linear policies start at zero (as ARS does); hidden layers need symmetry broken.
    let mut theta: Vec<f64> =
        if args.hidden.is_empty() { vec![0.0; dim] } else { (0..dim).map(|_| 0.1 * init.standard_normal()).collect() };
    let mut stats = Stats::new(obs);
    if let Some(path) = &args.init {
        let linear = crate::policy_io::load_bundle(path, &plants[0], Role::Victim)?;
        lift_linear(&linear, &shapes, &mut theta)
            .map_err(|e| Failure::BadInput(anyhow::anyhow!("--init {}: {e}", path.display())))?;
        stats = Stats::from_normalizer(&linear.meta.normalizer, INIT_STATE_COUNT);
    }
    let select_seeds = &args.select_seeds.0;
    if args.select_every > 0 && select_seeds.is_empty() {
        return bad_input("--select-seeds: no seeds given");
    }
    let mut best: Option<(f64, usize, Vec<f64>, Stats)> = None;
    let started = Instant::now();
    let show = std::io::stderr().is_terminal() && !args.json;
    let mut history = vec![];
    for iter in 0..args.iterations {
        let norm = stats.normalizer();
        let mut rng = Rng::from_raw_seed(args.seed.wrapping_mul(1_000_003).wrapping_add(iter as u64));
        let deltas: Vec<Vec<f64>> =
            (0..args.directions).map(|_| (0..dim).map(|_| rng.standard_normal()).collect()).collect();
        let starts: Vec<u64> = (0..args.directions).map(|_| rng.next_u64() % 1_000_000).collect();
        // Job j: direction j/2, sign + for even j.
        let jobs: Vec<usize> = (0..2 * args.directions).collect();
        let episodes: Vec<Episode> = adversary::par::map_chunks(&mut plants, &jobs, |plant, _, &j| {
            let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
            let k = j / 2;
            let params: Vec<f64> = theta.iter().zip(&deltas[k]).map(|(p, d)| p + sign * args.noise * d).collect();
            let b = bundle(env, plant, &params, &shapes, norm.clone(), String::new());
            let mut policy = BundlePolicy::new(&b);
            run_episode(plant, &mut policy, starts[k], steps, alive_bonus)
        });
        let (plus, minus): (Vec<f64>, Vec<f64>) =
            (0..args.directions).map(|k| (episodes[2 * k].shaped, episodes[2 * k + 1].shaped)).unzip();
        ars_update(&mut theta, &deltas, &plus, &minus, args.top, args.step_size);
        for e in &episodes {
            stats.merge(&e.stats);
        }
        let mean_shaped = (plus.iter().sum::<f64>() + minus.iter().sum::<f64>()) / jobs.len() as f64;
        history.push(mean_shaped);
        if args.select_every > 0 && (iter + 1) % args.select_every == 0 {
            let candidate = bundle(env, &plants[0], &theta, &shapes, stats.normalizer(), String::new());
            let score = validation_score(&mut plants[0], &candidate, select_seeds, steps);
            if best.as_ref().is_none_or(|b| score > b.0) {
                best = Some((score, iter + 1, theta.clone(), stats.clone()));
            }
        }
        if show {
            eprint!(
                "\r  iteration {}/{}  mean training return {mean_shaped:>9.1}  {:.0} s   ",
                iter + 1,
                args.iterations,
                started.elapsed().as_secs_f64()
            );
        }
    }
    if show {
        eprintln!();
    }
    let mut source = source_line(&args);
    let mut selected_iteration = None;
    if let Some((score, at, best_theta, best_stats)) = best {
        source.push_str(&format!(", iterate {at} kept (mean {score:.1} on seeds {:?})", select_seeds));
        theta = best_theta;
        stats = best_stats;
        selected_iteration = Some(at);
    }
    let mut normalizer = stats.normalizer();
    if args.fold_normalizer {
        fold_normalizer(&mut theta, &shapes, &normalizer);
        normalizer = Normalizer { mean: vec![0.0; obs], std: vec![1.0; obs], eps: 0.0, clip: normalizer.clip };
        source.push_str(", normalizer folded into the first layer");
    }
    let trained = bundle(env, &plants[0], &theta, &shapes, normalizer, source);
    trained.write(&args.out).runtime("cannot write the bundle")?;
    announce(&args, &trained, started.elapsed().as_secs_f64(), &history, selected_iteration);
    Ok(())
}

/// What `zo train` prints when the bundle is written.
fn announce(args: &TrainArgs, trained: &Bundle, wall: f64, history: &[f64], selected_iteration: Option<usize>) {
    if args.json {
        say!(
            "{}",
            serde_json::to_string(&crate::reports::TrainReport {
                bundle: args.out.clone(),
                env: args.env.name().into(),
                iterations: args.iterations,
                seed: args.seed,
                selected_iteration,
                sha256: trained.sha256.clone(),
                training_returns: history.to_vec(),
                wall_s: wall,
            })
            .expect("a report serializes")
        );
    } else {
        say!(
            "wrote {} after {} iterations in {wall:.0} s (sha256 {})",
            args.out.display(),
            args.iterations,
            &trained.sha256[..16]
        );
    }
}

/// Rewrites the first layer so that it reads raw observations: W' = W·diag(1/(σ+ε)),
/// b' = b − W'μ. Exact while the normalizer's clip is inactive (|z| < clip).
fn fold_normalizer(theta: &mut [f64], shapes: &[(usize, usize)], norm: &Normalizer) {
    let (inputs, outputs) = shapes[0];
    let (weight, rest) = theta.split_at_mut(inputs * outputs);
    let bias = &mut rest[..outputs];
    for (o, b) in bias.iter_mut().enumerate() {
        let row = &mut weight[o * inputs..(o + 1) * inputs];
        for ((w, m), sd) in row.iter_mut().zip(&norm.mean).zip(&norm.std) {
            *w /= sd + norm.eps;
            *b -= *w * m;
        }
    }
}

/// How many states a lifted policy's normalizer counts as: enough that the first
/// iterations' states move it only a little, as the linear policy's own training would.
const INIT_STATE_COUNT: f64 = 1e6;

/// The scale of the lifted units' pre-activations: small enough that tanh is nearly the
/// identity over the actions' range.
const LIFT_SCALE: f64 = 0.1;

/// Writes a linear policy `a = W z + b` into θ of a one-hidden-layer tanh network:
/// hidden unit k < act carries `s·(W z + b)_k`, the output reads it back with weight 1/s,
/// and the other hidden units keep their random input weights but start disconnected.
fn lift_linear(linear: &Bundle, shapes: &[(usize, usize)], theta: &mut [f64]) -> Result<(), String> {
    let [Layer::Dense { inputs, outputs, weight, bias, activation: Activation::Identity }] =
        linear.network.layers.as_slice()
    else {
        return Err("is not a linear policy (one dense layer, no activation)".into());
    };
    let [(obs, hidden), (h2, act)] = shapes else {
        return Err("lifting needs exactly one --hidden layer".into());
    };
    if (inputs, outputs) != (obs, act) || hidden < act || h2 != hidden {
        return Err(format!("is {inputs}→{outputs}; the network is {obs}→{hidden}→{act} (needs --hidden ≥ {act})"));
    }
    let (w1, rest) = theta.split_at_mut(obs * hidden);
    let (b1, rest) = rest.split_at_mut(*hidden);
    let (w2, b2) = rest.split_at_mut(hidden * act);
    for k in 0..*act {
        for i in 0..*obs {
            w1[k * obs + i] = LIFT_SCALE * weight[k * obs + i] as f64;
        }
        b1[k] = LIFT_SCALE * bias[k] as f64;
    }
    w2.iter_mut().for_each(|w| *w = 0.0);
    for k in 0..*act {
        w2[k * hidden + k] = 1.0 / LIFT_SCALE;
    }
    b2.iter_mut().for_each(|b| *b = 0.0);
    Ok(())
}

/// Mean deterministic return (the benchmark's own reward) over `seeds`.
fn validation_score(plant: &mut AnyPlant, candidate: &Bundle, seeds: &[u64], steps: usize) -> f64 {
    let policy = BundlePolicy::new(candidate);
    let eval = adversary::eval::evaluate(plant, &policy, &adversary::eval::Baseline::None, seeds, steps);
    eval.mean
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folded_normalizer_reads_raw_observations_as_the_normalized_policy_did() {
        let env = &EnvRef::from(EnvId::DubinsRejoin);
        let plant = AnyPlant::new(env).unwrap();
        let (obs, act) = (plant.obs_dim(), plant.act_dim());
        let mut rng = Rng::new(3, Stream::Optimizer);
        let norm = Normalizer {
            mean: (0..obs).map(|_| 0.3 * rng.standard_normal()).collect(),
            std: (0..obs).map(|_| 0.05 + rng.uniform()).collect(),
            eps: 1e-8,
            clip: 10.0,
        };
        let net = shapes(obs, act, &[16]);
        let dim: usize = net.iter().map(|(i, o)| i * o + o).sum();
        let theta: Vec<f64> = (0..dim).map(|_| 0.3 * rng.standard_normal()).collect();
        let mut folded_theta = theta.clone();
        fold_normalizer(&mut folded_theta, &net, &norm);
        let identity = Normalizer { mean: vec![0.0; obs], std: vec![1.0; obs], eps: 0.0, clip: 10.0 };
        let normalized = bundle(env, &plant, &theta, &net, norm, String::new());
        let folded = bundle(env, &plant, &folded_theta, &net, identity, String::new());
        let (mut a, mut b) = (BundlePolicy::new(&normalized), BundlePolicy::new(&folded));
        let (mut ya, mut yb) = (vec![0.0; act], vec![0.0; act]);
        let mut worst: f64 = 0.0;
        for _ in 0..200 {
            let o: Vec<f64> = (0..obs).map(|_| rng.uniform_in(-1.0, 1.0)).collect();
            a.act(&o, &mut ya);
            b.act(&o, &mut yb);
            worst = ya.iter().zip(&yb).map(|(p, q)| (p - q).abs()).fold(worst, f64::max);
        }
        // Only the f32 rounding of the rewritten weights differs.
        assert!(worst < 1e-4, "folded policy differs by {worst}");
    }

    #[test]
    fn a_lifted_linear_policy_acts_like_the_linear_one_and_bad_shapes_are_refused() {
        let env = &EnvRef::from(EnvId::HalfCheetahV4);
        let plant = AnyPlant::new(env).unwrap();
        let (obs, act) = (plant.obs_dim(), plant.act_dim());
        let mut rng = Rng::new(7, Stream::Optimizer);
        let norm = Normalizer { mean: vec![0.0; obs], std: vec![1.0; obs], eps: 1e-8, clip: 10.0 };
        let lin_shapes = shapes(obs, act, &[]);
        let lin_theta: Vec<f64> = (0..obs * act + act).map(|_| 0.1 * rng.standard_normal()).collect();
        let linear = bundle(env, &plant, &lin_theta, &lin_shapes, norm.clone(), String::new());
        let mlp_shapes = shapes(obs, act, &[16]);
        let dim: usize = mlp_shapes.iter().map(|(i, o)| i * o + o).sum();
        let mut theta: Vec<f64> = (0..dim).map(|_| 0.1 * rng.standard_normal()).collect();
        lift_linear(&linear, &mlp_shapes, &mut theta).unwrap();
        let mlp = bundle(env, &plant, &theta, &mlp_shapes, norm, String::new());
        let (mut a, mut b) = (BundlePolicy::new(&linear), BundlePolicy::new(&mlp));
        let (mut ya, mut yb) = (vec![0.0; act], vec![0.0; act]);
        let mut worst: f64 = 0.0;
        for _ in 0..200 {
            let z: Vec<f64> = (0..obs).map(|_| rng.standard_normal()).collect();
            a.act_on_z(&z, &mut ya);
            b.act_on_z(&z, &mut yb);
            worst = ya.iter().zip(&yb).map(|(p, q)| (p - q).abs()).fold(worst, f64::max);
        }
        // tanh(s·u)/s = u − s²u³/3 + …: about 1e-2 at |u| = 1 with s = 0.1.
        assert!(worst > 0.0 && worst < 0.02, "lifted policy differs by {worst}");

        assert!(lift_linear(&linear, &shapes(obs, act, &[4]), &mut vec![0.0; dim]).is_err(), "hidden < act");
        assert!(lift_linear(&linear, &shapes(obs, act, &[8, 8]), &mut vec![0.0; 10_000]).is_err(), "two layers");
        assert!(lift_linear(&mlp, &mlp_shapes, &mut theta).unwrap_err().contains("not a linear policy"));
    }
}
