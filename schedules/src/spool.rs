//! A run's per-step record kept on disk while the run lasts, so a real-time process's
//! memory stays flat however long it runs (an hour at 1 kHz is 3.6 million rows).
//!
//! Each column of [`Steps`] goes to its own file of little-endian f64s (bit-exact, no text
//! formatting on the loop's thread), made in a hidden folder beside the schedule it will
//! become and unlinked at once: only the open handles keep them, so a process that is
//! killed (zo SIGKILLs its children when the run fails) leaves nothing behind.
//! [`StepSpool::into_steps`] reads them back for the one write at the end.

use std::fs::File;
use std::io::{BufWriter, Read, Seek, Write};
use std::path::Path;

use crate::schedule::Steps;

/// The columns, in the order of [`Steps`]'s fields.
const COLUMNS: [&str; 5] = ["gamma", "delta", "target", "predicted_reward", "predicted_observation"];

#[derive(Debug)]
pub struct StepSpool {
    files: Vec<BufWriter<File>>,
    /// Rows pushed per column (a scalar column's rows are its values).
    rows: [usize; 5],
    widths: [usize; 5],
}

impl StepSpool {
    /// A spool beside `schedule` (the file it will be written to), its rows `obs_dim` wide for
    /// δ and observations and `act_dim` for targets.
    pub fn beside(schedule: &Path, obs_dim: usize, act_dim: usize) -> std::io::Result<StepSpool> {
        let name = schedule.file_name().ok_or_else(|| std::io::Error::other("the path names no file"))?;
        // Beside the output, so it is on the disk the schedule goes to (not a small tmpfs).
        let dir = schedule.with_file_name(format!(".{}.steps{}", name.to_string_lossy(), std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let open = |c: &str| -> std::io::Result<BufWriter<File>> {
            let path = dir.join(c);
            let file = std::fs::OpenOptions::new().read(true).write(true).create_new(true).open(&path)?;
            std::fs::remove_file(&path)?;
            Ok(BufWriter::with_capacity(1 << 16, file))
        };
        let files = COLUMNS.iter().map(|c| open(c)).collect::<std::io::Result<Vec<_>>>();
        let _ = std::fs::remove_dir_all(&dir);
        Ok(StepSpool { files: files?, rows: [0; 5], widths: [1, obs_dim, act_dim, 1, obs_dim] })
    }

    fn push(&mut self, column: usize, row: &[f64]) -> std::io::Result<()> {
        if row.len() != self.widths[column] {
            let (c, w) = (COLUMNS[column], self.widths[column]);
            return Err(std::io::Error::other(format!("a {c} row of {} values, expected {w}", row.len())));
        }
        let file = &mut self.files[column];
        for v in row {
            file.write_all(&v.to_le_bytes())?;
        }
        self.rows[column] += 1;
        Ok(())
    }

    pub fn push_gamma(&mut self, gamma: f64) -> std::io::Result<()> {
        self.push(0, &[gamma])
    }
    pub fn push_delta(&mut self, delta: &[f64]) -> std::io::Result<()> {
        self.push(1, delta)
    }
    pub fn push_target(&mut self, target: &[f64]) -> std::io::Result<()> {
        self.push(2, target)
    }
    pub fn push_reward(&mut self, reward: f64) -> std::io::Result<()> {
        self.push(3, &[reward])
    }
    pub fn push_observation(&mut self, observation: &[f64]) -> std::io::Result<()> {
        self.push(4, observation)
    }

    /// Rows pushed to the reward column: the steps recorded so far.
    pub fn steps(&self) -> usize {
        self.rows[3]
    }

    /// Everything pushed, as [`Steps`]; the spool's folder is gone afterwards.
    pub fn into_steps(mut self) -> std::io::Result<Steps> {
        let mut columns = Vec::with_capacity(COLUMNS.len());
        for (c, f) in self.files.iter_mut().enumerate() {
            f.flush()?;
            let file = f.get_mut();
            file.rewind()?;
            let mut bytes = Vec::with_capacity(self.rows[c] * self.widths[c] * 8);
            file.read_to_end(&mut bytes)?;
            columns.push(bytes);
        }
        let column = |c: usize| -> std::io::Result<Vec<f64>> {
            Ok(columns[c].chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))).collect())
        };
        let rows = |c: usize| -> std::io::Result<Vec<Vec<f64>>> {
            Ok(column(c)?.chunks(self.widths[c].max(1)).map(<[f64]>::to_vec).take(self.rows[c]).collect())
        };
        Ok(Steps {
            gamma: column(0)?,
            delta: rows(1)?,
            target: rows(2)?,
            predicted_reward: column(3)?,
            predicted_observation: rows(4)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_goes_in_comes_out_bit_for_bit_and_the_folder_goes() {
        let dir = std::env::temp_dir().join(format!("spool-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("out.json");
        let mut spool = StepSpool::beside(&path, 3, 2).unwrap();
        let odd = [5e-324, -0.0, f64::MAX];
        spool.push_gamma(0.0).unwrap();
        for i in 0..1000 {
            spool.push_gamma(i as f64 * 1e-3).unwrap();
            spool.push_delta(&odd).unwrap();
            spool.push_target(&[0.5, -1.0]).unwrap();
            spool.push_reward(1.0 / (i + 1) as f64).unwrap();
            spool.push_observation(&[i as f64, 1e300, -1e-300]).unwrap();
        }
        assert!(spool.push_delta(&[1.0]).is_err());
        assert_eq!(spool.steps(), 1000);
        // Nothing of the spool is on disk under any name, even while it is open.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        let steps = spool.into_steps().unwrap();
        assert_eq!(steps.gamma.len(), 1001);
        assert_eq!(steps.delta.len(), 1000);
        assert!(steps.delta.iter().all(|r| r.iter().zip(&odd).all(|(a, b)| a.to_bits() == b.to_bits())));
        assert_eq!(steps.target[999], vec![0.5, -1.0]);
        assert_eq!(steps.predicted_reward[9].to_bits(), (1.0f64 / 10.0).to_bits());
        assert_eq!(steps.predicted_observation[7], vec![7.0, 1e300, -1e-300]);
        // An empty column reads back empty.
        let spool = StepSpool::beside(&path, 3, 2).unwrap();
        assert_eq!(spool.into_steps().unwrap().target.len(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
