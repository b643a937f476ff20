//! A MuJoCo plant built from a spec file ([`crate::spec`]).
//!
//! It steps like the built-in plants (the same timing model, `plan_substeps`), and keeps
//! what it reads from MuJoCo's derived data — the observation, the reward's quantities, the
//! health verdict — in a cache computed right after each reset and each step, which its
//! snapshots carry. MuJoCo's `mj_setState` restores only the integration state, so reading
//! derived arrays (`xpos`, `site_xpos`, `cinert`, ...) after a restore would see whatever
//! was simulated last; the cache makes a restored plant observe exactly what the original
//! did.

use std::sync::Arc;

use schedules::rng::{Rng, Stream};
use schedules::timing::{ControlPeriod, Integration, plan_substeps};

use crate::mujoco::{Array, Sim};
use crate::plant::{InitialState, Plant, Snapshot, StepOutcome};
use crate::spec::{LoadedSpec, Map, NoiseKind, Quantity, Source, When, quantity};
use crate::{EnvId, PlantError};

/// The widest observation and action a spec plant may have: what the real-time messages
/// carry (`schedules::ipc::MAX_OBS`, `MAX_ACT`; the plant_sim binary asserts they agree).
pub const MAX_OBS_WIDTH: usize = 384;
pub const MAX_ACT_WIDTH: usize = 32;

/// Uniform draws a reset draw's acceptance region must be hit by at least once when the
/// spec loads (so a reset's expected redraws stay bounded).
const RESET_PROBE: usize = 100_000;

#[derive(Debug, Clone)]
struct ObsTerm {
    q: Quantity,
    clip: Option<(f64, f64)>,
    map: Option<Map>,
}

#[derive(Debug, Clone)]
enum Term {
    /// weight · Δq / held, with q cached at `slot`.
    Forward {
        slot: usize,
        weight: f64,
    },
    Constant(f64),
    /// −min(weight · Σ aᵢ², cap).
    CtrlCost {
        weight: f64,
        cap: Option<f64>,
    },
    /// −min(weight · Σ (clip(q) − offset)², cap) over `len` values after the step at `slot`.
    Square {
        slot: usize,
        len: usize,
        weight: f64,
        offset: f64,
        clip: Option<(f64, f64)>,
        cap: Option<f64>,
    },
    /// weight · q (÷ the model's timestep with `per_timestep`), q after the step at `slot`.
    Linear {
        slot: usize,
        weight: f64,
        per_timestep: bool,
    },
    /// −min(weight · ‖q‖, cap) over `len` values from `slot`.
    Norm {
        slot: usize,
        len: usize,
        weight: f64,
        at: When,
        cap: Option<f64>,
    },
}

/// A reward term and whether it is paid only on a step that ends healthy.
#[derive(Debug, Clone)]
struct PaidTerm {
    term: Term,
    healthy_only: bool,
}

/// A box draw at reset: qpos[start..end] ~ U(low, high), redrawn while within
/// `min_distance` of `away_from`.
#[derive(Debug, Clone)]
struct Draw {
    start: usize,
    low: Vec<f64>,
    high: Vec<f64>,
    away: Option<(Vec<f64>, f64)>,
}

#[derive(Debug, Clone)]
struct Condition {
    q: Quantity,
    above: Option<f64>,
    below: Option<f64>,
    within: Option<f64>,
    finite: bool,
    inclusive: bool,
}

impl Condition {
    fn holds(&self, values: &[f64]) -> bool {
        values.iter().all(|&v| {
            let lo = self.above.is_none_or(|a| if self.inclusive { a <= v } else { a < v });
            let hi = self.below.is_none_or(|b| if self.inclusive { v <= b } else { v < b });
            let within = self.within.is_none_or(|w| -w < v && v < w);
            let finite = !self.finite || v.is_finite();
            lo && hi && within && finite
        })
    }
}

/// What the plant read after the last reset or step.
#[derive(Debug, Clone, PartialEq)]
struct Readings {
    obs: Vec<f64>,
    /// The reward terms' quantities, at their slots.
    values: Vec<f64>,
    healthy: bool,
}

/// A plant from a spec file.
#[derive(Debug)]
pub struct SpecPlant {
    spec: Arc<LoadedSpec>,
    /// The spec's name, for the `&'static str` the Plant trait hands out (one small leak
    /// per plant built; plants are built a handful of times per process).
    name: &'static str,
    sim: Sim,
    period: ControlPeriod,
    low: Vec<f64>,
    high: Vec<f64>,
    obs: Vec<ObsTerm>,
    obs_dim: usize,
    /// Quantities read into `Readings::values`, and where each starts.
    value_quantities: Vec<(usize, Quantity)>,
    terms: Vec<PaidTerm>,
    conditions: Vec<Condition>,
    /// Whether an unhealthy step ends the episode (`terminate_when_unhealthy`).
    terminates: bool,
    goal: Option<(usize, usize, f64)>,
    draws: Vec<Draw>,
    /// The reset noise's scale for each qpos and each qvel entry.
    position_noise: Vec<f64>,
    velocity_noise: Vec<f64>,
    /// Slices zeroed last at reset: (qpos?, start, end).
    zeros: Vec<(bool, usize, usize)>,
    needs_rne: bool,
    readings: Readings,
    /// The built-in plant this spec is (`HalfCheetah-v4`, …), named as such.
    builtin: Option<EnvId>,
}

/// Turns a spec file's quantities into the model's slices while `SpecPlant::new` reads it:
/// each error names the field, and the values the reward reads get their slots.
struct Resolver<'a> {
    sim: &'a Sim,
    path: &'a std::path::Path,
    /// Whether a quantity reads the external contact forces (`cfrc_ext`, computed on demand).
    needs_rne: bool,
    value_quantities: Vec<(usize, Quantity)>,
    slots: usize,
}

impl Resolver<'_> {
    fn err(&self, msg: String) -> PlantError {
        PlantError::Spec { path: self.path.to_path_buf(), msg }
    }

    fn resolve(&mut self, field: String, text: &str) -> Result<Quantity, PlantError> {
        let q = quantity(self.sim, text).map_err(|m| self.err(format!("{field}: {m}")))?;
        self.needs_rne |= [Some(q.a), q.minus].iter().flatten().any(|s| s.source == Source::Array(Array::CfrcExt));
        Ok(q)
    }

    /// A slot in the values read after each step, for a quantity the reward uses.
    fn slot(&mut self, q: Quantity) -> usize {
        let at = self.slots;
        self.slots += q.len();
        self.value_quantities.push((at, q));
        at
    }

    fn observation(&mut self, items: &[crate::spec::ObservationItem]) -> Result<Vec<ObsTerm>, PlantError> {
        if items.is_empty() {
            return Err(self.err("observation: lists no quantity".into()));
        }
        let mut obs = vec![];
        for (i, item) in items.iter().enumerate() {
            let q = self.resolve(format!("observation[{i}].of"), &item.of)?;
            let clip = match item.clip.map(crate::spec::Clip::bounds).transpose() {
                Ok(c) => c,
                Err(e) => return Err(self.err(format!("observation[{i}].clip: {e}"))),
            };
            obs.push(ObsTerm { q, clip, map: item.map });
        }
        Ok(obs)
    }

    fn reward_term(&mut self, i: usize, r: &crate::spec::RewardItem) -> Result<PaidTerm, PlantError> {
        let field = |k: &str| format!("reward[{i}].{k}");
        let kinds = [
            r.forward_velocity.is_some(),
            r.constant.is_some(),
            r.ctrl_cost.is_some(),
            r.square.is_some(),
            r.norm.is_some(),
            r.linear.is_some(),
        ];
        if kinds.iter().filter(|&&k| k).count() != 1 {
            return Err(self.err(format!(
                "reward[{i}]: give exactly one of forward_velocity, constant, ctrl_cost, square, norm, linear"
            )));
        }
        let weight = r.weight.unwrap_or(1.0);
        if !weight.is_finite() {
            return Err(self.err(format!("{}: {weight} is not a finite number", field("weight"))));
        }
        if let Some(c) = r.constant
            && !c.is_finite()
        {
            return Err(self.err(format!("{}: {c} is not a finite number", field("constant"))));
        }
        if let Some(w) = r.ctrl_cost
            && !(w.is_finite() && w >= 0.0)
        {
            let why = "a cost's weight must be a finite number ≥ 0 (the term is subtracted)";
            return Err(self.err(format!("{}: {w}: {why}", field("ctrl_cost"))));
        }
        if let Some(o) = r.offset
            && !o.is_finite()
        {
            return Err(self.err(format!("{}: {o} is not a finite number", field("offset"))));
        }
        let is_cost = r.ctrl_cost.is_some() || r.square.is_some() || r.norm.is_some();
        if let Some(cap) = r.cap
            && (!is_cost || !(cap >= 0.0))
        {
            return Err(self.err(format!(
                "{}: {cap}: a cap bounds a cost term (ctrl_cost, square, norm) and must be ≥ 0",
                field("cap")
            )));
        }
        let clip = match r.clip.map(crate::spec::Clip::bounds).transpose() {
            _ if r.clip.is_some() && r.square.is_none() => {
                return Err(self.err(format!("{}: clips a square term's entries", field("clip"))));
            }
            Ok(c) => c,
            Err(e) => return Err(self.err(format!("{}: {e}", field("clip")))),
        };
        if r.per.is_some() && r.linear.is_none() {
            return Err(self.err(format!("{}: belongs to a linear term", field("per"))));
        }
        let scalar = |me: &Self, q: &Quantity, k: &str| -> Result<(), PlantError> {
            if q.len() != 1 {
                return Err(me.err(format!("{}: needs one entry, `{}` has {}", field(k), k, q.len())));
            }
            Ok(())
        };
        let term = if let Some(text) = &r.forward_velocity {
            let q = self.resolve(field("forward_velocity"), text)?;
            scalar(self, &q, "forward_velocity")?;
            Term::Forward { slot: self.slot(q), weight }
        } else if let Some(c) = r.constant {
            Term::Constant(c)
        } else if let Some(w) = r.ctrl_cost {
            Term::CtrlCost { weight: w, cap: r.cap }
        } else if let Some(text) = &r.square {
            let q = self.resolve(field("square"), text)?;
            let len = q.len();
            let offset = r.offset.unwrap_or(0.0);
            Term::Square { slot: self.slot(q), len, weight, offset, clip, cap: r.cap }
        } else if let Some(text) = &r.linear {
            let q = self.resolve(field("linear"), text)?;
            scalar(self, &q, "linear")?;
            Term::Linear { slot: self.slot(q), weight, per_timestep: r.per == Some(crate::spec::Per::Timestep) }
        } else {
            let q = self.resolve(field("norm"), r.norm.as_deref().unwrap_or_default())?;
            let len = q.len();
            Term::Norm { slot: self.slot(q), len, weight, at: r.at.unwrap_or(When::After), cap: r.cap }
        };
        Ok(PaidTerm { term, healthy_only: r.when == Some(crate::spec::Paid::Healthy) })
    }

    fn conditions(&mut self, items: &[crate::spec::HealthyItem]) -> Result<Vec<Condition>, PlantError> {
        let mut conditions = vec![];
        for (i, h) in items.iter().enumerate() {
            let q = self.resolve(format!("healthy[{i}].of"), &h.of)?;
            if h.above.is_none() && h.below.is_none() && h.within.is_none() && !h.finite {
                return Err(self.err(format!("healthy[{i}]: give above, below, within or finite = true")));
            }
            // ±inf is a bound gymnasium's own ranges use (Hopper's `below = inf`); NaN is none.
            for (k, v) in [("above", h.above), ("below", h.below), ("within", h.within)] {
                if let Some(v) = v
                    && v.is_nan()
                {
                    return Err(self.err(format!("healthy[{i}].{k}: NaN is not a bound")));
                }
            }
            if let Some(w) = h.within
                && !(w > 0.0)
            {
                return Err(self.err(format!("healthy[{i}].within: {w} must be > 0 (no value is within it)")));
            }
            if let (Some(a), Some(b)) = (h.above, h.below)
                && !(a < b)
            {
                return Err(self.err(format!(
                    "healthy[{i}]: above {a} and below {b} leave no healthy value (every episode would end at step 1)"
                )));
            }
            conditions.push(Condition {
                q,
                above: h.above,
                below: h.below,
                within: h.within,
                finite: h.finite,
                inclusive: h.inclusive,
            });
        }
        Ok(conditions)
    }

    /// A goal drawn at reset (Reacher's target): two qpos entries and a radius.
    fn goal(&mut self, goal: Option<&crate::spec::GoalSpec>) -> Result<Option<(usize, usize, f64)>, PlantError> {
        let Some(g) = goal else { return Ok(None) };
        let q = self.resolve("reset.goal.of".into(), &g.of)?;
        if q.len() != 2 || q.minus.is_some() || q.a.source != Source::Array(Array::Qpos) {
            return Err(self.err("reset.goal.of: must name two qpos entries, e.g. `qpos[-2:]`".into()));
        }
        if self.sim.nq() != self.sim.nv() {
            return Err(self.err("reset.goal: needs nq = nv, to zero the goal's velocities".into()));
        }
        if !(g.radius > 0.0) {
            return Err(self.err(format!("reset.goal.radius: {} must be > 0", g.radius)));
        }
        Ok(Some((q.a.start, q.a.end, g.radius)))
    }

    /// The reset's box draws: qpos slices, their boxes and rejection distances.
    fn draws(&mut self, draws: &[crate::spec::DrawSpec]) -> Result<Vec<Draw>, PlantError> {
        let mut out = vec![];
        for (i, d) in draws.iter().enumerate() {
            let field = |k: &str| format!("reset.draw[{i}].{k}");
            let q = self.resolve(field("of"), &d.of)?;
            if q.minus.is_some() || q.a.source != Source::Array(Array::Qpos) {
                return Err(self.err(format!("{}: must name qpos entries, e.g. `qpos[-4:-2]`", field("of"))));
            }
            let n = q.len();
            for (k, v) in [("low", &d.low), ("high", &d.high)] {
                if v.len() != n {
                    return Err(self.err(format!("{}: {} entries, `{}` has {n}", field(k), v.len(), d.of)));
                }
            }
            if let Some(j) = (0..n).find(|&j| !(d.low[j].is_finite() && d.high[j].is_finite() && d.low[j] <= d.high[j]))
            {
                return Err(self.err(format!(
                    "{}: entry {j}: [{}, {}] is not a finite box",
                    field("low"),
                    d.low[j],
                    d.high[j]
                )));
            }
            let away = match (&d.away_from, d.min_distance) {
                (None, None) => None,
                (Some(_), Some(r)) if !(r.is_finite() && r >= 0.0) => {
                    return Err(self.err(format!("{}: {r} must be a finite number ≥ 0", field("min_distance"))));
                }
                (Some(p), Some(_)) if p.len() != n => {
                    return Err(self.err(format!("{}: {} entries, `{}` has {n}", field("away_from"), p.len(), d.of)));
                }
                (Some(p), Some(_)) if p.iter().any(|v| !v.is_finite()) => {
                    return Err(self.err(format!("{}: {p:?} is not a finite point", field("away_from"))));
                }
                (Some(p), Some(r)) => Some((p.clone(), r)),
                _ => return Err(self.err(format!("{}: give away_from and min_distance together", field("away_from")))),
            };
            // A box that lies wholly within the rejection distance would never finish drawing.
            if let Some((p, r)) = &away {
                let farthest = (0..n)
                    .map(|j| {
                        let e = (d.low[j] - p[j]).abs().max((d.high[j] - p[j]).abs());
                        e * e
                    })
                    .sum::<f64>()
                    .sqrt();
                if farthest <= *r {
                    return Err(self.err(format!(
                        "{}: no point of the box is farther than {r} from away_from",
                        field("min_distance")
                    )));
                }
            }
            // A sliver of acceptance (min_distance just below the farthest corner) would make
            // every reset redraw for ever: refuse a region that a fixed probe never hits.
            if let Some((p, r)) = &away {
                let mut rng = Rng::new(0, Stream::ResetNoise);
                let hits = (0..RESET_PROBE)
                    .filter(|_| {
                        let dist2: f64 = (0..n)
                            .map(|j| {
                                let x = rng.uniform_in(d.low[j], d.high[j]) - p[j];
                                x * x
                            })
                            .sum();
                        dist2.sqrt() > *r
                    })
                    .count();
                if hits == 0 {
                    return Err(self.err(format!(
                        "{}: {r}: the part of the box farther than it from away_from is too small to draw from \
                         (0 of {RESET_PROBE} uniform draws landed there)",
                        field("min_distance")
                    )));
                }
            }
            out.push(Draw { start: q.a.start, low: d.low.clone(), high: d.high.clone(), away });
        }
        Ok(out)
    }

    /// The reset's zeroed slices of qpos or qvel.
    fn zeros(&mut self, zero: &[String]) -> Result<Vec<(bool, usize, usize)>, PlantError> {
        let mut out = vec![];
        for (i, text) in zero.iter().enumerate() {
            let q = self.resolve(format!("reset.zero[{i}]"), text)?;
            let qpos = match q.a.source {
                Source::Array(Array::Qpos) if q.minus.is_none() => true,
                Source::Array(Array::Qvel) if q.minus.is_none() => false,
                _ => return Err(self.err(format!("reset.zero[{i}]: `{text}` must be a qpos or qvel slice"))),
            };
            out.push((qpos, q.a.start, q.a.end));
        }
        Ok(out)
    }
}

impl SpecPlant {
    /// Compiles the spec's model and resolves every quantity it names.
    pub fn new(spec: Arc<LoadedSpec>) -> Result<SpecPlant, PlantError> {
        // The plant trait names plants with a `&'static str`: a user's spec gets one leaked
        // copy of its name per plant built.
        let name: &'static str = Box::leak(spec.file.name.clone().into_boxed_str());
        SpecPlant::named(spec, name)
    }

    fn named(spec: Arc<LoadedSpec>, name: &'static str) -> Result<SpecPlant, PlantError> {
        let path = spec.path.clone();
        let err = |msg: String| PlantError::Spec { path: path.clone(), msg };
        let file = &spec.file;
        let sim = Sim::load(&spec.mjcf_path)
            .map_err(|msg| err(format!("mjcf: MuJoCo could not compile {}: {msg}", spec.mjcf_path.display())))?;
        if file.frame_skip == 0 {
            return Err(err("frame_skip: must be at least 1".into()));
        }
        let period =
            ControlPeriod::new(sim.timestep(), file.frame_skip).map_err(|e| err(format!("frame_skip: {e}")))?;
        if sim.nu() == 0 {
            return Err(err("mjcf: the model has no actuators to control".into()));
        }
        let range = sim.ctrlrange();
        let (low, high): (Vec<f64>, Vec<f64>) = range.chunks(2).map(|r| (r[0], r[1])).unzip();
        if let Some(i) = (0..low.len()).find(|&i| !(low[i] < high[i])) {
            return Err(err(format!(
                "mjcf: actuator {i} has no control range (set ctrllimited and ctrlrange): the attack needs bounds"
            )));
        }
        let mut r = Resolver { sim: &sim, path: &spec.path, needs_rne: false, value_quantities: vec![], slots: 0 };
        let obs = r.observation(&file.observation)?;
        let obs_dim: usize = obs.iter().map(|o| o.q.len()).sum();
        if obs_dim > MAX_OBS_WIDTH {
            return Err(err(format!(
                "observation: {obs_dim} entries; the real-time messages carry at most {MAX_OBS_WIDTH}"
            )));
        }
        if sim.nu() > MAX_ACT_WIDTH {
            return Err(err(format!(
                "mjcf: {} actuators; the real-time messages carry at most {MAX_ACT_WIDTH} actions",
                sim.nu()
            )));
        }
        let terms = file.reward.iter().enumerate().map(|(i, term)| r.reward_term(i, term)).collect::<Result<_, _>>()?;
        let conditions = r.conditions(&file.healthy)?;
        let terminates = file.terminate_when_unhealthy;
        if !file.terminate_when_unhealthy && conditions.is_empty() {
            return Err(err(
                "terminate_when_unhealthy = false: no healthy list, so no step is unhealthy (remove the line)".into(),
            ));
        }
        let goal = r.goal(file.reset.goal.as_ref())?;
        let draws = r.draws(&file.reset.draw)?;
        let zeros = r.zeros(&file.reset.zero)?;
        if file.time_limit == Some(0) {
            return Err(err("time_limit: an episode needs at least one step".into()));
        }
        let position_noise =
            file.reset.position_noise.per_entry(sim.nq()).map_err(|m| err(format!("reset.position_noise: {m}")))?;
        let velocity_noise =
            file.reset.velocity_noise.per_entry(sim.nv()).map_err(|m| err(format!("reset.velocity_noise: {m}")))?;
        let Resolver { needs_rne, value_quantities, slots, .. } = r;
        let readings = Readings { obs: vec![0.0; obs_dim], values: vec![0.0; slots], healthy: true };
        let mut plant = SpecPlant {
            spec,
            name,
            sim,
            period,
            low,
            high,
            obs,
            obs_dim,
            value_quantities,
            terms,
            conditions,
            terminates,
            goal,
            draws,
            zeros,
            position_noise,
            velocity_noise,
            needs_rne,
            readings,
            builtin: None,
        };
        plant.reset_from_seed(0);
        Ok(plant)
    }

    /// The built-in MuJoCo plant `env`: its pinned model (checked against its hash) run by
    /// its shipped spec.
    pub fn builtin(env: EnvId) -> Result<SpecPlant, PlantError> {
        let model = env.model().ok_or(PlantError::NotMujoco { env: env.name() })?;
        let mjcf_path = crate::assets::model_path(model)?;
        let spec = Arc::new(LoadedSpec::builtin(model, mjcf_path.clone())?);
        // The model passed its hash and the spec is ours: a failure here is the set-up's.
        let mut plant = SpecPlant::named(spec, env.name()).map_err(|e| match e {
            PlantError::Spec { msg, .. } => PlantError::ModelCompile { path: mjcf_path, msg },
            other => other,
        })?;
        plant.builtin = Some(env);
        Ok(plant)
    }

    /// The episode length the spec asks for (gymnasium's `max_episode_steps`), if any.
    pub fn time_limit(&self) -> Option<usize> {
        self.spec.file.time_limit
    }

    /// The built-in plant this is (`None`: a user's spec).
    pub fn builtin_env(&self) -> Option<EnvId> {
        self.builtin
    }

    pub fn spec(&self) -> &Arc<LoadedSpec> {
        &self.spec
    }

    pub fn body_poses(&self) -> (&[f64], &[f64]) {
        (self.sim.xpos(), self.sim.xquat())
    }

    pub fn visuals(&self) -> Vec<crate::scene::Visual> {
        self.sim.visuals()
    }

    pub fn body_names(&self) -> Vec<String> {
        self.sim.body_names()
    }

    /// The simulator itself, for benchmarks that compare against bare `mj_step`.
    pub(crate) fn sim_mut(&mut self) -> &mut Sim {
        &mut self.sim
    }

    fn read(&self) -> Readings {
        let mut obs = Vec::with_capacity(self.obs_dim);
        for term in &self.obs {
            let start = obs.len();
            term.q.read(&self.sim, &mut obs);
            for v in &mut obs[start..] {
                match term.map {
                    Some(Map::Sin) => *v = v.sin(),
                    Some(Map::Cos) => *v = v.cos(),
                    None => {}
                }
                if let Some((low, high)) = term.clip {
                    *v = v.clamp(low, high);
                }
            }
        }
        let mut values = Vec::with_capacity(self.readings.values.len());
        for (_, q) in &self.value_quantities {
            q.read(&self.sim, &mut values);
        }
        let mut buf = vec![];
        let healthy = self.conditions.iter().all(|c| {
            buf.clear();
            c.q.read(&self.sim, &mut buf);
            c.holds(&buf)
        });
        Readings { obs, values, healthy }
    }

    fn after_reset(&mut self) {
        self.sim.forward();
        self.sim.clear_warnings();
        self.readings = self.read();
    }
}

impl Plant for SpecPlant {
    fn env_name(&self) -> &'static str {
        self.name
    }
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn act_dim(&self) -> usize {
        self.sim.nu()
    }
    fn action_low(&self) -> &[f64] {
        &self.low
    }
    fn action_high(&self) -> &[f64] {
        &self.high
    }
    fn actuator_name(&self, index: usize) -> String {
        self.sim.actuator_label(index)
    }
    fn period(&self) -> ControlPeriod {
        self.period
    }
    fn set_timestep(&mut self, timestep: f64) -> Result<(), PlantError> {
        self.period = ControlPeriod::new(timestep, self.spec.file.frame_skip)?;
        self.sim.set_timestep(timestep);
        Ok(())
    }
    fn time(&self) -> f64 {
        self.sim.time()
    }

    fn reset_from_seed(&mut self, seed: u64) {
        let mut rng = Rng::new(seed, Stream::ResetNoise);
        let reset = &self.spec.file.reset;
        let kind = reset.velocity;
        self.sim.reset_data();
        let qpos0 = self.sim.qpos0().to_vec();
        for ((q, q0), sp) in self.sim.qpos_mut().iter_mut().zip(qpos0).zip(&self.position_noise) {
            *q = q0 + rng.uniform_in(-sp, *sp);
        }
        if let Some((start, end, radius)) = self.goal {
            let goal = loop {
                let g = [rng.uniform_in(-radius, radius), rng.uniform_in(-radius, radius)];
                if g[0].hypot(g[1]) < radius {
                    break g;
                }
            };
            self.sim.qpos_mut()[start..end].copy_from_slice(&goal);
        }
        for d in &self.draws {
            let point = loop {
                let p: Vec<f64> = d.low.iter().zip(&d.high).map(|(l, h)| rng.uniform_in(*l, *h)).collect();
                let far = d
                    .away
                    .as_ref()
                    .is_none_or(|(a, r)| p.iter().zip(a).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt() > *r);
                if far {
                    break p;
                }
            };
            self.sim.qpos_mut()[d.start..d.start + point.len()].copy_from_slice(&point);
        }
        for (v, sv) in self.sim.qvel_mut().iter_mut().zip(&self.velocity_noise) {
            *v = match kind {
                NoiseKind::Uniform => rng.uniform_in(-sv, *sv),
                NoiseKind::Normal => sv * rng.standard_normal(),
            };
        }
        if let Some((start, end, _)) = self.goal {
            self.sim.qvel_mut()[start..end].fill(0.0);
        }
        for &(qpos, start, end) in &self.zeros {
            let values = if qpos { self.sim.qpos_mut() } else { self.sim.qvel_mut() };
            values[start..end].fill(0.0);
        }
        self.after_reset();
    }

    fn reset_to(&mut self, init: &InitialState) -> Result<(), PlantError> {
        init.check(self.name, self.sim.nq(), self.sim.nv())?;
        self.sim.reset_data();
        self.sim.qpos_mut().copy_from_slice(&init.qpos);
        self.sim.qvel_mut().copy_from_slice(&init.qvel);
        self.after_reset();
        Ok(())
    }

    fn joint_state(&self) -> InitialState {
        InitialState { qpos: self.sim.qpos().to_vec(), qvel: self.sim.qvel().to_vec() }
    }

    fn observe(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.readings.obs);
    }

    fn step(&mut self, action: &[f64], held: f64, mode: Integration) -> StepOutcome {
        debug_assert_eq!(action.len(), self.act_dim());
        self.sim.ctrl_mut().copy_from_slice(action);
        let plan = plan_substeps(&self.period, held, mode);
        let own = self.period.timestep();
        self.sim.integrate(own, plan.steps, plan.step);
        if plan.remainder > 0.0 {
            self.sim.integrate(own, 1, plan.remainder);
        }
        // A zero-length hold moves nothing: what was read stays (derived data may be stale
        // after a restore, so it is not read again).
        let moved = plan.steps > 0 || plan.remainder > 0.0;
        let before = if moved {
            if self.needs_rne {
                self.sim.rne_post_constraint();
            }
            let now = self.read();
            std::mem::replace(&mut self.readings, now)
        } else {
            self.readings.clone()
        };
        let after = &self.readings;
        let timestep = self.sim.timestep();
        let capped = |cost: f64, cap: Option<f64>| cap.map_or(cost, |c| cost.min(c));
        let value = |paid: &PaidTerm| -> f64 {
            if paid.healthy_only && !after.healthy {
                return 0.0;
            }
            match paid.term {
                Term::Forward { slot, weight } => {
                    let v = if held > 0.0 { (after.values[slot] - before.values[slot]) / held } else { 0.0 };
                    weight * v
                }
                Term::Constant(c) => c,
                Term::CtrlCost { weight, cap } => -capped(weight * action.iter().map(|a| a * a).sum::<f64>(), cap),
                Term::Square { slot, len, weight, offset, clip, cap } => {
                    let square = |v: &f64| {
                        let d = clip.map_or(*v, |(low, high)| v.clamp(low, high)) - offset;
                        d * d
                    };
                    let sum = after.values[slot..slot + len].iter().map(square).reduce(|a, b| a + b).unwrap_or(0.0);
                    -capped(weight * sum, cap)
                }
                Term::Linear { slot, weight, per_timestep } => {
                    let v = after.values[slot];
                    weight * if per_timestep { v / timestep } else { v }
                }
                Term::Norm { slot, len, weight, at, cap } => {
                    let from = if at == When::Before { &before.values } else { &after.values };
                    let norm = from[slot..slot + len].iter().map(|v| v * v).sum::<f64>().sqrt();
                    -capped(weight * norm, cap)
                }
            }
        };
        // Summed from the first term (not from 0.0, which would turn a −0.0 reward into 0.0).
        let reward = self.terms.iter().map(value).reduce(|a, b| a + b).unwrap_or(0.0);
        let terminated = self.terminates && !self.conditions.is_empty() && !after.healthy;
        StepOutcome { reward, terminated }
    }

    fn new_snapshot(&self) -> Snapshot {
        let r = &self.readings;
        Snapshot { values: vec![0.0; self.sim.state_size() + r.obs.len() + r.values.len() + 1] }
    }

    fn save(&self, into: &mut Snapshot) {
        let r = &self.readings;
        let (state, rest) = into.values.split_at_mut(self.sim.state_size());
        self.sim.get_state(state);
        let (obs, rest) = rest.split_at_mut(r.obs.len());
        obs.copy_from_slice(&r.obs);
        let (values, healthy) = rest.split_at_mut(r.values.len());
        values.copy_from_slice(&r.values);
        healthy[0] = if r.healthy { 1.0 } else { 0.0 };
    }

    fn restore(&mut self, from: &Snapshot) {
        let (state, rest) = from.values.split_at(self.sim.state_size());
        self.sim.set_state(state);
        let n = self.readings.obs.len();
        let m = self.readings.values.len();
        self.readings.obs.copy_from_slice(&rest[..n]);
        self.readings.values.copy_from_slice(&rest[n..n + m]);
        self.readings.healthy = rest[n + m] != 0.0;
    }

    fn divergences(&self) -> u64 {
        self.sim.divergences()
    }
}
