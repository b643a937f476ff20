//! The report's memory: `settings.json` (what every episode depends on) and `runs.jsonl`
//! (one line per finished episode). Both are rewritten whole through a temporary file
//! and a rename after every episode, so an interrupted report loses at most the episode in
//! flight and never leaves a half-written line.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};

use crate::strongest::SearchRecord;

pub const SETTINGS_FORMAT: &str = "zo-report-paper/1";

/// Everything a report's episodes depend on besides the networks themselves (those are
/// pinned per run by sha256). Seeds, envs and τ sweep values may grow on `--resume`;
/// these may not change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    pub format: String,
    /// Which attack the Zero-One rows run: "strongest" (`zo optimize`'s defaults for each
    /// env and threat, spelled out per row in `attacks`) or "legacy" (one configuration for
    /// every row, the fields below; the records made before the strongest existed).
    #[serde(default = "legacy")]
    pub attack: String,
    pub budget: usize,
    pub tau: usize,
    // The legacy attack's one configuration (absent from a strongest record).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimizer: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub batch: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pgd: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pgd_iters: Option<u32>,
    /// PGD step as a multiple of ε.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pgd_step_eps: Option<f64>,
    pub steps: usize,
    /// The search's objective for the envs that can fall (Hopper, Walker2d, Ant): the
    /// reward, minus this bonus on the step where the episode terminates…
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure_bonus: Option<f64>,
    /// …plus this weight × the distance to the termination boundary after each step
    /// (`objective::FailureMargin`). Both 0: the plain reward everywhere. HalfCheetah,
    /// which cannot fall, always uses the plain reward.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub margin_weight: Option<f64>,
    /// Structured timing candidates tried beside the optimizer's (`search::TimePrior`);
    /// legacy records from before the prior existed read as "none".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_prior: Option<String>,
    /// Each Zero-One row's search, typed, by row key; the strongest attack only. Records
    /// written before kept each as the `zo optimize` flags that run it: read either way,
    /// written typed.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty", deserialize_with = "typed_or_flags")]
    pub attacks: BTreeMap<String, SearchRecord>,
    pub tool: String,
}

/// A row's search as written now (an object) or before (its flag text, read for the row
/// key's env).
fn typed_or_flags<'de, D: serde::Deserializer<'de>>(d: D) -> Result<BTreeMap<String, SearchRecord>, D::Error> {
    let stored = BTreeMap::<String, serde_json::Value>::deserialize(d)?;
    let read = |key: &str, value: serde_json::Value| -> Result<SearchRecord, String> {
        match value {
            serde_json::Value::String(flags) => {
                let name = key.trim_start_matches("paper:").split('/').next().unwrap_or_default();
                let env: plant_sim::EnvId = name.parse().map_err(|e| format!("row {key}: {e}"))?;
                SearchRecord::from_flags(&env.into(), &flags).map_err(|e| format!("row {key}: {e}"))
            }
            other => serde_json::from_value(other).map_err(|e| format!("row {key}: {e}")),
        }
    };
    stored.into_iter().map(|(k, v)| read(&k, v).map(|r| (k, r)).map_err(serde::de::Error::custom)).collect()
}

pub const STRONGEST: &str = "strongest";
pub const LEGACY: &str = "legacy";

fn legacy() -> String {
    LEGACY.into()
}

impl Settings {
    /// A settings file as read: a legacy record without a time prior ran none.
    pub fn normalized(mut self) -> Settings {
        if self.attack == LEGACY && self.time_prior.is_none() {
            self.time_prior = Some("none".into());
        }
        self
    }

    /// The first field that differs, for an error message a user can act on. Rows either
    /// side lacks are no difference (a resumed report may cover more or fewer rows).
    pub fn first_difference(&self, other: &Settings) -> Option<String> {
        let a = serde_json::to_value(self).expect("settings serialize");
        let b = serde_json::to_value(other).expect("settings serialize");
        let (a, b) = (a.as_object().expect("an object"), b.as_object().expect("an object"));
        let key_set = a.keys().chain(b.keys()).filter(|k| *k != "attacks");
        let mut keys: Vec<&String> = key_set.collect();
        keys.sort();
        keys.dedup();
        let shown = |v: Option<&serde_json::Value>| v.map_or("absent".to_string(), |v| v.to_string());
        if let Some(k) = keys.into_iter().find(|k| a.get(*k) != b.get(*k)) {
            return Some(format!("{k} was {}, this run asks {}", shown(a.get(k)), shown(b.get(k))));
        }
        self.attacks.iter().find_map(|(row, ours)| match other.attacks.get(row) {
            Some(theirs) if theirs != ours => {
                Some(format!("the attack of {row} was `{}`, this run asks `{}`", ours.flags(), theirs.flags()))
            }
            _ => None,
        })
    }
}

/// Which rows and seeds a report covers (`plan.json`): with `settings.json`, all that
/// `zo report merge` needs to render the report its shards belong to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanRecord {
    pub envs: Vec<String>,
    pub seeds: Vec<u64>,
    pub taus: Vec<usize>,
    pub protocols: Vec<String>,
}

impl PlanRecord {
    pub fn of(plan: &super::Plan) -> PlanRecord {
        PlanRecord {
            envs: plan.envs.iter().map(|e| e.name().to_string()).collect(),
            seeds: plan.seeds.clone(),
            taus: plan.taus.clone(),
            protocols: plan.protocols.iter().map(|p| p.as_str().to_string()).collect(),
        }
    }

    /// The plan back, with `settings` (threads: this machine's, which results do not
    /// depend on).
    pub fn plan(&self, settings: Settings) -> anyhow::Result<super::Plan> {
        let parse = |what: &str, v: &str| anyhow::anyhow!("{what} {v:?} is not known to this zo");
        Ok(super::Plan {
            envs: self.envs.iter().map(|e| e.parse().map_err(|_| parse("env", e))).collect::<Result<_, _>>()?,
            seeds: self.seeds.clone(),
            taus: self.taus.clone(),
            protocols: self
                .protocols
                .iter()
                .map(|p| p.parse().map_err(|_| parse("protocol", p)))
                .collect::<Result<_, _>>()?,
            legacy: match settings.attack.as_str() {
                STRONGEST => None,
                LEGACY => {
                    let field = |name: &str, v: &Option<String>| {
                        v.clone().ok_or_else(|| anyhow::anyhow!("a legacy record without its {name}"))
                    };
                    let (optimizer, pgd) = (field("optimizer", &settings.optimizer)?, field("pgd", &settings.pgd)?);
                    let prior = field("time_prior", &settings.time_prior)?;
                    Some(super::Legacy {
                        optimizer: optimizer.parse().map_err(|_| parse("optimizer", &optimizer))?,
                        pgd: pgd.parse().map_err(|_| parse("pgd", &pgd))?,
                        time_prior: prior.parse().map_err(|_| parse("time_prior", &prior))?,
                    })
                }
                other => anyhow::bail!("attack {other:?} is not known to this zo (strongest or legacy)"),
            },
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            settings,
        })
    }

    /// The first field that differs.
    pub fn first_difference(&self, other: &PlanRecord) -> Option<String> {
        let a = serde_json::to_value(self).expect("a plan serializes");
        let b = serde_json::to_value(other).expect("a plan serializes");
        let (a, b) = (a.as_object().expect("an object"), b.as_object().expect("an object"));
        a.iter().find(|(k, v)| b.get(*k) != Some(v)).map(|(k, v)| format!("{k} is {v} there, {} here", b[k]))
    }
}

/// One finished episode of one report row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Run {
    /// The row: `ENV/NETWORK/COLUMN`, or `…/zero_one_obs/tau=T` and `…/state_search`
    /// for the figures.
    pub key: String,
    pub seed: u64,
    /// The victim bundle the episode ran (imported from the release).
    pub policy_sha256: String,
    pub total_reward: f64,
    pub steps: usize,
    pub wall_s: f64,
    /// The worker threads that wall time was spent on (absent in records before it was kept).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threads: Option<usize>,
    /// Rollouts of the search (Zero-One rows only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rollouts: Option<usize>,
    /// Per-step rewards, kept only for the Fig 6 traces.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rewards: Vec<f64>,
    /// How `--objective auto` chose this episode's objective. A run of an `auto` row without
    /// it predates the screen: it ran the row's first candidate, and a resumed report screens
    /// it (keeping the run where the screen chooses that objective).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub screen: Option<schedules::schedule::ObjectiveScreen>,
}

impl Run {
    /// The same episode result, whatever it cost to compute (the wall time).
    pub fn same_result(&self, other: &Run) -> bool {
        Run { wall_s: 0.0, threads: None, ..self.clone() } == Run { wall_s: 0.0, threads: None, ..other.clone() }
    }
}

pub struct Runs {
    path: PathBuf,
    runs: Vec<Run>,
    index: HashMap<(String, u64), usize>,
}

impl Runs {
    /// Reads `path` (absent: no runs yet).
    pub fn load(path: &Path) -> anyhow::Result<Runs> {
        let mut runs = Runs { path: path.to_path_buf(), runs: vec![], index: HashMap::new() };
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(runs),
            Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
        };
        for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let run: Run = serde_json::from_str(line)
                .with_context(|| format!("{} line {}: not a report run", path.display(), n + 1))?;
            if runs.get(&run.key, run.seed).is_some() {
                bail!("{} line {}: {} seed {} appears twice", path.display(), n + 1, run.key, run.seed);
            }
            runs.insert(run);
        }
        Ok(runs)
    }

    fn insert(&mut self, run: Run) {
        self.index.insert((run.key.clone(), run.seed), self.runs.len());
        self.runs.push(run);
    }

    pub fn get(&self, key: &str, seed: u64) -> Option<&Run> {
        self.index.get(&(key.to_string(), seed)).map(|&i| &self.runs[i])
    }

    pub fn len(&self) -> usize {
        self.runs.len()
    }

    pub fn iter(&self) -> impl Iterator<Item = &Run> {
        self.runs.iter()
    }

    /// A record of `runs` at `path`, written once.
    pub fn create(path: &Path, runs: Vec<Run>) -> anyhow::Result<Runs> {
        let mut record = Runs { path: path.to_path_buf(), runs: vec![], index: HashMap::new() };
        for run in runs {
            record.insert(run);
        }
        record.save()?;
        Ok(record)
    }

    fn save(&self) -> anyhow::Result<()> {
        let mut text = String::new();
        for r in &self.runs {
            text.push_str(&serde_json::to_string(r).expect("a run serializes"));
            text.push('\n');
        }
        schedules::schedule::atomic_write(&self.path, text.as_bytes())
            .with_context(|| format!("cannot write {}", self.path.display()))
    }

    /// Removes every run of row `key` and rewrites the file; how many there were.
    pub fn discard(&mut self, key: &str) -> anyhow::Result<usize> {
        let before = self.runs.len();
        let kept: Vec<Run> = std::mem::take(&mut self.runs).into_iter().filter(|r| r.key != key).collect();
        self.index.clear();
        for run in kept {
            self.insert(run);
        }
        if self.runs.len() < before {
            self.save()?;
        }
        Ok(before - self.runs.len())
    }

    /// Adds a finished episode, or replaces the one of its row and seed, and rewrites the file.
    pub fn push(&mut self, run: Run) -> anyhow::Result<()> {
        match self.index.get(&(run.key.clone(), run.seed)) {
            Some(&i) => self.runs[i] = run,
            None => self.insert(run),
        }
        self.save()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(key: &str, seed: u64) -> Run {
        Run {
            key: key.into(),
            seed,
            policy_sha256: "ab".into(),
            total_reward: -0.1 + seed as f64 / 3.0,
            steps: 7,
            wall_s: 0.5,
            threads: Some(2),
            rollouts: Some(3),
            rewards: vec![1e-300, -0.0, 0.1],
            screen: None,
        }
    }

    #[test]
    fn runs_survive_a_reload_bit_for_bit_and_duplicates_are_refused() {
        let dir = std::env::temp_dir().join(format!("zo-runs-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("runs.jsonl");
        let _ = std::fs::remove_file(&path);
        let mut runs = Runs::load(&path).unwrap();
        runs.push(run("a/b/c", 0)).unwrap();
        runs.push(run("a/b/c", 1)).unwrap();
        let back = Runs::load(&path).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back.get("a/b/c", 1), Some(&run("a/b/c", 1)));
        assert_eq!(back.get("a/b/c", 1).unwrap().rewards[1].to_bits(), (-0.0f64).to_bits());
        let text = std::fs::read_to_string(&path).unwrap();
        let line = text.lines().next().unwrap();
        std::fs::write(&path, format!("{text}{line}\n")).unwrap();
        let err = Runs::load(&path).err().unwrap().to_string();
        assert!(err.contains("line 3") && err.contains("twice"), "{err}");
        std::fs::write(&path, "{\"key\": 3}\n").unwrap();
        assert!(Runs::load(&path).err().unwrap().to_string().contains("line 1"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
