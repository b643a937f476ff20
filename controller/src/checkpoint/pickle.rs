//! A pickle virtual machine for the subset of protocols 2–5 that `torch.save`, `pickle.dump`
//! of plain objects (Stable-Baselines3's `VecNormalize`) and cloudpickle's by-reference
//! classes write.
//!
//! Classes are never imported: `GLOBAL` yields a [`Value::Global`] and calling or
//! building it yields a generic [`Object`] holding its arguments and state, which is
//! enough to read tensors, numpy arrays and plain attributes from a checkpoint. Containers
//! and objects are shared (`Rc<RefCell>`) because the memo aliases them and later opcodes
//! (`SETITEMS`, `APPENDS`, `BUILD`) mutate them in place.

use std::cell::RefCell;
use std::rc::Rc;

use super::CheckpointError;

#[derive(Debug, Clone)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    /// An integer too wide for i64, as little-endian two's-complement bytes.
    LongInt(Vec<u8>),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    Tuple(Vec<Value>),
    List(Rc<RefCell<Vec<Value>>>),
    Dict(Rc<RefCell<Vec<(Value, Value)>>>),
    /// `module.name`, not imported.
    Global(String, String),
    Object(Rc<RefCell<Object>>),
    /// A persistent id (torch: `('storage', type, key, location, numel, ...)`).
    PersistentId(Box<Value>),
}

/// An instance of a class we did not import: how it was made and the state it was given.
#[derive(Debug, Clone)]
pub struct Object {
    pub class: (String, String),
    pub args: Vec<Value>,
    pub state: Option<Value>,
}

impl Value {
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Float(f) => Some(*f),
            Value::Int(i) => Some(*i as f64),
            _ => None,
        }
    }

    pub fn as_i64(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            Value::Bool(b) => Some(*b as i64),
            _ => None,
        }
    }

    /// Item `key` of a dict, or attribute `key` of an object whose state is a dict.
    pub fn get(&self, key: &str) -> Option<Value> {
        match self {
            Value::Dict(d) => d.borrow().iter().find(|(k, _)| k.as_str() == Some(key)).map(|(_, v)| v.clone()),
            Value::Object(o) => o.borrow().state.as_ref().and_then(|s| s.get(key)),
            _ => None,
        }
    }

    /// Element `i` of a list or tuple.
    pub fn index(&self, i: usize) -> Option<Value> {
        match self {
            Value::List(l) => l.borrow().get(i).cloned(),
            Value::Tuple(t) => t.get(i).cloned(),
            _ => None,
        }
    }

    /// What kind of value this is, for error messages (never the value itself: it may be
    /// cyclic, and `Debug` would not end).
    pub fn kind(&self) -> String {
        match self {
            Value::None => "None".into(),
            Value::Bool(_) => "a bool".into(),
            Value::Int(_) | Value::LongInt(_) => "an int".into(),
            Value::Float(_) => "a float".into(),
            Value::Str(_) => "a str".into(),
            Value::Bytes(_) => "bytes".into(),
            Value::Tuple(_) => "a tuple".into(),
            Value::List(_) => "a list".into(),
            Value::Dict(_) => "a dict".into(),
            Value::Global(m, n) => format!("{m}.{n}"),
            Value::Object(o) => format!("a {}.{} object", o.borrow().class.0, o.borrow().class.1),
            Value::PersistentId(_) => "a persistent id".into(),
        }
    }

    /// The class of an object, as `module.name`.
    pub fn class_name(&self) -> Option<String> {
        match self {
            Value::Object(o) => Some(format!("{}.{}", o.borrow().class.0, o.borrow().class.1)),
            _ => None,
        }
    }
}

struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], CheckpointError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len()).ok_or_else(|| {
            CheckpointError::Format(format!("pickle truncated at byte {} (needed {n} more)", self.pos))
        })?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, CheckpointError> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<u16, CheckpointError> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().unwrap()))
    }
    fn u32(&mut self) -> Result<u32, CheckpointError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    /// An 8-byte length, checked to fit what is left (so a huge one is an error, not an
    /// allocation).
    fn len8(&mut self) -> Result<usize, CheckpointError> {
        let n = u64::from_le_bytes(self.take(8)?.try_into().unwrap());
        usize::try_from(n).ok().filter(|&n| n <= self.data.len() - self.pos).ok_or_else(|| {
            CheckpointError::Format(format!("pickle length {n} runs past the data at byte {}", self.pos))
        })
    }
    fn line(&mut self) -> Result<String, CheckpointError> {
        let rest = &self.data[self.pos..];
        let n = rest
            .iter()
            .position(|&b| b == b'\n')
            .ok_or_else(|| CheckpointError::Format("unterminated GLOBAL line".into()))?;
        let s = String::from_utf8_lossy(&rest[..n]).into_owned();
        self.pos += n + 1;
        Ok(s)
    }
}

fn bad(msg: impl Into<String>) -> CheckpointError {
    CheckpointError::Format(msg.into())
}

/// Values nest at most this deep. Dropping a value recurses once per level, and a crafted
/// pickle nests one level per byte (`TUPLE1` after `TUPLE1`): without a bound, a file of a
/// few hundred kB overflows the stack. Real checkpoints nest a handful of levels.
pub const MAX_DEPTH: usize = 1000;

/// Runs one pickle starting at `data[*pos]`, advancing `*pos` past its STOP.
pub fn load(data: &[u8], pos: &mut usize) -> Result<Value, CheckpointError> {
    let mut stack: Vec<Value> = vec![];
    let mut memo: std::collections::HashMap<u32, Value> = Default::default();
    let result = run(data, pos, &mut stack, &mut memo);
    // Everything the machine built, whether it finished or not, must be shallow enough to
    // drop by recursion; if not, it is taken apart without recursing.
    let mut built: Vec<&Value> = stack.iter().chain(memo.values()).collect();
    if let Ok(root) = &result {
        built.push(root);
    }
    if deepest(&built) > MAX_DEPTH {
        let everything = stack.drain(..).chain(memo.drain().map(|(_, v)| v)).chain(result.into_iter());
        dismantle(everything.collect());
        return Err(bad(format!("pickle nests deeper than {MAX_DEPTH} levels")));
    }
    result
}

/// The deepest nesting among `values` (shared containers counted once, cycles cut),
/// without recursion.
fn deepest(values: &[&Value]) -> usize {
    use std::collections::HashMap;
    // Depth of a container already measured, by address (nothing moves while we look).
    let mut known: HashMap<*const (), usize> = HashMap::new();
    let address = |v: &Value| -> Option<*const ()> {
        match v {
            Value::List(l) => Some(Rc::as_ptr(l) as *const ()),
            Value::Dict(d) => Some(Rc::as_ptr(d) as *const ()),
            Value::Object(o) => Some(Rc::as_ptr(o) as *const ()),
            Value::Tuple(_) | Value::PersistentId(_) => Some(v as *const Value as *const ()),
            _ => None,
        }
    };
    let mut max = 0;
    for &root in values {
        // Post-order: (value, children listed yet?).
        let mut work: Vec<(&Value, bool)> = vec![(root, false)];
        let mut in_progress: std::collections::HashSet<*const ()> = Default::default();
        while let Some((v, expanded)) = work.pop() {
            let Some(a) = address(v) else { continue };
            if known.contains_key(&a) {
                continue;
            }
            let children = children_of(v);
            if !expanded {
                if !in_progress.insert(a) {
                    continue; // a cycle: dropping it never recurses through it
                }
                work.push((v, true));
                // SAFETY of the raw lifetimes below: the children live inside `v`, which
                // outlives this loop; RefCell contents are not mutated while we look.
                for c in children {
                    work.push((unsafe { &*c }, false));
                }
            } else {
                let d = 1 + children
                    .iter()
                    .filter_map(|&c| address(unsafe { &*c }).and_then(|ca| known.get(&ca).copied()))
                    .max()
                    .unwrap_or(0);
                known.insert(a, d);
                in_progress.remove(&a);
                max = max.max(d);
            }
        }
    }
    max
}

/// Pointers to the values directly inside `v`.
fn children_of(v: &Value) -> Vec<*const Value> {
    match v {
        Value::Tuple(items) => items.iter().map(|c| c as *const Value).collect(),
        Value::List(l) => l.borrow().iter().map(|c| c as *const Value).collect(),
        Value::Dict(d) => d.borrow().iter().flat_map(|(k, v)| [k as *const Value, v as *const Value]).collect(),
        Value::Object(o) => {
            let o = o.borrow();
            o.args.iter().map(|c| c as *const Value).chain(o.state.iter().map(|c| c as *const Value)).collect()
        }
        Value::PersistentId(b) => vec![&**b as *const Value],
        _ => vec![],
    }
}

/// Drops values of any depth without recursing: containers are emptied onto a work list.
fn dismantle(mut work: Vec<Value>) {
    while let Some(v) = work.pop() {
        match v {
            Value::Tuple(items) => work.extend(items),
            Value::List(l) => work.extend(std::mem::take(&mut *l.borrow_mut())),
            Value::Dict(d) => {
                for (k, v) in std::mem::take(&mut *d.borrow_mut()) {
                    work.push(k);
                    work.push(v);
                }
            }
            Value::Object(o) => {
                let mut o = o.borrow_mut();
                work.extend(std::mem::take(&mut o.args));
                work.extend(o.state.take());
            }
            Value::PersistentId(b) => work.push(*b),
            _ => {}
        }
    }
}

fn run(
    data: &[u8],
    pos: &mut usize,
    stack: &mut Vec<Value>,
    memo: &mut std::collections::HashMap<u32, Value>,
) -> Result<Value, CheckpointError> {
    let mut r = Reader { data, pos: *pos };
    let mut marks: Vec<usize> = vec![];
    let pop = |stack: &mut Vec<Value>| stack.pop().ok_or_else(|| bad("pickle stack underflow"));
    let pop_mark = |stack: &mut Vec<Value>, marks: &mut Vec<usize>| -> Result<Vec<Value>, CheckpointError> {
        let m = marks.pop().ok_or_else(|| bad("pickle MARK missing"))?;
        if m > stack.len() {
            return Err(bad("pickle MARK beyond stack"));
        }
        Ok(stack.split_off(m))
    };
    loop {
        let at = r.pos;
        let op = r.u8()?;
        match op {
            0x80 => {
                let proto = r.u8()?;
                if proto > 5 {
                    return Err(bad(format!("pickle protocol {proto} is not supported (up to 5 is)")));
                }
            }
            b'.' => break,
            b'c' => {
                let module = r.line()?;
                let name = r.line()?;
                stack.push(Value::Global(module, name));
            }
            b'q' => {
                let k = r.u8()? as u32;
                memo.insert(k, stack.last().cloned().ok_or_else(|| bad("BINPUT on empty stack"))?);
            }
            b'r' => {
                let k = r.u32()?;
                memo.insert(k, stack.last().cloned().ok_or_else(|| bad("LONG_BINPUT on empty stack"))?);
            }
            b'h' | b'j' => {
                let k = if op == b'h' { r.u8()? as u32 } else { r.u32()? };
                stack.push(memo.get(&k).cloned().ok_or_else(|| bad(format!("memo key {k} unset")))?);
            }
            b'(' => marks.push(stack.len()),
            b't' => {
                let items = pop_mark(stack, &mut marks)?;
                stack.push(Value::Tuple(items));
            }
            b')' => stack.push(Value::Tuple(vec![])),
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                if stack.len() < n {
                    return Err(bad("TUPLEn on short stack"));
                }
                let items = stack.split_off(stack.len() - n);
                stack.push(Value::Tuple(items));
            }
            b'J' => stack.push(Value::Int(r.u32()? as i32 as i64)),
            b'K' => stack.push(Value::Int(r.u8()? as i64)),
            b'M' => stack.push(Value::Int(r.u16()? as i64)),
            0x8a => {
                let n = r.u8()? as usize;
                let bytes = r.take(n)?;
                if n > 8 {
                    stack.push(Value::LongInt(bytes.to_vec()));
                    continue;
                }
                let mut buf = [0u8; 8];
                buf[..n].copy_from_slice(bytes);
                let mut v = i64::from_le_bytes(buf);
                if n > 0 && n < 8 && bytes[n - 1] & 0x80 != 0 {
                    v -= 1i64 << (8 * n);
                }
                stack.push(Value::Int(v));
            }
            b'X' => {
                let n = r.u32()? as usize;
                let s = std::str::from_utf8(r.take(n)?).map_err(|_| bad("BINUNICODE is not UTF-8"))?;
                stack.push(Value::Str(s.to_string()));
            }
            b'U' => {
                // SHORT_BINSTRING: Python 2 str; latin-1 as `encoding='latin1'` would.
                let n = r.u8()? as usize;
                stack.push(Value::Str(r.take(n)?.iter().map(|&b| b as char).collect()));
            }
            b'T' => {
                let n = r.u32()? as usize;
                stack.push(Value::Str(r.take(n)?.iter().map(|&b| b as char).collect()));
            }
            b'C' => {
                let n = r.u8()? as usize;
                stack.push(Value::Bytes(r.take(n)?.to_vec()));
            }
            b'B' => {
                let n = r.u32()? as usize;
                stack.push(Value::Bytes(r.take(n)?.to_vec()));
            }
            b'G' => stack.push(Value::Float(f64::from_be_bytes(r.take(8)?.try_into().unwrap()))),
            b'N' => stack.push(Value::None),
            0x88 => stack.push(Value::Bool(true)),
            0x89 => stack.push(Value::Bool(false)),
            b'}' => stack.push(Value::Dict(Rc::new(RefCell::new(vec![])))),
            b']' => stack.push(Value::List(Rc::new(RefCell::new(vec![])))),
            b's' => {
                let v = pop(stack)?;
                let k = pop(stack)?;
                dict_insert(stack.last(), vec![k, v])?;
            }
            b'u' => {
                let items = pop_mark(stack, &mut marks)?;
                dict_insert(stack.last(), items)?;
            }
            b'a' => {
                let v = pop(stack)?;
                list_extend(stack.last(), vec![v])?;
            }
            b'e' => {
                let items = pop_mark(stack, &mut marks)?;
                list_extend(stack.last(), items)?;
            }
            b'R' | 0x81 => {
                let args = pop(stack)?;
                let callable = pop(stack)?;
                let Value::Tuple(args) = args else {
                    return Err(bad("REDUCE/NEWOBJ arguments are not a tuple"));
                };
                stack.push(call(callable, args)?);
            }
            b'b' => {
                let state = pop(stack)?;
                match stack.last() {
                    Some(Value::Object(o)) => o.borrow_mut().state = Some(state),
                    // An OrderedDict's BUILD sets instance attributes (torch: `_metadata`),
                    // not items; nothing we read needs them.
                    Some(Value::Dict(_)) => {}
                    _ => return Err(bad("BUILD on something that is not an object")),
                }
            }
            b'Q' => {
                let pid = pop(stack)?;
                stack.push(Value::PersistentId(Box::new(pid)));
            }
            // Protocol 4 and 5.
            0x95 => {
                // FRAME: a length hint; the framed opcodes follow inline.
                r.take(8)?;
            }
            0x8c => {
                let n = r.u8()? as usize;
                let s = std::str::from_utf8(r.take(n)?).map_err(|_| bad("SHORT_BINUNICODE is not UTF-8"))?;
                stack.push(Value::Str(s.to_string()));
            }
            0x8d => {
                let n = r.len8()?;
                let s = std::str::from_utf8(r.take(n)?).map_err(|_| bad("BINUNICODE8 is not UTF-8"))?;
                stack.push(Value::Str(s.to_string()));
            }
            0x8e | 0x96 => {
                // BINBYTES8, BYTEARRAY8
                let n = r.len8()?;
                stack.push(Value::Bytes(r.take(n)?.to_vec()));
            }
            0x94 => {
                let k = u32::try_from(memo.len()).map_err(|_| bad("memo overflow"))?;
                memo.insert(k, stack.last().cloned().ok_or_else(|| bad("MEMOIZE on empty stack"))?);
            }
            0x93 => {
                let name = pop(stack)?;
                let module = pop(stack)?;
                match (module, name) {
                    (Value::Str(m), Value::Str(n)) => stack.push(Value::Global(m, n)),
                    _ => return Err(bad("STACK_GLOBAL of something that is not two strings")),
                }
            }
            0x92 => {
                // NEWOBJ_EX: cls, args, kwargs (the keywords are not needed by what we read).
                let _kwargs = pop(stack)?;
                let args = pop(stack)?;
                let callable = pop(stack)?;
                let Value::Tuple(args) = args else {
                    return Err(bad("NEWOBJ_EX arguments are not a tuple"));
                };
                stack.push(call(callable, args)?);
            }
            0x8f => stack.push(Value::List(Rc::new(RefCell::new(vec![])))),
            0x90 => {
                // ADDITEMS onto a set, kept as a list.
                let items = pop_mark(stack, &mut marks)?;
                list_extend(stack.last(), items)?;
            }
            0x91 => {
                let items = pop_mark(stack, &mut marks)?;
                stack.push(Value::List(Rc::new(RefCell::new(items))));
            }
            other => {
                return Err(bad(format!("unsupported pickle opcode 0x{other:02x} at byte {at}")));
            }
        }
    }
    *pos = r.pos;
    stack.pop().ok_or_else(|| bad("pickle ended with an empty stack"))
}

fn dict_insert(target: Option<&Value>, flat: Vec<Value>) -> Result<(), CheckpointError> {
    let Some(Value::Dict(d)) = target else {
        return Err(bad("SETITEM(S) target is not a dict"));
    };
    let mut d = d.borrow_mut();
    let mut it = flat.into_iter();
    while let (Some(k), Some(v)) = (it.next(), it.next()) {
        d.push((k, v));
    }
    Ok(())
}

fn list_extend(target: Option<&Value>, items: Vec<Value>) -> Result<(), CheckpointError> {
    match target {
        Some(Value::List(l)) => {
            l.borrow_mut().extend(items);
            Ok(())
        }
        _ => Err(bad("APPEND(S) target is not a list")),
    }
}

/// Calls a global the way the pickling code meant, for the few whose result we need as
/// data; everything else becomes an [`Object`].
fn call(callable: Value, args: Vec<Value>) -> Result<Value, CheckpointError> {
    let Value::Global(module, name) = callable else {
        return Err(bad("REDUCE of something that is not a global"));
    };
    match (module.as_str(), name.as_str()) {
        ("collections", "OrderedDict") if args.is_empty() => Ok(Value::Dict(Rc::new(RefCell::new(vec![])))),
        // numpy arrays pickled by Python 2 carry their bytes as a latin-1 str.
        ("_codecs", "encode") => match (args.first(), args.get(1).and_then(Value::as_str)) {
            (Some(Value::Str(s)), Some("latin1" | "latin-1")) => s
                .chars()
                .map(|c| u8::try_from(c as u32).map_err(|_| bad("latin-1 text above U+00FF")))
                .collect::<Result<_, _>>()
                .map(Value::Bytes),
            _ => Err(bad("_codecs.encode with an unexpected encoding")),
        },
        _ => Ok(Value::Object(Rc::new(RefCell::new(Object { class: (module, name), args, state: None })))),
    }
}
