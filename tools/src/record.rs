//! `zo replay --mcap`: a fourth participant that subscribes to every service of the run and
//! writes what it hears to MCAP for Foxglove (JSON messages with JSON-Schema schemas, which
//! Foxglove plots without set-up; body poses as `foxglove.FrameTransforms` for the 3D panel).
//!
//! The file is chunked and flushed every 100 ms, so if zo itself dies the `.part` file is
//! readable up to the last flush; a finished run gets its summary section and is renamed
//! into place.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mcap::records::MessageHeader;
use schedules::ipc::{
    Action, Actions, Bus, Inbox, Observation, Observations, PlantPoses, PlantState, Poses, Requests, Role,
    StateRequest, States, Topic, monotonic_ns,
};
use serde_json::{Value, json};

/// Everything the recorder needs besides the bus.
pub struct RecordSpec {
    /// The MCAP file (None: serve live only).
    pub path: Option<PathBuf>,
    /// Serve the run over Foxglove's WebSocket protocol on this HOST:PORT.
    pub live: Option<String>,
    pub session: String,
    pub body_names: Vec<String>,
    /// The plant's look, written once as `/scene` (a `foxglove.SceneUpdate`).
    pub visuals: Vec<plant_sim::scene::Visual>,
    /// Every body's pose at each instant of the offline episode (positions, quaternions):
    /// drawn as a translucent ghost in frames `ghost/BODY` beside the run.
    pub predicted: Vec<(Vec<f64>, Vec<f64>)>,
    pub metadata: BTreeMap<String, String>,
    pub schedule_json: Vec<u8>,
    pub policy_sha256: String,
}

/// Counts per topic, returned when the recording ends.
pub type Counts = BTreeMap<String, u64>;

const NUM: &str = r#"{"type":"number"}"#;

fn schema_of(title: &str, fields: &[(&str, &str)]) -> Vec<u8> {
    let props: Vec<String> = fields.iter().map(|(k, t)| format!(r#""{k}":{t}"#)).collect();
    let required: Vec<String> = fields.iter().map(|(k, _)| format!(r#""{k}""#)).collect();
    format!(
        r#"{{"title":"{title}","type":"object","properties":{{{}}},"required":[{}]}}"#,
        props.join(","),
        required.join(",")
    )
    .into_bytes()
}

fn numbers() -> String {
    r#"{"type":"array","items":{"type":"number"}}"#.to_string()
}

const FRAME_TRANSFORMS: &str = r#"{"title":"foxglove.FrameTransforms","type":"object","properties":{"transforms":{"type":"array","items":{"title":"foxglove.FrameTransform","type":"object","properties":{"timestamp":{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":{"type":"object","title":"foxglove.Vector3","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"rotation":{"type":"object","title":"foxglove.Quaternion","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}},"required":["transforms"]}"#;

struct Topics {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    live: Option<crate::live_view::LiveView>,
    ids: BTreeMap<&'static str, u16>,
    counts: Counts,
    last_log: u64,
    epoch_offset: u64,
}

impl Topics {
    fn write(&mut self, topic: Topic, publish_mono: u64, value: &Value) -> anyhow::Result<()> {
        self.write_to(topic.as_str(), publish_mono, value)
    }

    fn write_to(&mut self, topic: &'static str, publish_mono: u64, value: &Value) -> anyhow::Result<()> {
        let now = self.epoch_offset + monotonic_ns();
        // Log times never go backwards within the file.
        self.last_log = self.last_log.max(now);
        let seq = self.counts.entry(topic.to_string()).or_insert(0);
        *seq += 1;
        let header = MessageHeader {
            channel_id: self.ids.get(topic).copied().unwrap_or(0),
            sequence: *seq as u32,
            log_time: self.last_log,
            publish_time: if publish_mono > 0 { self.epoch_offset + publish_mono } else { self.last_log },
        };
        let bytes = value.to_string();
        if let Some(writer) = &mut self.writer {
            writer.write_to_known_channel(&header, bytes.as_bytes())?;
        }
        if let Some(live) = &self.live {
            live.log(topic, bytes.as_bytes(), header.log_time);
        }
        Ok(())
    }
}

fn us(ns: u64) -> Value {
    if ns == u64::MAX { Value::Null } else { json!(ns as f64 / 1e3) }
}

/// Records until `stop` is set and the inboxes are drained.
pub fn record(spec: RecordSpec, stop: Arc<AtomicBool>, ready: Arc<AtomicBool>) -> anyhow::Result<Counts> {
    let bus = Bus::join(&spec.session, Role::Recorder)?;
    let requests: Inbox<StateRequest> = bus.inbox::<Requests>()?;
    let states: Inbox<PlantState> = bus.inbox::<States>()?;
    let observations: Inbox<Observation> = bus.inbox::<Observations>()?;
    let actions: Inbox<Action> = bus.inbox::<Actions>()?;
    let poses: Inbox<PlantPoses> = bus.inbox::<Poses>()?;

    let part = spec.path.as_ref().map(|p| p.with_extension("mcap.part"));
    let mut writer = match &part {
        Some(part) => {
            let file = BufWriter::new(File::create(part)?);
            // The writer keeps an index entry (~300 B) per chunk for the summary: 1 MiB chunks
            // (at most one per 100 ms flush at 1 kHz) keep zo's memory flat on long runs, where
            // 64 KiB chunks grew it by 2 MB in 3 minutes.
            let opts = mcap::WriteOptions::new().compression(None).chunk_size(Some(1 << 20)).profile("zo");
            Some(opts.create(file)?)
        }
        None => None,
    };
    let mut ids = BTreeMap::new();
    let defs: [(Topic, &str, Vec<u8>); 6] = [
        (
            Topic::Request,
            "zo.StateRequest",
            schema_of("zo.StateRequest", &[("seq", NUM), ("gamma_s", NUM), ("planned_time_s", NUM)]),
        ),
        (
            Topic::PlantState,
            "zo.PlantState",
            schema_of(
                "zo.PlantState",
                &[
                    ("seq", NUM),
                    ("t_sim", NUM),
                    ("reward", NUM),
                    ("terminated", r#"{"type":"boolean"}"#),
                    ("deadline_miss", r#"{"type":"boolean"}"#),
                    ("observation", &numbers()),
                    ("hop_latency_us", r#"{"type":["number","null"]}"#),
                    ("actuation_error_us", r#"{"type":["number","null"]}"#),
                    ("publish_lateness_us", NUM),
                ],
            ),
        ),
        (
            Topic::Observation,
            "zo.Observation",
            schema_of(
                "zo.Observation",
                &[("seq", NUM), ("z", &numbers()), ("delta", &numbers()), ("delta_inf_norm", NUM)],
            ),
        ),
        (
            Topic::Action,
            "zo.Action",
            schema_of("zo.Action", &[("seq", NUM), ("action", &numbers()), ("compute_latency_us", NUM)]),
        ),
        (Topic::Transforms, "foxglove.FrameTransforms", FRAME_TRANSFORMS.as_bytes().to_vec()),
        (
            Topic::Timing,
            "zo.Timing",
            schema_of(
                "zo.Timing",
                &[("seq", NUM), ("planned_instant_s", NUM), ("actual_instant_s", r#"{"type":["number","null"]}"#)],
            ),
        ),
    ];
    let mut channels: Vec<(&'static str, &str, Vec<u8>)> =
        defs.iter().map(|(topic, name, schema)| (topic.as_str(), *name, schema.clone())).collect();
    channels.push((crate::scene::TOPIC, crate::scene::SCHEMA_NAME, crate::scene::schema().into_bytes()));
    if let Some(writer) = &mut writer {
        for (topic, name, schema) in &channels {
            let schema_id = writer.add_schema(name, "jsonschema", schema)?;
            ids.insert(*topic, writer.add_channel(schema_id, topic, "json", &BTreeMap::new())?);
        }
    }
    let live = match &spec.live {
        Some(addr) => {
            let topics: Vec<(String, String, Vec<u8>)> =
                channels.iter().map(|(t, n, s)| (t.to_string(), n.to_string(), s.clone())).collect();
            let view = crate::live_view::LiveView::start(addr, &topics)?;
            let host = crate::live_view::parse_addr(addr).map_err(anyhow::Error::msg)?.0;
            eprintln!(
                "foxglove: serving ws://{host}:{} (in Foxglove: Open connection → Foxglove WebSocket)",
                view.port()
            );
            Some(view)
        }
        None => None,
    };
    // Subscribed, and serving if asked: the processes may start.
    ready.store(true, Ordering::SeqCst);
    let epoch_now = SystemTime::now().duration_since(UNIX_EPOCH)?.as_nanos() as u64;
    if let Some(writer) = &mut writer {
        writer.write_metadata(&mcap::records::Metadata { name: "zo.run".into(), metadata: spec.metadata.clone() })?;
    }
    let mut t =
        Topics { writer, live, ids, counts: Counts::new(), last_log: 0, epoch_offset: epoch_now - monotonic_ns() };
    // The robot, once: every entity is frame-locked to a body frame the transforms move.
    let mut scene = crate::scene::scene_update(&spec.visuals, &spec.body_names, epoch_now);
    if !spec.predicted.is_empty() {
        let ghost = crate::scene::ghost_entities(&spec.visuals, &spec.body_names, epoch_now);
        scene["entities"].as_array_mut().expect("entities").extend(ghost);
    }
    t.write_to(crate::scene::TOPIC, 0, &scene)?;
    // A live client may connect at any time and streams do not replay: the scene is sent
    // to it again every second (the MCAP holds it once).
    let mut scene_sent = Instant::now();
    let mut trails = crate::scene::Trails::new(&spec.visuals, &spec.body_names);
    let mut last_flush = Instant::now();
    let mut t0 = 0u64;
    let mut speed_planned: BTreeMap<u64, u64> = BTreeMap::new();
    loop {
        let finishing = stop.load(Ordering::SeqCst);
        let mut any = false;
        while let Some(r) = requests.try_recv()? {
            any = true;
            if r.stop != 0 {
                continue;
            }
            t0 = r.t0_ns;
            speed_planned.insert(r.seq, r.planned_ns);
            let planned_s = (r.planned_ns.saturating_sub(t0)) as f64 * 1e-9;
            t.write(
                Topic::Request,
                r.planned_ns,
                &json!({"seq": r.seq, "gamma_s": r.gamma, "planned_time_s": planned_s}),
            )?;
        }
        while let Some(s) = states.try_recv()? {
            any = true;
            let obs = s.observation()?;
            t.write(Topic::PlantState, s.sent_ns, &json!({"seq": s.seq, "t_sim": s.t_sim, "reward": s.reward, "terminated": s.terminated != 0, "deadline_miss": s.missed != 0, "observation": obs, "hop_latency_us": us(s.hop_ns), "actuation_error_us": us(s.actuation_error_ns), "publish_lateness_us": s.lateness_ns as f64 / 1e3}))?;
            if s.seq > 0 {
                let planned = speed_planned.remove(&(s.seq - 1)).unwrap_or(0);
                let actual = (s.actuation_error_ns != u64::MAX)
                    .then(|| (planned + s.actuation_error_ns).saturating_sub(t0) as f64 * 1e-9);
                t.write(Topic::Timing, s.sent_ns, &json!({"seq": s.seq - 1, "planned_instant_s": planned.saturating_sub(t0) as f64 * 1e-9, "actual_instant_s": actual}))?;
            }
        }
        while let Some(o) = observations.try_recv()? {
            any = true;
            if o.stop != 0 {
                continue;
            }
            let (z, delta) = (o.perturbed()?, o.perturbation()?);
            let norm = delta.iter().fold(0.0f64, |m, d| m.max(d.abs()));
            t.write(
                Topic::Observation,
                o.release_ns,
                &json!({"seq": o.seq, "z": z, "delta": delta, "delta_inf_norm": norm}),
            )?;
        }
        while let Some(a) = actions.try_recv()? {
            any = true;
            t.write(Topic::Action, a.sent_ns, &json!({"seq": a.seq, "action": a.values()?, "compute_latency_us": a.sent_ns.saturating_sub(a.release_ns) as f64 / 1e3}))?;
        }
        while let Some(p) = poses.try_recv()? {
            any = true;
            let stamp = t.epoch_offset + monotonic_ns();
            let (positions, orientations) = p.body_poses()?;
            let transform = |frame: String, x: &[f64], q: &[f64]| {
                json!({
                    "timestamp": {"sec": stamp / 1_000_000_000, "nsec": stamp % 1_000_000_000},
                    "parent_frame_id": "world",
                    "child_frame_id": frame,
                    "translation": {"x": x[0], "y": x[1], "z": x[2]},
                    "rotation": {"x": q[1], "y": q[2], "z": q[3], "w": q[0]},
                })
            };
            let mut transforms: Vec<Value> = (1..p.bodies as usize)
                .map(|b| {
                    let (x, q) = (&positions[3 * b..3 * b + 3], &orientations[4 * b..4 * b + 4]);
                    transform(crate::scene::frame_name(&spec.body_names, b), x, q)
                })
                .collect();
            // The ghost: where the offline episode had each body at this instant (it holds
            // its last pose once the real run goes on past it).
            if let Some((gx, gq)) = spec.predicted.get(p.seq as usize).or(spec.predicted.last()) {
                for b in 1..(p.bodies as usize).min(gx.len() / 3).min(gq.len() / 4) {
                    let frame = crate::scene::ghost_frame(&crate::scene::frame_name(&spec.body_names, b));
                    transforms.push(transform(frame, &gx[3 * b..3 * b + 3], &gq[4 * b..4 * b + 4]));
                }
            }
            t.write(Topic::Transforms, 0, &json!({ "transforms": transforms }))?;
            if !trails.is_empty()
                && let Some(update) = trails.push(positions, stamp)
            {
                t.write_to(crate::scene::TOPIC, 0, &update)?;
            }
        }
        if last_flush.elapsed() > Duration::from_millis(100) {
            if let Some(writer) = &mut t.writer {
                writer.flush()?;
            }
            last_flush = Instant::now();
        }
        if let Some(live) = &t.live
            && scene_sent.elapsed() > Duration::from_secs(1)
        {
            live.log(crate::scene::TOPIC, scene.to_string().as_bytes(), t.epoch_offset + monotonic_ns());
            scene_sent = Instant::now();
        }
        if finishing && !any {
            break;
        }
        if !any {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    let (Some(mut writer), Some(part), Some(path)) = (t.writer.take(), part, spec.path.as_ref()) else {
        return Ok(t.counts);
    };
    let log_time = t.last_log;
    writer.attach(&mcap::Attachment {
        log_time,
        create_time: log_time,
        name: "schedule.json".into(),
        media_type: "application/json".into(),
        data: std::borrow::Cow::Borrowed(&spec.schedule_json),
    })?;
    writer.attach(&mcap::Attachment {
        log_time,
        create_time: log_time,
        name: "policy.sha256".into(),
        media_type: "text/plain".into(),
        data: std::borrow::Cow::Owned(spec.policy_sha256.clone().into_bytes()),
    })?;
    writer.finish()?;
    drop(writer);
    std::fs::rename(&part, path)?;
    Ok(t.counts)
}
