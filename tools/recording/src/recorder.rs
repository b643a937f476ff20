//! The recorder: a fourth participant that subscribes to every service of the run and logs
//! what it hears into one Foxglove SDK context — the MCAP file and, if asked, the live
//! server are that context's sinks, fed by the same log calls.
//!
//! The file's chunks are zstd-compressed and closed every [`FLUSH_EVERY`], and a thread of
//! its own writes them (`disk`: a stalled write never stops the draining), so if zo itself
//! dies the `.part` file is readable up to the last flush (`zo recover` indexes it); a finished run gets its summary
//! section and attachments (the schedule as `schedule.json.zst`, the policy's sha256) and is
//! renamed into place.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use foxglove::messages::{FrameTransform, FrameTransforms, Quaternion, SceneUpdate, Vector3};
use foxglove::{Channel, Context, Encode, McapAttachment, McapCompression, McapWriteOptions, PartialMetadata};
use schedules::ipc::{
    Action, Actions, Bus, Inbox, Observation, Observations, Participant, PlantPoses, PlantState, Poses, Requests,
    StateRequest, States, Topic, monotonic_ns,
};

use crate::disk::QueuedFile;
use crate::live::LiveServer;
use crate::messages::{self, Packed};
use crate::scene;

/// Everything the recorder needs besides the bus.
#[derive(Debug)]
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
    /// The poses' rate per wall second (0: every step).
    pub scene_hz: f64,
}

/// The poses' default rate: a display's, not the loop's.
pub const SCENE_HZ: f64 = 30.0;

/// Counts per topic, returned when the recording ends.
pub type Counts = BTreeMap<String, u64>;

/// How often the file's open chunk is closed and written out: what a killed zo can lose.
pub const FLUSH_EVERY: Duration = Duration::from_secs(1);

/// How long the recorder sleeps when every inbox is empty. Nothing waits on it (the inboxes
/// hold 4096 messages, 4 s at 1 kHz), so it wakes rarely: polling every 200 µs cost 10% of a
/// core at 20 Hz.
const IDLE_SLEEP: Duration = Duration::from_millis(2);

/// How long the recorder waits for every sender's publisher before it says which are missing.
const SILENT_SENDERS_AFTER: Duration = Duration::from_secs(3);

/// The largest chunk before it is closed early. The writer keeps an index entry per chunk
/// for the summary; at most one chunk a flush keeps zo's memory flat on long runs.
const CHUNK_SIZE: u64 = 1 << 20;

/// The MCAP writer's settings. zstd, measured on a 1 kHz Hopper soak's own messages (docs/realtime.md):
/// 12.0 MB per 20 s against lz4's 14.6 and none's 26.1, for 40% more compression time than
/// lz4 (both a small share of the recorder's core).
///
/// zstd compresses in the recorder's own thread (`compression_threads(0)`): the writer's
/// default starts a worker per physical core, whose hand-offs every message competed with the
/// loop's processes for this machine's two cores.
pub fn write_options(compression: Option<McapCompression>) -> McapWriteOptions {
    McapWriteOptions::new().compression(compression).compression_threads(0).chunk_size(Some(CHUNK_SIZE)).profile("zo")
}

/// The schedule attachment's zstd level: the default. Level 19 packed a 10 000-step schedule
/// 2 MB → 0.25 MB but took a fifth of zo's CPU over the run, and long runs' schedules are
/// hundreds of MB.
const SCHEDULE_ZSTD_LEVEL: i32 = 3;

/// One typed channel per topic, all in the recorder's context.
struct Channels {
    request: Channel<messages::StateRequest>,
    state: Channel<messages::PlantState>,
    observation: Channel<messages::Observation>,
    action: Channel<messages::Action>,
    timing: Channel<messages::Timing>,
    transforms: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
}

impl Channels {
    fn new(ctx: &Arc<Context>) -> Channels {
        Channels {
            request: ctx.channel_builder(Topic::Request.as_str()).build(),
            state: ctx.channel_builder(Topic::PlantState.as_str()).build(),
            observation: ctx.channel_builder(Topic::Observation.as_str()).build(),
            action: ctx.channel_builder(Topic::Action.as_str()).build(),
            timing: ctx.channel_builder(Topic::Timing.as_str()).build(),
            transforms: ctx.channel_builder(Topic::Transforms.as_str()).build(),
            scene: ctx.channel_builder(scene::TOPIC).build(),
        }
    }
}

/// Log times (never decreasing within the file) and the message counts.
struct Clock {
    counts: Counts,
    last_log: u64,
    epoch_offset: u64,
}

impl Clock {
    fn log<T: Encode>(&mut self, channel: &Channel<T>, message: &T) {
        self.last_log = self.last_log.max(self.epoch_offset + monotonic_ns());
        *self.counts.entry(channel.topic().to_string()).or_insert(0) += 1;
        channel.log_with_meta(message, PartialMetadata { log_time: Some(self.last_log) });
    }
}

fn us(ns: u64) -> Option<f64> {
    (ns != u64::MAX).then(|| ns as f64 / 1e3)
}

/// Every service of the run, as the recorder hears it.
///
/// A publisher's messages reach only the subscribers connected to it before it closes, and a
/// short lockstep run can start, finish and exit while the recorder is busy (its first
/// flush, a descheduled thread on a loaded machine). So the recorder opens its observation
/// subscriber last, once it has connected to every other publisher of the run: the adversary
/// starts the clock only when that subscriber exists (IPC.md, "The clock"), so nothing of the
/// run is sent before the recorder hears every sender.
struct Inboxes {
    bus: Bus,
    requests: Inbox<StateRequest>,
    states: Inbox<PlantState>,
    actions: Inbox<Action>,
    poses: Inbox<PlantPoses>,
    /// Opened by [`Inboxes::connect_senders`].
    observations: Option<Inbox<Observation>>,
}

impl Inboxes {
    fn join(session: &str) -> anyhow::Result<Inboxes> {
        let bus = Bus::join(session, Participant::Recorder)?;
        Ok(Inboxes {
            requests: bus.inbox::<Requests>()?,
            states: bus.inbox::<States>()?,
            actions: bus.inbox::<Actions>()?,
            poses: bus.inbox::<Poses>()?,
            observations: None,
            bus,
        })
    }

    /// The services still without a publisher (the adversary's requests, the plant's states
    /// and poses, the controller's actions).
    fn silent(&self) -> Vec<&'static str> {
        [
            (self.requests.writers(), Topic::Request),
            (self.states.writers(), Topic::PlantState),
            (self.actions.writers(), Topic::Action),
            (self.poses.writers(), Topic::Transforms),
        ]
        .into_iter()
        .filter(|(writers, _)| *writers == 0)
        .map(|(_, topic)| topic.as_str())
        .collect()
    }

    /// Once every sender has its publisher: connects to them all and opens the observation
    /// subscriber, which lets the adversary start. Whether that is done.
    fn connect_senders(&mut self) -> anyhow::Result<bool> {
        if self.observations.is_some() {
            return Ok(true);
        }
        if !self.silent().is_empty() {
            return Ok(false);
        }
        self.requests.connect()?;
        self.states.connect()?;
        self.actions.connect()?;
        self.poses.connect()?;
        // The adversary opened its observation publisher before its request publisher.
        let observations = self.bus.inbox::<Observations>()?;
        observations.connect()?;
        self.observations = Some(observations);
        Ok(true)
    }
}

/// What turns the run's messages into the recording's: the channels, the clock, the body
/// trails, and each request's planned instant until its state says when it happened.
struct Streams<'a> {
    spec: &'a RecordSpec,
    ch: Channels,
    clock: Clock,
    trails: scene::Trails,
    t0: u64,
    planned: BTreeMap<u64, u64>,
    /// When the last pose was written (monotonic ns), and the newest one held back since.
    last_pose_ns: Option<u64>,
    held_pose: Option<PlantPoses>,
}

impl Streams<'_> {
    /// Logs every message waiting in `inboxes`; whether there was any.
    fn drain(&mut self, inboxes: &Inboxes) -> anyhow::Result<bool> {
        let mut any = false;
        while let Some(r) = inboxes.requests.try_recv()? {
            any = true;
            self.request(&r);
        }
        while let Some(s) = inboxes.states.try_recv()? {
            any = true;
            self.state(&s)?;
        }
        if let Some(observations) = &inboxes.observations {
            while let Some(o) = observations.try_recv()? {
                any = true;
                if o.stop == 0 {
                    let (z, delta) = (o.perturbed()?.to_vec(), o.perturbation()?.to_vec());
                    let delta_inf_norm = delta.iter().fold(0.0f64, |m, d| m.max(d.abs()));
                    let message =
                        messages::Observation { seq: o.seq, z: Packed(z), delta: Packed(delta), delta_inf_norm };
                    self.clock.log(&self.ch.observation, &message);
                }
            }
        }
        while let Some(a) = inboxes.actions.try_recv()? {
            any = true;
            let compute_latency_us = a.sent_ns.saturating_sub(a.release_ns) as f64 / 1e3;
            let action = messages::Action { seq: a.seq, action: Packed(a.values()?.to_vec()), compute_latency_us };
            self.clock.log(&self.ch.action, &action);
        }
        while let Some(p) = inboxes.poses.try_recv()? {
            any = true;
            self.pose_at_display_rate(p)?;
        }
        Ok(any)
    }

    /// Writes a pose when a display period has passed since the last one, else holds it
    /// back (the newest held one is written at the end: the run's last pose).
    fn pose_at_display_rate(&mut self, p: PlantPoses) -> anyhow::Result<()> {
        let now = monotonic_ns();
        let period_ns = if self.spec.scene_hz > 0.0 { (1e9 / self.spec.scene_hz) as u64 } else { 0 };
        if self.last_pose_ns.is_none_or(|last| now.saturating_sub(last) >= period_ns) {
            self.last_pose_ns = Some(now);
            self.held_pose = None;
            self.poses(&p)
        } else {
            self.held_pose = Some(p);
            Ok(())
        }
    }

    /// The last pose held back, if any.
    fn flush_held_pose(&mut self) -> anyhow::Result<()> {
        match self.held_pose.take() {
            Some(p) => self.poses(&p),
            None => Ok(()),
        }
    }

    fn request(&mut self, r: &StateRequest) {
        if r.stop != 0 {
            return;
        }
        self.t0 = r.t0_ns;
        self.planned.insert(r.seq, r.planned_ns);
        let planned_time_s = (r.planned_ns.saturating_sub(self.t0)) as f64 * 1e-9;
        self.clock.log(&self.ch.request, &messages::StateRequest { seq: r.seq, gamma_s: r.gamma, planned_time_s });
    }

    /// The state, and the timing of the action it follows (planned against actual instant).
    fn state(&mut self, s: &PlantState) -> anyhow::Result<()> {
        let state = messages::PlantState {
            seq: s.seq,
            t_sim: s.t_sim,
            reward: s.reward,
            terminated: s.terminated != 0,
            deadline_miss: s.missed != 0,
            observation: Packed(s.observation()?.to_vec()),
            hop_latency_us: us(s.hop_ns),
            actuation_error_us: us(s.actuation_error_ns),
            publish_lateness_us: s.lateness_ns as f64 / 1e3,
        };
        self.clock.log(&self.ch.state, &state);
        if s.seq > 0 {
            let planned = self.planned.remove(&(s.seq - 1)).unwrap_or(0);
            let actual_instant_s = (s.actuation_error_ns != u64::MAX)
                .then(|| (planned + s.actuation_error_ns).saturating_sub(self.t0) as f64 * 1e-9);
            let planned_instant_s = planned.saturating_sub(self.t0) as f64 * 1e-9;
            self.clock.log(&self.ch.timing, &messages::Timing { seq: s.seq - 1, planned_instant_s, actual_instant_s });
        }
        Ok(())
    }

    /// Every body's frame, the ghost's beside it, and the trails when they grow.
    fn poses(&mut self, p: &PlantPoses) -> anyhow::Result<()> {
        let (spec, stamp) = (self.spec, self.clock.epoch_offset + monotonic_ns());
        let (positions, orientations) = p.body_poses()?;
        let transform = |frame: String, x: &[f64], q: &[f64]| FrameTransform {
            timestamp: Some(scene::timestamp(stamp)),
            parent_frame_id: "world".into(),
            child_frame_id: frame,
            translation: Some(Vector3 { x: x[0], y: x[1], z: x[2] }),
            rotation: Some(Quaternion { x: q[1], y: q[2], z: q[3], w: q[0] }),
        };
        let mut transforms: Vec<FrameTransform> = (1..p.bodies as usize)
            .map(|b| {
                let (x, q) = (&positions[3 * b..3 * b + 3], &orientations[4 * b..4 * b + 4]);
                transform(scene::frame_name(&spec.body_names, b), x, q)
            })
            .collect();
        // The ghost: where the offline episode had each body at this instant (it holds its
        // last pose once the real run goes on past it).
        if let Some((gx, gq)) = spec.predicted.get(p.seq as usize).or(spec.predicted.last()) {
            for b in 1..(p.bodies as usize).min(gx.len() / 3).min(gq.len() / 4) {
                let frame = scene::ghost_frame(&scene::frame_name(&spec.body_names, b));
                transforms.push(transform(frame, &gx[3 * b..3 * b + 3], &gq[4 * b..4 * b + 4]));
            }
        }
        self.clock.log(&self.ch.transforms, &FrameTransforms { transforms });
        if !self.trails.is_empty()
            && let Some(update) = self.trails.push(positions, stamp)
        {
            self.clock.log(&self.ch.scene, &update);
        }
        Ok(())
    }
}

/// Records until `stop` is set and the inboxes are drained.
/// Foxglove's live view on `addr`, announced on stderr.
fn serve_live(ctx: &Arc<Context>, addr: &str) -> anyhow::Result<LiveServer> {
    let server = LiveServer::start(ctx, addr)?;
    let host = crate::live::parse_addr(addr).map_err(anyhow::Error::msg)?.0;
    eprintln!("foxglove: serving ws://{host}:{} (in Foxglove: Open connection → Foxglove WebSocket)", server.port());
    Ok(server)
}

pub fn record(spec: RecordSpec, stop: Arc<AtomicBool>, ready: Arc<AtomicBool>) -> anyhow::Result<Counts> {
    let mut inboxes = Inboxes::join(&spec.session)?;
    let ctx = Context::new();
    let part = spec.path.as_ref().map(|p| p.with_extension("mcap.part"));
    let file = match &part {
        Some(part) => {
            let options = write_options(Some(McapCompression::Zstd));
            Some(ctx.mcap_writer_with_options(options).create(QueuedFile::new(File::create(part)?)?)?)
        }
        None => None,
    };
    let ch = Channels::new(&ctx);
    let mut live = spec.live.as_deref().map(|addr| serve_live(&ctx, addr)).transpose()?;
    // Subscribed, and serving if asked: the processes may start.
    ready.store(true, Ordering::SeqCst);
    let epoch_now = SystemTime::now().duration_since(UNIX_EPOCH)?.as_nanos() as u64;
    if let Some(file) = &file {
        file.write_metadata("zo.recording", BTreeMap::from([("format".to_string(), crate::FORMAT.to_string())]))?;
        file.write_metadata("zo.run", spec.metadata.clone())?;
    }
    let clock = Clock { counts: Counts::new(), last_log: 0, epoch_offset: epoch_now - monotonic_ns() };
    let trails = scene::Trails::new(&spec.visuals, &spec.body_names);
    let mut streams = Streams {
        spec: &spec,
        ch,
        clock,
        trails,
        t0: 0,
        planned: BTreeMap::new(),
        last_pose_ns: None,
        held_pose: None,
    };
    // The robot, once: every entity is frame-locked to a body frame the transforms move.
    let mut look = scene::scene_update(&spec.visuals, &spec.body_names, epoch_now);
    if !spec.predicted.is_empty() {
        look.entities.extend(scene::ghost_entities(&spec.visuals, &spec.body_names, epoch_now));
    }
    streams.clock.log(&streams.ch.scene, &look);
    // On disk at once: a run killed before its first second still leaves a file that names
    // its run and holds the robot (`zo recover` indexes it).
    if let Some(file) = &file {
        file.flush()?;
    }
    // A live client may connect at any time and streams do not replay: with a live view the
    // scene is sent again every second (to the file too: the sinks share their channels).
    let mut scene_sent = Instant::now();
    let mut last_flush = Instant::now();
    let (started, mut told_silent) = (Instant::now(), false);
    loop {
        let finishing = stop.load(Ordering::SeqCst);
        if !inboxes.connect_senders()? && !told_silent && started.elapsed() > SILENT_SENDERS_AFTER {
            // The built-in processes open their publishers within milliseconds; a user's
            // controller that opens its action publisher after its observation subscriber
            // breaks IPC.md's order, and the adversary's connect limit ends the run.
            told_silent = true;
            eprintln!(
                "recorder: still no publisher on {} after {:.0} s (a controller opens controller/action before \
                 its adversary/observation subscriber: schedules/IPC.md)",
                inboxes.silent().join(", "),
                SILENT_SENDERS_AFTER.as_secs_f64()
            );
        }
        let any = streams.drain(&inboxes)?;
        if last_flush.elapsed() > FLUSH_EVERY {
            if let Some(file) = &file {
                file.flush()?;
            }
            last_flush = Instant::now();
        }
        if live.is_some() && scene_sent.elapsed() > Duration::from_secs(1) {
            streams.clock.log(&streams.ch.scene, &look);
            scene_sent = Instant::now();
        }
        if finishing && !any {
            break;
        }
        if !any {
            std::thread::sleep(IDLE_SLEEP);
        }
    }
    streams.flush_held_pose()?;
    if let Some(server) = &mut live {
        server.stop();
    }
    let clock = streams.clock;
    if let (Some(file), Some(part), Some(path)) = (file, part, spec.path.as_ref()) {
        finish_file(file, &part, path, &spec, clock.last_log)?;
    }
    Ok(clock.counts)
}

/// Flushes the last chunk, attaches the schedule and the policy's hash, writes the summary
/// and renames the `.part` file into place.
fn finish_file(
    file: foxglove::McapWriterHandle<QueuedFile>,
    part: &std::path::Path,
    path: &std::path::Path,
    spec: &RecordSpec,
    log_time: u64,
) -> anyhow::Result<()> {
    // The SDK reports a failed message write only to its log: a last flush surfaces it.
    file.flush()?;
    // MCAP leaves attachments uncompressed, and a long run's schedule is as large as its
    // messages (4.8 MB of a 20 s, 1 kHz recording's 16.8): it goes in as a zstd frame.
    let schedule = zstd::bulk::compress(&spec.schedule_json, SCHEDULE_ZSTD_LEVEL)?;
    for (name, media_type, data) in [
        ("schedule.json.zst", "application/zstd", schedule),
        ("policy.sha256", "text/plain", spec.policy_sha256.clone().into_bytes()),
    ] {
        file.attach(&McapAttachment {
            log_time,
            create_time: log_time,
            name: name.into(),
            media_type: media_type.into(),
            data: std::borrow::Cow::Owned(data),
        })?;
    }
    // Every queued write on the disk before the file takes its name.
    file.close()?.close()?;
    std::fs::rename(part, path)?;
    Ok(())
}
