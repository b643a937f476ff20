//! Reading `torch.save` checkpoints without torch: both the legacy stream format and the
//! zip archive format (the ATLA release mixes the two), with tensors as f32 arrays and
//! numpy arrays as f64 arrays.

mod pickle;
mod zip;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub use pickle::{Object, Value};

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot read {}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{0}")]
    Format(String),
    #[error("{}: {msg}", path.display())]
    InFile { path: PathBuf, msg: String },
}

/// A dense tensor, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// A loaded checkpoint: the object graph and the raw storages it refers to.
#[derive(Debug)]
pub struct Checkpoint {
    pub path: PathBuf,
    pub root: Value,
    storages: HashMap<String, Vec<f32>>,
}

impl Checkpoint {
    pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
        let data = std::fs::read(path).map_err(|source| CheckpointError::Io { path: path.to_path_buf(), source })?;
        Checkpoint::from_bytes(&data, path)
    }

    /// A checkpoint from its bytes; `path` only names it in errors.
    pub fn from_bytes(data: &[u8], path: &Path) -> Result<Checkpoint, CheckpointError> {
        let data = data.to_vec();
        let in_file = |e: CheckpointError| CheckpointError::InFile { path: path.to_path_buf(), msg: e.to_string() };
        let (root, storages) =
            if data.starts_with(b"PK\x03\x04") { read_zip(&data) } else { read_legacy(&data) }.map_err(in_file)?;
        Ok(Checkpoint { path: path.to_path_buf(), root, storages })
    }

    /// Resolves a `torch._utils._rebuild_tensor_v2` object to its data.
    pub fn tensor(&self, value: &Value) -> Result<Tensor, CheckpointError> {
        let bad = |m: &str| CheckpointError::InFile { path: self.path.clone(), msg: m.to_string() };
        let Value::Object(o) = value else {
            return Err(bad("expected a tensor"));
        };
        let o = o.borrow();
        if o.class.1 != "_rebuild_tensor_v2" {
            return Err(bad(&format!("expected a tensor, found {}.{}", o.class.0, o.class.1)));
        }
        let Some(Value::PersistentId(pid)) = o.args.first() else {
            return Err(bad("tensor without storage"));
        };
        match pid.index(1) {
            Some(Value::Global(_, t)) if t == "FloatStorage" => {}
            other => {
                let found = other.map_or("nothing".to_string(), |v| v.kind());
                return Err(bad(&format!("only float32 tensors are supported, found storage {found}")));
            }
        }
        let key = match pid.index(2) {
            Some(Value::Str(k)) => k,
            _ => return Err(bad("storage key is not a string")),
        };
        let storage = self.storages.get(&key).ok_or_else(|| bad(&format!("storage {key} missing")))?;
        let offset = o
            .args
            .get(1)
            .and_then(Value::as_i64)
            .and_then(|i| usize::try_from(i).ok())
            .ok_or_else(|| bad("tensor offset"))?;
        let dims = |v: Option<&Value>| -> Result<Vec<usize>, CheckpointError> {
            match v {
                Some(Value::Tuple(t)) => t
                    .iter()
                    .map(|x| x.as_i64().and_then(|i| usize::try_from(i).ok()).ok_or_else(|| bad("tensor dims")))
                    .collect(),
                _ => Err(bad("tensor dims")),
            }
        };
        let shape = dims(o.args.get(2))?;
        let stride = dims(o.args.get(3))?;
        let mut expect = 1;
        for (d, s) in shape.iter().zip(&stride).rev() {
            if *d > 1 && *s != expect {
                return Err(bad("non-contiguous tensors are not supported"));
            }
            expect = expect.checked_mul(*d).ok_or_else(|| bad("tensor dims overflow"))?;
        }
        let n = shape.iter().try_fold(1usize, |n, d| n.checked_mul(*d)).ok_or_else(|| bad("tensor dims overflow"))?;
        let data = offset
            .checked_add(n)
            .and_then(|end| storage.get(offset..end))
            .ok_or_else(|| bad("tensor runs past its storage"))?
            .to_vec();
        Ok(Tensor { shape, data })
    }

    /// A state dict (`OrderedDict` of name → tensor) as tensors.
    pub fn state_dict(&self, value: &Value) -> Result<HashMap<String, Tensor>, CheckpointError> {
        let Value::Dict(items) = value else {
            return Err(CheckpointError::InFile { path: self.path.clone(), msg: "state dict is not a dict".into() });
        };
        items.borrow().iter().map(|(k, v)| Ok((k.as_str().unwrap_or_default().to_string(), self.tensor(v)?))).collect()
    }
}

/// (name, contents) of every entry of a ZIP archive (Stable-Baselines3 saves its models in
/// one), each checked against its CRC-32; compressed entries are refused.
pub fn zip_entries(data: &[u8]) -> Result<Vec<(String, Vec<u8>)>, CheckpointError> {
    zip::entries(data)
}

/// One pickle, read without importing anything (see [`Value`]).
pub fn unpickle(data: &[u8]) -> Result<Value, CheckpointError> {
    pickle::load(data, &mut 0)
}

/// A numpy array of float64, as pickled by `numpy.core.multiarray._reconstruct` (protocols
/// up to 4) or by `numpy._core.numeric._frombuffer` (protocol 5, its buffer in-band).
pub fn numpy_f64(value: &Value) -> Result<Vec<f64>, CheckpointError> {
    let bad = |m: &str| CheckpointError::Format(format!("numpy array: {m}"));
    let Value::Object(o) = value else {
        return Err(bad("not an object"));
    };
    let o = o.borrow();
    if o.class.1 == "_frombuffer" {
        let dtype = match o.args.get(1) {
            Some(Value::Object(d)) => d.borrow().args.first().and_then(|a| a.as_str().map(str::to_string)),
            _ => None,
        };
        if dtype.as_deref() != Some("f8") {
            return Err(bad(&format!("dtype {dtype:?}, expected f8")));
        }
        return match o.args.first() {
            Some(Value::Bytes(b)) if b.len() % 8 == 0 => {
                Ok(b.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect())
            }
            _ => Err(bad("data is not a whole number of f8")),
        };
    }
    let Some(Value::Tuple(state)) = &o.state else {
        return Err(bad("no state"));
    };
    let dtype = match state.get(2) {
        Some(Value::Object(d)) => d.borrow().args.first().and_then(|a| a.as_str().map(str::to_string)),
        _ => None,
    };
    if dtype.as_deref() != Some("f8") {
        return Err(bad(&format!("dtype {dtype:?}, expected f8")));
    }
    match state.get(4) {
        Some(Value::Bytes(b)) if b.len() % 8 == 0 => {
            Ok(b.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect())
        }
        _ => Err(bad("data is not a whole number of f8")),
    }
}

fn floats(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect()
}

fn read_legacy(data: &[u8]) -> Result<(Value, HashMap<String, Vec<f32>>), CheckpointError> {
    let mut pos = 0;
    let magic = pickle::load(data, &mut pos)?;
    // torch's legacy magic number, 0x1950a86a20f9469cfc6c, pickled as a 10-byte LONG1.
    const MAGIC: [u8; 10] = [0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19];
    if !matches!(&magic, Value::LongInt(b) if b[..] == MAGIC) {
        return Err(CheckpointError::Format("not a torch.save file (no magic number)".into()));
    }
    let _protocol = pickle::load(data, &mut pos)?;
    let _sys_info = pickle::load(data, &mut pos)?;
    let root = pickle::load(data, &mut pos)?;
    let keys = pickle::load(data, &mut pos)?;
    let Value::List(keys) = keys else {
        return Err(CheckpointError::Format("storage key list missing".into()));
    };
    let mut storages = HashMap::new();
    for key in keys.borrow().iter() {
        let key = key.as_str().ok_or_else(|| CheckpointError::Format("storage key is not a string".into()))?;
        let n = data.get(pos..pos + 8).ok_or_else(|| CheckpointError::Format(format!("storage {key} truncated")))?;
        let n = u64::from_le_bytes(n.try_into().unwrap());
        pos += 8;
        // A count from the file: checked, so a corrupt one is an error, not an overflow.
        let bytes = usize::try_from(n)
            .ok()
            .and_then(|n| n.checked_mul(4))
            .and_then(|len| pos.checked_add(len))
            .and_then(|end| data.get(pos..end))
            .ok_or_else(|| CheckpointError::Format(format!("storage {key} truncated")))?;
        pos += bytes.len();
        storages.insert(key.to_string(), floats(bytes));
    }
    Ok((root, storages))
}

fn read_zip(data: &[u8]) -> Result<(Value, HashMap<String, Vec<f32>>), CheckpointError> {
    let entries = zip::entries(data)?;
    let (pkl_name, pkl) = entries
        .iter()
        .find(|(n, _)| n.ends_with("/data.pkl"))
        .ok_or_else(|| CheckpointError::Format("zip checkpoint without data.pkl".into()))?;
    let prefix = &pkl_name[..pkl_name.len() - "data.pkl".len()];
    let mut pos = 0;
    let root = pickle::load(pkl, &mut pos)?;
    let storages = entries
        .iter()
        .filter_map(|(n, body)| {
            n.strip_prefix(prefix).and_then(|r| r.strip_prefix("data/")).map(|k| (k.to_string(), floats(body)))
        })
        .collect();
    Ok((root, storages))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A legacy torch.save stream up to its storage list (one key, "0"), by hand.
    fn legacy_head() -> Vec<u8> {
        let mut d = vec![0x80, 2, 0x8a, 10, 0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19, b'.'];
        d.extend([0x80, 2, b'K', 7, b'.']); // protocol
        d.extend([0x80, 2, b'}', b'.']); // sys_info
        d.extend([0x80, 2, b'}', b'.']); // root
        d.extend([0x80, 2, b']', b'X', 1, 0, 0, 0, b'0', b'a', b'.']); // storage keys ["0"]
        d
    }

    #[test]
    fn storage_counts_from_the_file_are_checked_not_trusted() {
        let mut ok = legacy_head();
        ok.extend(2u64.to_le_bytes());
        ok.extend(1.5f32.to_le_bytes());
        ok.extend((-2.0f32).to_le_bytes());
        let ck = Checkpoint::from_bytes(&ok, Path::new("t.model")).unwrap();
        assert_eq!(ck.storages["0"], vec![1.5, -2.0]);
        // Found by tests/fuzz: a count whose byte length overflows `pos + 4·n`.
        for n in [u64::MAX, u64::MAX / 2, 1 << 62] {
            let mut bad = legacy_head();
            bad.extend(n.to_le_bytes());
            let err = Checkpoint::from_bytes(&bad, Path::new("t.model")).unwrap_err().to_string();
            assert!(err.contains("storage 0 truncated"), "{n}: {err}");
        }
    }

    #[test]
    fn deep_nesting_is_refused_without_overflowing_the_stack() {
        // Found by tests/fuzz: TUPLE1 after TUPLE1 nests one level per byte.
        let mut deep = vec![0x80, 2, b'N'];
        deep.extend(std::iter::repeat_n(0x85u8, 500_000));
        deep.push(b'.');
        let err = pickle::load(&deep, &mut 0).unwrap_err().to_string();
        assert!(err.contains("nests deeper than 1000"), "{err}");
        // A list holding itself is fine to read (and to drop: it only leaks).
        let cyclic = [0x80, 2, b']', b'q', 0, b'h', 0, b'a', b'.'];
        assert!(matches!(pickle::load(&cyclic, &mut 0), Ok(Value::List(_))));
        let mut shallow = vec![0x80, 2, b'N'];
        shallow.extend(std::iter::repeat_n(0x85u8, 999));
        shallow.push(b'.');
        assert!(pickle::load(&shallow, &mut 0).is_ok());
    }

    #[test]
    fn tensor_dims_and_offsets_are_checked() {
        let ck = Checkpoint {
            path: PathBuf::from("t.model"),
            root: Value::None,
            storages: HashMap::from([("0".to_string(), vec![1.0; 6])]),
        };
        let tensor = |offset: i64, shape: Vec<i64>| {
            let pid = Value::PersistentId(Box::new(Value::Tuple(vec![
                Value::Str("storage".into()),
                Value::Global("torch".into(), "FloatStorage".into()),
                Value::Str("0".into()),
            ])));
            let dims = |v: &[i64]| Value::Tuple(v.iter().map(|&i| Value::Int(i)).collect());
            let stride: Vec<i64> = vec![1; shape.len()];
            Value::Object(std::rc::Rc::new(std::cell::RefCell::new(Object {
                class: ("torch._utils".into(), "_rebuild_tensor_v2".into()),
                args: vec![pid, Value::Int(offset), dims(&shape), dims(&stride)],
                state: None,
            })))
        };
        assert_eq!(ck.tensor(&tensor(0, vec![6])).unwrap().data.len(), 6);
        // Found by tests/fuzz: negative or overflowing dims and offsets.
        for (offset, shape) in [(-1, vec![2]), (0, vec![-3]), (0, vec![1 << 40, 1 << 40]), (i64::MAX, vec![2])] {
            assert!(ck.tensor(&tensor(offset, shape.clone())).is_err(), "offset {offset}, shape {shape:?}");
        }
    }
}
