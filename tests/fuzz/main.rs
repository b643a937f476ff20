//! Mutation fuzzing of every reader that takes user data or a peer's bytes: schedules
//! (JSON), policy bundles (ONNX protobuf) and the policies built from them, torch.save
//! checkpoints (pickle, zip) through the ATLA import, Stable-Baselines3 zips and
//! VecNormalize pickles through the SB3 import, plant spec files (TOML) through the plant
//! they build, and the IPC messages. Each target
//! starts from valid files (the committed schedule and built-in victims; the ATLA release
//! when present) and applies seeded mutations — bit flips, interesting integers, deleted,
//! duplicated and inserted ranges, truncation, and for JSON swapped tokens and extreme
//! numbers. A case fails on a panic, on taking over a second, or on asking the allocator
//! for more than a gigabyte at once (this binary's allocator refuses it, which aborts
//! the run naming the size). Every rejection must be an `Err`.
//!
//! CI runs `ZO_FUZZ_CASES` cases per target (default 2000); a long campaign:
//! `ZO_FUZZ_CASES=200000 ZO_FUZZ_SEED=7 cargo test --release -p zo-tests --test fuzz -- --nocapture`.
//! A failing input is written under the scratch folder with its case number and seed; once
//! fixed, it goes into `tests/fuzz/regressions/` (named after its target), which every
//! campaign of that target runs first.

use std::alloc::{GlobalAlloc, Layout, System};
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use controller::bundle::{Bundle, Role};
use controller::checkpoint::Checkpoint;
use controller::{BundlePolicy, LearnedAdversary};
use schedules::ipc::{Action, Observation, PlantPoses, PlantState};
use schedules::schedule::Schedule;

/// The largest single allocation a reader may ask for.
const ALLOCATION_LIMIT: usize = 1 << 30;

struct Guarded;

// SAFETY: forwards to the system allocator; refusing (null) is allowed by GlobalAlloc.
unsafe impl GlobalAlloc for Guarded {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > ALLOCATION_LIMIT {
            // Inside the allocator nothing may allocate: the message is built on the stack.
            let mut msg = [0u8; 96];
            let len = refusal_message(layout.size(), &mut msg);
            // SAFETY: writing `len` initialized bytes of a stack buffer to stderr.
            unsafe { libc_write(msg.as_ptr(), len) };
            return std::ptr::null_mut();
        }
        // SAFETY: same layout contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: ptr came from System.alloc with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Writes "fuzz: refused an allocation of N bytes (limit L)\n" into `buf` without
/// allocating; returns its length.
fn refusal_message(size: usize, buf: &mut [u8; 96]) -> usize {
    fn put(buf: &mut [u8; 96], at: &mut usize, bytes: &[u8]) {
        buf[*at..*at + bytes.len()].copy_from_slice(bytes);
        *at += bytes.len();
    }
    fn put_number(buf: &mut [u8; 96], at: &mut usize, mut n: usize) {
        let mut digits = [0u8; 20];
        let mut i = digits.len();
        loop {
            i -= 1;
            digits[i] = b'0' + (n % 10) as u8;
            n /= 10;
            if n == 0 {
                break;
            }
        }
        put(buf, at, &digits[i..]);
    }
    let mut at = 0;
    put(buf, &mut at, b"fuzz: refused an allocation of ");
    put_number(buf, &mut at, size);
    put(buf, &mut at, b" bytes (limit ");
    put_number(buf, &mut at, ALLOCATION_LIMIT);
    put(buf, &mut at, b")\n");
    at
}

#[test]
fn the_refusal_message_is_written_without_allocating() {
    let mut buf = [0u8; 96];
    let len = refusal_message(usize::MAX, &mut buf);
    let text = std::str::from_utf8(&buf[..len]).unwrap();
    assert_eq!(text, format!("fuzz: refused an allocation of {} bytes (limit {ALLOCATION_LIMIT})\n", usize::MAX));
}

unsafe extern "C" {
    fn write(fd: i32, buf: *const u8, count: usize) -> isize;
}

unsafe fn libc_write(buf: *const u8, len: usize) {
    // SAFETY: the caller passes a valid buffer of `len` bytes.
    unsafe { write(2, buf, len) };
}

#[global_allocator]
static ALLOCATOR: Guarded = Guarded;

/// SplitMix64: a small, seeded, portable stream.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const INTERESTING: [u64; 12] =
    [0, 1, 0x7f, 0x80, 0xff, 0x7fff, 0xffff, 0x7fff_ffff, 0xffff_ffff, 1 << 31, 1 << 40, u64::MAX];
const JSON_TOKENS: [&str; 14] = [
    "1e400",
    "-1e400",
    "NaN",
    "-0",
    "null",
    "[]",
    "{}",
    "\"\"",
    "18446744073709551616",
    "-1",
    "true",
    "[[",
    "]]",
    "\"\\u0000\"",
];

fn mutate(rng: &mut Rng, seed: &[u8], json: bool) -> Vec<u8> {
    let mut data = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = data.len().max(1);
        match rng.below(if json { 9 } else { 7 }) {
            0 => {
                if !data.is_empty() {
                    let i = rng.below(data.len());
                    data[i] ^= 1 << rng.below(8);
                }
            }
            1 => {
                if !data.is_empty() {
                    let i = rng.below(data.len());
                    data[i] = INTERESTING[rng.below(5)] as u8;
                }
            }
            2 => {
                let width = [1, 2, 4, 8][rng.below(4)];
                if data.len() >= width {
                    let i = rng.below(data.len() - width + 1);
                    let v = INTERESTING[rng.below(INTERESTING.len())].to_le_bytes();
                    data[i..i + width].copy_from_slice(&v[..width]);
                }
            }
            3 => {
                let (a, n) = (rng.below(len), 1 + rng.below(64));
                let end = (a + n).min(data.len());
                if a < end {
                    data.drain(a..end);
                }
            }
            4 => {
                let (a, n) = (rng.below(len), 1 + rng.below(256));
                let end = (a + n).min(data.len());
                if a < end {
                    let copy = data[a..end].to_vec();
                    let at = rng.below(data.len());
                    data.splice(at..at, copy);
                }
            }
            5 => data.truncate(rng.below(len)),
            6 => {
                let at = rng.below(len).min(data.len());
                let bytes: Vec<u8> = (0..1 + rng.below(16)).map(|_| rng.next() as u8).collect();
                data.splice(at..at, bytes);
            }
            // JSON: replace a number or a punctuation mark by an extreme token.
            _ => {
                let spots: Vec<usize> = data
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| b.is_ascii_digit() || matches!(b, b'[' | b']' | b'{' | b'}' | b',' | b':'))
                    .map(|(i, _)| i)
                    .collect();
                if !spots.is_empty() {
                    let i = spots[rng.below(spots.len())];
                    let mut end = i + 1;
                    while end < data.len() && (data[end].is_ascii_digit() || matches!(data[end], b'.' | b'e' | b'-')) {
                        end += 1;
                    }
                    let token = JSON_TOKENS[rng.below(JSON_TOKENS.len())].as_bytes().to_vec();
                    data.splice(i..end, token);
                }
            }
        }
    }
    data
}

/// Where the last panic happened (the quiet hook records it for the failure message).
static PANIC_AT: std::sync::Mutex<String> = std::sync::Mutex::new(String::new());

fn cases() -> usize {
    std::env::var("ZO_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(2000)
}

fn base_seed() -> u64 {
    std::env::var("ZO_FUZZ_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(1)
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// Runs `target` on `cases()` mutations of the seeds; returns how many it accepted.
fn campaign(name: &str, seeds: &[Vec<u8>], json: bool, target: impl Fn(&[u8]) -> bool) -> (usize, usize) {
    assert!(!seeds.is_empty(), "{name}: no seed inputs");
    // Quiet the default hook: a panic is reported below with its input, once.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|info| {
        let at = info.location().map(|l| format!("{}:{}", l.file(), l.line())).unwrap_or_default();
        *PANIC_AT.lock().unwrap() = at;
    }));
    let mut rng =
        Rng(base_seed()
            ^ name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3)));
    let (n, mut accepted) = (cases(), 0);
    let mut failure = None;
    for k in 0..n {
        let input = if k < seeds.len() {
            seeds[k].clone()
        } else {
            let from = rng.below(seeds.len());
            mutate(&mut rng, &seeds[from], json)
        };
        let started = Instant::now();
        let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| target(&input)));
        let took = started.elapsed();
        let problem = match outcome {
            Err(p) => Some(format!(
                "panicked at {}: {}",
                PANIC_AT.lock().unwrap(),
                p.downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default()
            )),
            Ok(_) if took > Duration::from_secs(1) => Some(format!("took {:.1} s", took.as_secs_f64())),
            Ok(ok) => {
                accepted += ok as usize;
                None
            }
        };
        if let Some(problem) = problem {
            let dir = zo_tests::scratch_dir(&format!("fuzz_{name}"));
            let file = dir.join(format!("case{k}-seed{}.bin", base_seed()));
            std::fs::write(&file, &input).unwrap();
            failure = Some(format!("{name}: case {k} {problem}; input in {}", file.display()));
            break;
        }
    }
    std::panic::set_hook(hook);
    if let Some(f) = failure {
        panic!("{f}");
    }
    println!("{name}: {n} cases, {accepted} accepted, every other one a clean error");
    (n, accepted)
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn schedule_reader() {
    let seeds = vec![read(&repo_root().join("docs/results/dubins/schedule-obs-eps0.3-seed0.json"))];
    campaign("schedule", &seeds, true, |bytes| {
        let Ok(text) = std::str::from_utf8(bytes) else { return false };
        Schedule::from_json(text, "fuzz.json").is_ok()
    });
}

fn victims() -> Vec<Vec<u8>> {
    ["halfcheetah", "hopper", "dubins_rejoin"]
        .iter()
        .map(|n| read(&repo_root().join(format!("controller/victims/{n}.onnx"))))
        .collect()
}

/// Inputs a campaign once failed on (now fixed), run first on every campaign of their kind.
fn regressions(prefix: &str) -> Vec<Vec<u8>> {
    let dir = repo_root().join("tests/fuzz/regressions");
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(&dir).map(|d| d.flatten().map(|e| e.path()).collect()).unwrap_or_default();
    files.retain(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with(prefix)));
    files.sort();
    files.iter().map(|p| read(p)).collect()
}

#[test]
fn bundle_reader_and_policy() {
    let mut seeds = victims();
    seeds.extend(regressions("bundle-"));
    campaign("bundle", &seeds, false, |bytes| {
        let Ok(bundle) = Bundle::from_bytes(bytes.to_vec()) else { return false };
        // An accepted bundle must also build and run: one step from a zero observation.
        let obs = vec![0.0; bundle.meta.normalizer.mean.len()];
        match bundle.meta.role {
            Role::Victim => {
                let mut policy = BundlePolicy::new(&bundle);
                let mut z = vec![0.0; policy.z_width()];
                policy.normalize(&obs[..obs.len().min(z.len())], &mut z);
                let mut action = vec![0.0; bundle.meta.action_low.len()];
                policy.act_on_z(&z, &mut action);
            }
            Role::Adversary => {
                let _ = LearnedAdversary::new(&bundle);
            }
        }
        true
    });
}

#[test]
fn checkpoint_reader_and_atla_import() {
    // The ATLA release: a zip and a legacy torch.save, the seeds of both readers.
    let Some(atla) = zo_tests::atla_dir_or_skip("checkpoint_reader_and_atla_import") else { return };
    let files = ["PPO/model-ppo-hopper.model", "PPO/model-ppo-halfcheetah.model"];
    let seeds: Vec<Vec<u8>> = files.iter().map(|f| read(&atla.join(f))).collect();
    // Hopper's dimensions: the import checks the network against them.
    let hopper = controller::atla::EnvInfo {
        name: "Hopper-v4".into(),
        obs_dim: 11,
        action_low: vec![-1.0; 3],
        action_high: vec![1.0; 3],
    };
    campaign("checkpoint", &seeds, false, |bytes| {
        let Ok(ck) = Checkpoint::from_bytes(bytes, Path::new("fuzz.model")) else { return false };
        // Past the pickle and zip layers: the ATLA layout, its tensors and the bundle they make.
        controller::atla::import_checkpoint(ck, Path::new("model-fuzz.model"), &hopper, None).is_ok()
    });
}

#[test]
fn sb3_import() {
    let fixtures = repo_root().join("tools/zo/tests/fixtures/sb3");
    let hopper = controller::atla::EnvInfo {
        name: "Hopper-v4".into(),
        obs_dim: 11,
        action_low: vec![-1.0; 3],
        action_high: vec![1.0; 3],
    };
    let zips: Vec<Vec<u8>> =
        ["ppo.zip", "sac.zip", "td3.zip", "a2c.zip"].iter().map(|f| read(&fixtures.join(f))).collect();
    campaign("sb3-zip", &zips, false, |bytes| {
        controller::sb3::import_bytes(bytes, Path::new("fuzz.zip"), None, &hopper).is_ok()
    });
    let model = read(&fixtures.join("ppo_vecnormalize.zip"));
    let pkl = vec![read(&fixtures.join("ppo_vecnormalize.pkl"))];
    campaign("sb3-vecnormalize", &pkl, false, |bytes| {
        let stats = Some((bytes, Path::new("fuzz.pkl")));
        controller::sb3::import_bytes(&model, Path::new("fuzz.zip"), stats, &hopper).is_ok()
    });
}

#[test]
fn spec_files_and_their_plants() {
    use plant_sim::Plant;
    let dir = repo_root().join("target/test-scratch/fuzz-spec");
    std::fs::create_dir_all(&dir).unwrap();
    let specs = plant_sim::spec::shipped_dir();
    let seeds: Vec<Vec<u8>> =
        ["hopper.toml", "reacher.toml", "inverted_double_pendulum.toml"].iter().map(|f| read(&specs.join(f))).collect();
    let path = dir.join("fuzz.toml");
    campaign("spec", &seeds, false, |bytes| {
        std::fs::write(&path, bytes).unwrap();
        let Ok(spec) = plant_sim::spec::LoadedSpec::read(&path) else { return false };
        let Ok(mut plant) = plant_sim::SpecPlant::new(std::sync::Arc::new(spec)) else { return false };
        // A plant that loads must step and observe without panicking.
        let action = vec![0.0; plant.act_dim()];
        let mut obs = vec![0.0; plant.obs_dim()];
        plant.step(&action, plant.period().dt(), schedules::timing::Integration::Exact);
        plant.observe(&mut obs);
        true
    });
}

/// The bytes of an all-zero message with one u32 length field set (at its offset), as a
/// valid seed: the messages are integers and floats only, so any bytes are a value.
fn seed_with<T>(field_offset: usize, len: u32) -> Vec<u8> {
    let mut bytes = vec![0u8; std::mem::size_of::<T>()];
    bytes[field_offset..field_offset + 4].copy_from_slice(&len.to_ne_bytes());
    bytes
}

/// A message from (a prefix of) `bytes`, zero-filled to its size.
fn decode<T: Copy>(bytes: &[u8]) -> T {
    let mut full = vec![0u8; std::mem::size_of::<T>()];
    let n = bytes.len().min(full.len());
    full[..n].copy_from_slice(&bytes[..n]);
    // SAFETY: `full` holds size_of::<T>() initialized bytes, and every bit pattern is a valid
    // value of these repr(C) structs of integer and f64 fields and arrays.
    unsafe { std::ptr::read_unaligned(full.as_ptr().cast::<T>()) }
}

#[test]
fn ipc_message_decoding() {
    use std::mem::offset_of;
    let state = [
        seed_with::<PlantState>(offset_of!(PlantState, obs_len), 11),
        seed_with::<PlantState>(offset_of!(PlantState, snapshot_len), 20),
    ];
    campaign("ipc-state", &state, false, |b| {
        let m: PlantState = decode(b);
        m.observation().is_ok() && m.snapshot_state().is_ok()
    });
    campaign("ipc-observation", &[seed_with::<Observation>(offset_of!(Observation, z_len), 11)], false, |b| {
        let m: Observation = decode(b);
        m.perturbed().is_ok() && m.perturbation().is_ok()
    });
    campaign("ipc-action", &[seed_with::<Action>(offset_of!(Action, act_len), 3)], false, |b| {
        decode::<Action>(b).values().is_ok()
    });
    campaign("ipc-poses", &[seed_with::<PlantPoses>(offset_of!(PlantPoses, bodies), 8)], false, |b| {
        decode::<PlantPoses>(b).body_poses().is_ok()
    });
}
