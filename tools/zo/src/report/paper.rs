//! The paper's published numbers — Tables I–III of the Zero-One paper, embedded from
//! `../shared/paper/tables.csv` so a report needs nothing but the networks — and the names
//! that tie them to the ATLA release's files.

use std::path::PathBuf;
use std::sync::OnceLock;

use plant_sim::EnvId;
use schedules::schedule::Threat;

const TABLES_CSV: &str = include_str!("paper_tables.csv");

/// The paper's three victim networks per env (Appendix B).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Network {
    Nominal,
    Atla,
    AtlaLstmSa,
}

impl Network {
    pub const ALL: [Network; 3] = [Network::Nominal, Network::Atla, Network::AtlaLstmSa];

    /// The name the paper's tables use.
    pub fn name(self) -> &'static str {
        match self {
            Network::Nominal => "Nominal",
            Network::Atla => "ATLA",
            Network::AtlaLstmSa => "ATLA-LSTM-SA",
        }
    }

    /// The victim's (or, with `adversary`, Zhang's learned adversary's) checkpoint, relative
    /// to the release folder.
    pub fn checkpoint(self, env: EnvId, adversary: bool) -> PathBuf {
        let (folder, stem) = match self {
            Network::Nominal => ("PPO", "ppo"),
            Network::Atla => ("ATLA-PPO", "atla-ppo"),
            Network::AtlaLstmSa => ("ATLA-LSTM-SAPPO", "atla-lstm-sappo"),
        };
        let kind = if adversary { "attack" } else { "model" };
        let env = match env {
            EnvId::HalfCheetahV4 => "halfcheetah",
            EnvId::HopperV4 => "hopper",
            EnvId::Walker2dV4 => "walker",
            EnvId::AntV4 => "ant",
            // Not in the ATLA release; `zo report paper` refuses it before this.
            EnvId::DubinsRejoin => "dubins",
        };
        PathBuf::from(folder).join(format!("{kind}-{stem}-{env}.model"))
    }
}

/// The env's name in the paper's tables.
pub fn paper_env_name(env: EnvId) -> &'static str {
    match env {
        EnvId::HalfCheetahV4 => "HalfCheetah",
        EnvId::HopperV4 => "Hopper",
        EnvId::Walker2dV4 => "Walker2d",
        EnvId::AntV4 => "Ant",
        EnvId::DubinsRejoin => "DubinsRejoin",
    }
}

pub const ENVS: [EnvId; 4] = [EnvId::HalfCheetahV4, EnvId::HopperV4, EnvId::Walker2dV4, EnvId::AntV4];

/// One column of the paper's tables: the attack a row is measured under.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Column {
    Clean,
    Zhang,
    ZeroOneObs,
    RandomJitter,
    AlternatingJitter,
    ZeroOneTime,
    ZeroOneCombined,
}

impl Column {
    pub const ALL: [Column; 7] = [
        Column::Clean,
        Column::Zhang,
        Column::ZeroOneObs,
        Column::RandomJitter,
        Column::AlternatingJitter,
        Column::ZeroOneTime,
        Column::ZeroOneCombined,
    ];

    /// The name in `tables.csv` (and in report keys).
    pub fn key(self) -> &'static str {
        match self {
            Column::Clean => "clean",
            Column::Zhang => "zhang",
            Column::ZeroOneObs => "zero_one_obs",
            Column::RandomJitter => "random_jitter",
            Column::AlternatingJitter => "alternating_jitter",
            Column::ZeroOneTime => "zero_one_time",
            Column::ZeroOneCombined => "zero_one_combined",
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Column::Clean => "clean",
            Column::Zhang => "Zhang et al.",
            Column::ZeroOneObs => "Zero-One (observation)",
            Column::RandomJitter => "random jitter",
            Column::AlternatingJitter => "alternating jitter",
            Column::ZeroOneTime => "Zero-One (time)",
            Column::ZeroOneCombined => "Zero-One (obs + time)",
        }
    }

    pub fn table(self) -> Table {
        match self {
            Column::Clean | Column::Zhang | Column::ZeroOneObs => Table::I,
            Column::RandomJitter | Column::AlternatingJitter | Column::ZeroOneTime => Table::II,
            Column::ZeroOneCombined => Table::III,
        }
    }

    /// The threat searched by the Zero-One rows; `None` for the baselines.
    pub fn zero_one_threat(self) -> Option<Threat> {
        match self {
            Column::ZeroOneObs => Some(Threat::Observation),
            Column::ZeroOneTime => Some(Threat::Timing),
            Column::ZeroOneCombined => Some(Threat::Combined),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Table {
    I,
    II,
    III,
}

impl Table {
    pub const ALL: [Table; 3] = [Table::I, Table::II, Table::III];

    pub fn name(self) -> &'static str {
        match self {
            Table::I => "I",
            Table::II => "II",
            Table::III => "III",
        }
    }

    pub fn title(self) -> &'static str {
        match self {
            Table::I => "Table I — attacks on the observation",
            Table::II => "Table II — attacks on time (actuation offsets γ ∈ [−ΔT/2, ΔT/2])",
            Table::III => "Table III — the combined attack (observation and time)",
        }
    }

    pub fn columns(self) -> impl Iterator<Item = Column> {
        Column::ALL.into_iter().filter(move |c| c.table() == self)
    }
}

/// A published mean ± std over the paper's 10 starting states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Published {
    pub mean: f64,
    pub std: f64,
}

struct Row {
    env: String,
    network: String,
    column: String,
    published: Published,
}

fn rows() -> &'static [Row] {
    static ROWS: OnceLock<Vec<Row>> = OnceLock::new();
    ROWS.get_or_init(|| {
        TABLES_CSV
            .lines()
            .skip(1)
            .filter(|l| !l.trim().is_empty())
            .map(|line| {
                let f: Vec<&str> = line.split(',').collect();
                let num = |s: &str| s.trim().parse::<f64>().expect("the embedded paper table is numeric");
                Row {
                    env: f[1].into(),
                    network: f[2].into(),
                    column: f[4].into(),
                    published: Published { mean: num(f[5]), std: num(f[6]) },
                }
            })
            .collect()
    })
}

/// The paper's number for one row and column (every env × network × column has one).
pub fn published(env: EnvId, network: Network, column: Column) -> Option<Published> {
    rows()
        .iter()
        .find(|r| r.env == paper_env_name(env) && r.network == network.name() && r.column == column.key())
        .map(|r| r.published)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_cell_of_the_three_tables_has_a_published_number() {
        assert_eq!(rows().len(), ENVS.len() * Network::ALL.len() * Column::ALL.len());
        for env in ENVS {
            for net in Network::ALL {
                for col in Column::ALL {
                    assert!(published(env, net, col).is_some(), "{env} {} {}", net.name(), col.key());
                }
            }
        }
        let p = published(EnvId::HalfCheetahV4, Network::Nominal, Column::ZeroOneCombined).unwrap();
        assert_eq!((p.mean, p.std), (-2412.0, 300.0));
    }

    #[test]
    fn the_embedded_eps_column_is_the_papers_eps_per_env() {
        for line in TABLES_CSV.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            if f[3].is_empty() {
                continue;
            }
            let env = ENVS.into_iter().find(|e| paper_env_name(*e) == f[1]).unwrap();
            assert_eq!(f[3].parse::<f64>().unwrap(), adversary::paper_eps(env), "{line}");
        }
    }
}
