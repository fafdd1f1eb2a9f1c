//! What crosses process boundaries: `#[repr(C)]`, `ZeroCopySend`, fixed-size, no
//! pointers, each with a stable `type_name` so every process agrees on the type.
//!
//! | service (under `zcdqn/<run id>/`) | payload | direction |
//! |---|---|---|
//! | `transitions` | `[u64]` records with a [`BatchHeader`] user header ([`Batch`]) | actors → learner |
//! | `weights` | `[f32]` with a [`WeightsHeader`] user header | learner → actors |
//! | `config` | [`WireConfig`] | learner → actors (history 1: late joiners get it) |
//! | `control` | [`Control`] | learner → actors (credits, stop, heartbeat) |
//!
//! | `eval-requests` | `[f32]` parameters with an [`EvalRequest`] user header | learner → evaluator process |
//! | `eval-results` | [`EvalReturns`] | evaluator process → learner |
//!
//! plus the event services `transitions-ev` (actors wake the learner) and
//! `control-ev` (the learner wakes blocked actors).

use iceoryx2::prelude::ZeroCopySend;

use shared::mlp::Layout;
use shared::obs::{Dtype, ObsFormat, Shape};
use shared::schedule::EpsilonSchedule;
use shared::transition::{read_record, record_words, write_record, Transition, KIND_START, KIND_STEP};

/// Bumped on any change to these types; peers of another version are refused.
/// 3: transitions carry the actor's priority; the config carries the head, who
/// computes priorities, and γ.
/// 4: transitions carry their env (`Transition::env`, a stream is (actor, env)); the
/// config carries the envs per actor.
/// 5: observations padded to 8 floats; the config names the run's environment
/// (`WireConfig::env`).
/// 6: observations of the run's own size, unpadded: a batch is a [`BatchHeader`] and a
/// payload of records of `40 + 8·obs_dim` bytes; the config carries the env's spec
/// (observation size, actions, time limit, name).
/// 7: each observation crosses once: a record is a meta and the one observation a
/// step reached (an episode's first travels once, in a start record), of the run's
/// element type (`u8` images as bytes) and shape, which the header and the config
/// carry; a batch counts its records and its transitions apart.
pub const PROTOCOL_VERSION: u32 = 7;
/// Most transitions in one batch sample (`--send-batch` is at most this).
pub const MAX_SEND_BATCH: usize = shared::config::distributed::MAX_SEND_BATCH;
/// Most records in one batch sample: [`batch_records`] of the largest send batch.
pub const MAX_BATCH_RECORDS: usize = batch_records(MAX_SEND_BATCH);
/// Most layer sizes (input, hidden…, output) a config can describe.
pub const MAX_LAYER_SIZES: usize = 16;
/// Most actors one learner serves.
pub const MAX_ACTORS: usize = shared::config::distributed::MAX_ACTORS;
/// [`BatchHeader::flags`]: the actor's last batch (it is exiting).
pub const BATCH_FINAL: u32 = 1;

/// Records a batch sample of a run of `send_batch` holds: a record for each of its
/// transitions and one more, so that a start record (rare: a process's first step,
/// an episode after a truncation) seldom ends a batch early. An actor whose next
/// transition (with its start) does not fit sends the batch first, so a batch holds
/// at most `send_batch` transitions, fewer when starts took their room. (Room for a
/// start before every transition would double the sample, which is loaned zeroed.)
pub const fn batch_records(send_batch: usize) -> usize {
    send_batch + 1
}

/// Words of the payload of a batch sample of a run of `send_batch` whose
/// observations are of `format` ([`batch_records`] records).
pub fn batch_words(send_batch: usize, format: &ObsFormat) -> usize {
    batch_records(send_batch) * record_words(format.bytes())
}

/// The header of a batch of up to [`MAX_SEND_BATCH`] transitions of one actor: the
/// user header of a `transitions` sample, whose payload is the batch's records
/// (`[u64]`, [`shared::transition::record_words`] words each, written in place in
/// shared memory; see [`Batch`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("zcdqn::BatchHeader")]
pub struct BatchHeader {
    /// [`PROTOCOL_VERSION`] of the sender.
    pub protocol: u32,
    /// Sending actor's index.
    pub actor: u32,
    /// Valid records in the payload (a transition's start is a record of its own).
    pub count: u32,
    /// Bit set of `BATCH_*` flags.
    pub flags: u32,
    /// Batch sequence number of this actor, from 0.
    pub seq: u64,
    /// Transitions this actor has sent including this batch's.
    pub sent_total: u64,
    /// Random id of the sending actor process (nonzero), new for every start and
    /// every reconnect: `seq` and `sent_total` count from 0 within one incarnation,
    /// so a restarted actor's books never mix with its dead predecessor's.
    pub incarnation: u64,
    /// Transitions in the payload: its step records.
    pub transitions: u32,
    /// Element type of the observations ([`Dtype::code`]: the run's).
    pub obs_dtype: u32,
    /// Shape of the observations ([`Shape::to_wire`]: the run's).
    pub obs_shape: [u32; 3],
    /// Always 0.
    pub _pad: u32,
}

impl Default for BatchHeader {
    fn default() -> Self {
        Self {
            protocol: PROTOCOL_VERSION,
            actor: 0,
            count: 0,
            flags: 0,
            seq: 0,
            sent_total: 0,
            incarnation: 0,
            transitions: 0,
            obs_dtype: 0,
            obs_shape: [0; 3],
            _pad: 0,
        }
    }
}

impl BatchHeader {
    /// The observation format the header claims, if it is one within the limits.
    pub fn format(&self) -> Option<ObsFormat> {
        let f = ObsFormat { dtype: Dtype::from_code(self.obs_dtype)?, shape: Shape::from_wire(self.obs_shape)? };
        f.fits().then_some(f)
    }

    /// The header with the observation format `format`.
    pub fn with_format(self, format: &ObsFormat) -> Self {
        Self { obs_dtype: format.dtype.code(), obs_shape: format.shape.to_wire(), ..self }
    }
}

/// A batch as it lies in shared memory (or in an [`OwnedBatch`]): its header and its
/// payload of records, borrowed. Nothing in it is trusted: [`Batch::transitions`]
/// reads only what the payload holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Batch<'a> {
    /// The header.
    pub header: &'a BatchHeader,
    /// The records (at least `count` of them in a well-formed batch).
    pub records: &'a [u64],
}

/// The kind byte of record `r` ([`shared::transition::TransitionMeta::kind`]).
fn kind_of(r: &[u64]) -> u8 {
    // The meta's first two words are u64s, then actor (a u16) and kind: byte 18.
    bytemuck::cast_slice::<u64, u8>(&r[2..3])[2]
}

impl<'a> Batch<'a> {
    /// Words of the first `count` records at the header's format, or `None` if
    /// `count` is beyond [`MAX_BATCH_RECORDS`], the format is none, or the payload
    /// holds fewer records.
    pub fn used_words(&self) -> Option<&'a [u64]> {
        self.words_of(&self.header.format()?)
    }

    /// [`Self::used_words`] at `format` (the header's, as the caller knows).
    fn words_of(&self, format: &ObsFormat) -> Option<&'a [u64]> {
        let count = self.header.count as usize;
        if count > MAX_BATCH_RECORDS {
            return None;
        }
        self.records.get(..count * record_words(format.bytes()))
    }

    /// The transitions of the first `count` records, in place, each with the index of
    /// its step record: a step record with the start record before it, if there is
    /// one (a start record not followed by a step is skipped: [`Self::well_formed`]
    /// refuses it). `None` as [`Self::used_words`].
    pub fn transitions(&self) -> Option<impl Iterator<Item = (usize, Transition<'a>)> + 'a> {
        let format = self.header.format()?;
        self.transitions_of(&format)
    }

    /// [`Self::transitions`] of a batch whose header's format is `format` (checked by
    /// the caller: the run's), without working it out again.
    pub fn transitions_of(&self, format: &ObsFormat) -> Option<impl Iterator<Item = (usize, Transition<'a>)> + 'a> {
        let w = record_words(format.bytes());
        let words = self.words_of(format)?;
        let format = *format;
        let n = words.len() / w;
        let mut start = None;
        Some((0..n).filter_map(move |i| {
            let (meta, obs) = read_record(&words[i * w..(i + 1) * w], &format)?;
            match meta.kind {
                KIND_START => {
                    start = Some(obs);
                    None
                }
                KIND_STEP => Some((i, Transition { meta, start: start.take(), obs })),
                _ => {
                    start = None;
                    None
                }
            }
        }))
    }

    /// The transition whose step record is record `i`, with its start record (the one
    /// before it, if a start), in place; `None` past the records or if record `i` is
    /// no step.
    pub fn record(&self, i: usize) -> Option<Transition<'a>> {
        self.records_of(&self.header.format()?).get(i)
    }

    /// The records of a batch whose header's format is `format` (checked by the caller:
    /// the run's), to read transitions of by index ([`Records::get`]); none for a count
    /// past [`MAX_BATCH_RECORDS`] or a payload short of it, as [`Self::used_words`].
    pub fn records_of(&self, format: &ObsFormat) -> Records<'a> {
        let words = self.words_of(format).unwrap_or_default();
        Records { words, w: record_words(format.bytes()), format: *format }
    }

    /// Whether the records hold together: each is a step or a start, every start is
    /// followed by a step and names that step's stream and episode at step 0 (every
    /// other field 0: [`shared::transition::TransitionMeta::start`]), and the steps are
    /// `transitions` (`None`: the payload is not `count` whole records, as
    /// [`Self::used_words`]).
    pub fn well_formed(&self) -> Option<bool> {
        let format = self.header.format()?;
        let words = self.used_words()?;
        let w = record_words(format.bytes());
        let mut steps = 0u32;
        let mut start: Option<shared::transition::TransitionMeta> = None;
        for r in words.chunks_exact(w) {
            // The kind byte alone for a step after a step (the common case).
            let kind = kind_of(r);
            if kind == KIND_STEP && start.is_none() {
                steps += 1;
                continue;
            }
            let meta: shared::transition::TransitionMeta = bytemuck::pod_read_unaligned(bytemuck::cast_slice(&r[..5]));
            match (kind, start.take()) {
                (KIND_STEP, Some(s)) if s == meta.start() => steps += 1,
                (KIND_START, None) => start = Some(meta),
                _ => return Some(false),
            }
        }
        Some(start.is_none() && steps == self.header.transitions)
    }

    /// A copy that owns its records (the first `count` only).
    pub fn to_owned(&self) -> OwnedBatch {
        let records = self.used_words().unwrap_or_default().to_vec();
        OwnedBatch { header: *self.header, records }
    }

    /// The bytes that matter, in place: the header's, then those of the first `count`
    /// records (`None` as [`Self::used_words`]).
    pub fn used_parts(&self) -> Option<(&'a [u8], &'a [u8])> {
        let words = self.used_words()?;
        Some((self.header.as_bytes(), bytemuck::cast_slice(words)))
    }

    /// [`Self::used_parts`] as one buffer.
    pub fn used_bytes(&self) -> Option<Vec<u8>> {
        let (header, records) = self.used_parts()?;
        Some([header, records].concat())
    }
}

/// The records of a batch, of a format known to be its header's ([`Batch::records_of`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Records<'a> {
    words: &'a [u64],
    /// Words of one record.
    w: usize,
    format: ObsFormat,
}

impl<'a> Records<'a> {
    /// The transition whose step record is record `i`, with its start record (the one
    /// before it, if a start), in place; `None` past the records or if record `i` is
    /// no step.
    pub fn get(&self, i: usize) -> Option<Transition<'a>> {
        let w = self.w;
        let record = |j: usize| self.words.get(j * w..(j + 1) * w);
        let (meta, obs) = read_record(record(i)?, &self.format)?;
        if meta.kind != KIND_STEP {
            return None;
        }
        // Only the kind byte of the record before, unless it is a start.
        let start = i
            .checked_sub(1)
            .and_then(record)
            .filter(|r| kind_of(r) == KIND_START)
            .and_then(|r| read_record(r, &self.format))
            .map(|(_, o)| o);
        Some(Transition { meta, start, obs })
    }
}

/// A batch that owns its records: what a bridge carries, and what tests build.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OwnedBatch {
    /// The header.
    pub header: BatchHeader,
    /// The records.
    pub records: Vec<u64>,
}

impl OwnedBatch {
    /// An empty batch of observations of `format` under `header` (its counts and
    /// format are set here).
    pub fn new(header: BatchHeader, format: &ObsFormat) -> Self {
        let header = BatchHeader { count: 0, transitions: 0, ..header }.with_format(format);
        Self { header, records: Vec::new() }
    }

    /// Appends `t` as its records (its start's, then its step's) and counts them.
    ///
    /// # Panics
    /// If its observations are not of the batch's format.
    pub fn push(&mut self, t: &Transition<'_>) {
        let format = self.header.format().expect("a batch made by OwnedBatch::new has a format");
        let w = record_words(format.bytes());
        if let Some(start) = t.start {
            self.push_record(w, &t.meta.start(), start);
        }
        self.push_record(w, &t.meta, t.obs);
        self.header.transitions += 1;
    }

    fn push_record(&mut self, w: usize, meta: &shared::transition::TransitionMeta, obs: shared::obs::Obs<'_>) {
        let at = self.records.len();
        self.records.resize(at + w, 0);
        write_record(&mut self.records[at..], meta, obs);
        self.header.count += 1;
    }

    /// The batch, borrowed.
    pub fn view(&self) -> Batch<'_> {
        Batch { header: &self.header, records: &self.records }
    }

    /// A batch from [`Batch::used_bytes`], or `None` if the bytes are not a header
    /// plus exactly `count` records of its format.
    pub fn from_used_bytes(bytes: &[u8]) -> Option<Self> {
        let header = BatchHeader::read_from(bytes)?;
        let body = &bytes[BATCH_HEADER_BYTES..];
        let format = header.format()?;
        if header.count as usize > MAX_BATCH_RECORDS {
            return None;
        }
        let words = header.count as usize * record_words(format.bytes());
        if body.len() != 8 * words {
            return None;
        }
        let records = body.chunks_exact(8).map(|c| u64::from_ne_bytes(c.try_into().unwrap_or_default())).collect();
        Some(Self { header, records })
    }
}

/// User header of a weights sample; the payload is the flat parameter slice.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("zcdqn::WeightsHeader")]
pub struct WeightsHeader {
    /// [`PROTOCOL_VERSION`] of the learner.
    pub protocol: u32,
    /// Always 0.
    pub _pad: u32,
    /// Policy version: the learner's update count when published.
    pub version: u64,
    /// [`Layout::fingerprint`] of the network.
    pub fingerprint: u64,
    /// Number of floats in the payload.
    pub len: u64,
    /// CLOCK_MONOTONIC nanoseconds at publish (for latency measurements).
    pub publish_ns: u64,
}

/// Most episodes one external evaluation plays (`--eval-episodes` with `--evaluator process`).
pub const MAX_EVAL_EPISODES: usize = 256;

/// [`EvalRequest::id`] of the final evaluation (the periodic ones count from 0).
pub const FINAL_EVAL: u64 = u64::MAX;

/// User header of an evaluation request (learner → evaluator process); the payload is
/// the policy's flat parameters, so the evaluator plays exactly the weights asked for.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("zcdqn::EvalRequest")]
pub struct EvalRequest {
    /// [`PROTOCOL_VERSION`] of the learner.
    pub protocol: u32,
    /// Greedy episodes to play (1 to [`MAX_EVAL_EPISODES`]).
    pub episodes: u32,
    /// The evaluation's number over the run (its seed stream), or [`FINAL_EVAL`].
    pub id: u64,
    /// The weights' version (the learner's update count when it asked).
    pub version: u64,
    /// Env steps of the run when it asked (the evaluation's point on the curves).
    pub env_steps: u64,
    /// Seed of the episodes' resets (`Stream::Evaluation(id)` of the run seed).
    pub seed: u64,
    /// [`Layout::fingerprint`] of the network the parameters are for.
    pub fingerprint: u64,
    /// Random id of the learner process that asked (answers name it back).
    pub learner: u64,
}

/// An evaluator process's answer to an [`EvalRequest`]: one return per episode.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("zcdqn::EvalReturns")]
pub struct EvalReturns {
    /// [`PROTOCOL_VERSION`] of the evaluator.
    pub protocol: u32,
    /// Valid entries of `returns`.
    pub count: u32,
    /// The request's `id`.
    pub id: u64,
    /// The request's `learner`.
    pub learner: u64,
    /// The returns, episode by episode.
    pub returns: [f32; MAX_EVAL_EPISODES],
}

impl Default for EvalReturns {
    fn default() -> Self {
        Self { protocol: PROTOCOL_VERSION, count: 0, id: 0, learner: 0, returns: [0.0; MAX_EVAL_EPISODES] }
    }
}

impl EvalReturns {
    /// The valid returns, or `None` if `count` is beyond the array, or a return is not
    /// finite (an answer is untrusted input too).
    pub fn returns(&self) -> Option<&[f32]> {
        self.returns.get(..self.count as usize).filter(|r| r.iter().all(|v| v.is_finite()))
    }
}

/// ε schedule kinds in [`WireConfig::schedule_kind`].
pub mod schedule_kind {
    /// `eps[0]` constant.
    pub const CONSTANT: u32 = 0;
    /// `eps = [start, end, decay]`, exponential.
    pub const EXPONENTIAL: u32 = 1;
    /// `eps = [start, end, duration]`, linear.
    pub const LINEAR: u32 = 2;
    /// `eps = [base, alpha, _]`, Ape-X per-actor constant.
    pub const APEX: u32 = 3;
}

/// The run's configuration as the learner publishes it: everything an actor started
/// with only `--run-id` and `--index` needs.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("zcdqn::WireConfig")]
pub struct WireConfig {
    /// [`PROTOCOL_VERSION`] of the learner.
    pub protocol: u32,
    /// Stacked frames.
    pub frames: u32,
    /// Valid entries of `sizes`.
    pub num_sizes: u32,
    /// Actors the learner expects (Ape-X ε needs it).
    pub num_actors: u32,
    /// Layer sizes, input first.
    pub sizes: [u32; MAX_LAYER_SIZES],
    /// [`Layout::fingerprint`].
    pub fingerprint: u64,
    /// Run seed; actor `i` seeds its RNG from (seed, i).
    pub seed: u64,
    /// One of [`schedule_kind`].
    pub schedule_kind: u32,
    /// Transitions per batch sample.
    pub send_batch: u32,
    /// Schedule parameters (see [`schedule_kind`]).
    pub eps: [f64; 3],
    /// Transitions an actor may have sent beyond what the learner has taken in.
    pub window: u64,
    /// 1: the network has a dueling head ([`Layout::with_dueling`]); 0: a linear one.
    pub dueling: u32,
    /// 1: actors compute each transition's priority (`--per-init actor`); 0: they send 0.
    pub actor_priorities: u32,
    /// Discount γ (for the actors' priorities).
    pub gamma: f64,
    /// Environments each actor steps in lockstep (`--envs-per-actor`): its streams
    /// are (actor, 0) … (actor, envs − 1).
    pub envs: u32,
    /// Transitions one actor may have in flight beyond the learner's acknowledgement
    /// when a bridge on its host re-grants credit (`--link-window`; 0: the actor-host
    /// bridge passes the learner's credit on unchanged).
    pub link_window: u32,
    /// The run's environment: [`shared::envs::EnvId::code`] of a built-in one, or
    /// [`ENV_CUSTOM`] for an env known only by its spec (`--env-spec`).
    pub env: u32,
    /// Values in one observation ([`shared::env::EnvSpec::obs_dim`]).
    pub obs_dim: u32,
    /// The env's discrete actions.
    pub num_actions: u32,
    /// The env's time limit, in steps.
    pub time_limit: u32,
    /// The observations' element type ([`Dtype::code`]).
    pub obs_dtype: u32,
    /// The observations' shape ([`Shape::to_wire`]).
    pub obs_shape: [u32; 3],
    /// What a byte is divided by for the network ([`shared::env::EnvSpec::obs_high`]).
    pub obs_high: f32,
    /// Always 0.
    pub _pad: u32,
    /// The env's name, UTF-8, padded with zeros ([`shared::env::MAX_ENV_NAME`] bytes at most).
    pub env_name: [u8; shared::env::MAX_ENV_NAME],
}

/// [`WireConfig::env`] of an env that is in no registry (`learner train --env-spec`).
pub const ENV_CUSTOM: u32 = u32::MAX;

impl WireConfig {
    /// The run's built-in environment, or `None` if the code is not one this build
    /// knows (or the run's env is known only by its spec, [`ENV_CUSTOM`]).
    pub fn env(&self) -> Option<shared::envs::EnvId> {
        shared::envs::EnvId::from_code(self.env)
    }

    /// This config with its env fields from `spec` ([`Self::set_env`]).
    pub fn with_env(mut self, spec: &shared::env::EnvSpec, code: u32) -> Self {
        self.set_env(spec, code);
        self
    }

    /// Sets the env fields from `spec`, with wire code `code` ([`ENV_CUSTOM`] for an
    /// env of no registry). The name is cut at [`shared::env::MAX_ENV_NAME`] bytes
    /// (specs are validated to fit).
    pub fn set_env(&mut self, spec: &shared::env::EnvSpec, code: u32) {
        self.env = code;
        self.obs_dim = spec.obs_dim as u32;
        self.num_actions = spec.num_actions as u32;
        self.time_limit = spec.time_limit;
        self.obs_dtype = spec.obs_dtype.code();
        self.obs_shape = spec.obs_shape.to_wire();
        self.obs_high = spec.obs_high;
        self.env_name = [0; shared::env::MAX_ENV_NAME];
        let n = spec.name.len().min(shared::env::MAX_ENV_NAME);
        self.env_name[..n].copy_from_slice(&spec.name.as_bytes()[..n]);
    }

    /// The env's name (what is UTF-8 of it, up to the first zero).
    pub fn env_name(&self) -> String {
        let n = self.env_name.iter().position(|&b| b == 0).unwrap_or(self.env_name.len());
        String::from_utf8_lossy(&self.env_name[..n]).into_owned()
    }

    /// The run's observation format, if the config holds one within the limits.
    pub fn obs_format(&self) -> Option<ObsFormat> {
        let f = ObsFormat { dtype: Dtype::from_code(self.obs_dtype)?, shape: Shape::from_wire(self.obs_shape)? };
        (f.fits() && f.len() == self.obs_dim as usize).then_some(f)
    }

    /// Whether `spec` is the run's env: the first field that differs as (what, ours
    /// from `spec`, the run's), or `Ok`.
    pub fn check_env(&self, spec: &shared::env::EnvSpec) -> Result<(), (&'static str, String, String)> {
        let theirs = self.env_name();
        if spec.name != theirs {
            return Err(("env", spec.name.to_string(), theirs));
        }
        let ours = spec.obs_format();
        match self.obs_format() {
            Some(f) if f == ours => {}
            run => {
                let run = run.map_or_else(|| "none".to_string(), |f| f.to_string());
                return Err(("observations", format!("{ours} ({})", spec.name), format!("{run} ({theirs})")));
            }
        }
        if spec.obs_high.to_bits() != self.obs_high.to_bits() {
            return Err((
                "observation scale",
                format!("{} ({})", spec.obs_high, spec.name),
                format!("{} ({theirs})", self.obs_high),
            ));
        }
        let fields = [
            ("observation size", spec.obs_dim as u64, u64::from(self.obs_dim)),
            ("actions", spec.num_actions as u64, u64::from(self.num_actions)),
            ("time limit", u64::from(spec.time_limit), u64::from(self.time_limit)),
        ];
        match fields.into_iter().find(|(_, a, b)| a != b) {
            Some((what, a, b)) => Err((what, format!("{a} ({})", spec.name), format!("{b} ({theirs})"))),
            None => Ok(()),
        }
    }

    /// The layout, or `None` if the sizes are malformed.
    pub fn layout(&self) -> Option<Layout> {
        let n = self.num_sizes as usize;
        let sizes = self.sizes.get(..n)?.iter().map(|&s| s as usize).collect();
        let dueling = match self.dueling {
            0 => false,
            1 => true,
            _ => return None,
        };
        Layout::from_sizes(sizes).and_then(|l| l.with_dueling(dueling)).ok()
    }

    /// Actor `index`'s ε schedule.
    /// Ape-X ε counts every env of every actor as one of `num_actors · envs` streams:
    /// env `e` of actor `i` is stream `i · envs + e`.
    pub fn schedule_for(&self, index: u32) -> Option<EpsilonSchedule> {
        self.schedule_for_env(index, 0)
    }

    /// The ε schedule of env `env` of actor `index` (see [`Self::schedule_for`]).
    pub fn schedule_for_env(&self, index: u32, env: u32) -> Option<EpsilonSchedule> {
        let envs = self.envs.max(1);
        let stream = index as usize * envs as usize + env as usize;
        let [a, b, c] = self.eps;
        Some(match self.schedule_kind {
            schedule_kind::CONSTANT => EpsilonSchedule::Constant { epsilon: a },
            schedule_kind::EXPONENTIAL => EpsilonSchedule::Exponential { start: a, end: b, decay: c },
            schedule_kind::LINEAR => EpsilonSchedule::Linear { start: a, end: b, duration: c as u64 },
            schedule_kind::APEX => EpsilonSchedule::Constant {
                epsilon: shared::schedule::apex_epsilon(a, b, stream, self.num_actors as usize * envs as usize),
            },
            _ => return None,
        })
    }
}

/// Flow control from the learner, published whenever it changes and at least every
/// heartbeat period.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("zcdqn::Control")]
pub struct Control {
    /// [`PROTOCOL_VERSION`] of the learner.
    pub protocol: u32,
    /// 1: actors flush, send their final batch and exit.
    pub stop: u32,
    /// Random id of the learner process (nonzero). When it changes, another learner
    /// (a resumed one) has taken over the run: actors start over with it as new
    /// incarnations, since its books do not know theirs.
    pub learner: u64,
    /// Increases with every publish; actors that see it stall conclude the learner is gone.
    pub heartbeat: u64,
    /// Learner updates so far.
    pub updates: u64,
    /// Per actor: the highest `sent_total` the learner has taken in (credit returned).
    pub acked: [u64; MAX_ACTORS],
    /// Per actor: the incarnation `acked` belongs to (0: none yet). An actor whose
    /// incarnation is not here has had no credit returned yet.
    pub incarnation: [u64; MAX_ACTORS],
    /// Per actor index: env steps the run has taken in from it, over every
    /// incarnation and resumed part, so a restarted actor goes on with its ε schedule
    /// where its predecessor stopped.
    pub steps: [u64; MAX_ACTORS],
}

impl Default for Control {
    fn default() -> Self {
        Self {
            protocol: PROTOCOL_VERSION,
            stop: 0,
            learner: 0,
            heartbeat: 0,
            updates: 0,
            acked: [0; MAX_ACTORS],
            incarnation: [0; MAX_ACTORS],
            steps: [0; MAX_ACTORS],
        }
    }
}

const _: () = assert!(std::mem::size_of::<BatchHeader>() == 64);
const _: () = assert!(std::mem::size_of::<EvalRequest>() == 56);
const _: () = assert!(std::mem::size_of::<EvalReturns>() == 24 + 4 * MAX_EVAL_EPISODES);
const _: () = assert!(std::mem::size_of::<WeightsHeader>() == 40);
const _: () = assert!(std::mem::size_of::<WireConfig>() == 264);
const _: () = assert!(std::mem::size_of::<Control>() == 32 + 3 * 8 * MAX_ACTORS);

/// A wire type whose bytes can be sent as they are to another process of the same
/// byte order (a bridge carries them across hosts this way: no second schema).
///
/// # Safety
/// The type is `#[repr(C)]`, has no padding bytes (the size asserts above check that
/// the fields add up), and every bit pattern of its bytes is a valid value (only
/// integers, floats and arrays of them).
pub unsafe trait Plain: Copy + 'static {
    /// Its bytes as they lie in memory.
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: `Self` has no padding (trait contract), so all its bytes are initialized.
        unsafe { std::slice::from_raw_parts((self as *const Self).cast::<u8>(), std::mem::size_of::<Self>()) }
    }

    /// A value from the first `size_of::<Self>()` bytes of `bytes` (any alignment),
    /// or `None` if there are fewer.
    fn read_from(bytes: &[u8]) -> Option<Self> {
        let bytes = bytes.get(..std::mem::size_of::<Self>())?;
        // SAFETY: the length is checked above, `read_unaligned` needs no alignment, and
        // every bit pattern is a valid `Self` (trait contract).
        Some(unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<Self>()) })
    }
}

// SAFETY: for all four: `#[repr(C)]`, integer/float fields only, sizes asserted above.
unsafe impl Plain for BatchHeader {}
unsafe impl Plain for WeightsHeader {}
unsafe impl Plain for WireConfig {}
unsafe impl Plain for Control {}
// SAFETY: `#[repr(C)]`, two `u32` then six `u64` fields, no padding (size asserted above).
unsafe impl Plain for EvalRequest {}

/// Bytes of a batch's header.
pub const BATCH_HEADER_BYTES: usize = std::mem::size_of::<BatchHeader>();

#[cfg(test)]
mod tests {
    use super::*;
    use shared::obs::Obs;
    use shared::transition::TransitionMeta;

    fn cartpole() -> ObsFormat {
        ObsFormat::vector(4)
    }

    #[test]
    fn batch_count_beyond_payload_is_rejected() {
        let records = vec![0u64; MAX_BATCH_RECORDS * record_words(16) + 100];
        let mut header = BatchHeader { count: 3, ..Default::default() }.with_format(&cartpole());
        assert_eq!(Batch { header: &header, records: &records }.transitions().map(|t| t.count()), Some(3));
        header.count = MAX_BATCH_RECORDS as u32 + 1;
        assert!(Batch { header: &header, records: &records }.transitions().is_none());
        // A header with no format (a zero shape, an unknown type, too large) reads as none.
        for bad in [
            BatchHeader { obs_shape: [0, 0, 0], ..header },
            BatchHeader { obs_dtype: 7, ..header },
            BatchHeader { obs_shape: [65_537, 0, 0], ..header },
            BatchHeader { obs_shape: [4, 0, 2], ..header },
        ] {
            assert!(Batch { header: &bad, records: &records }.used_words().is_none(), "{bad:?}");
        }
    }

    #[test]
    fn config_round_trips_layout_and_apex() {
        let layout = Layout::new(8, &[32, 32], 2).unwrap();
        let mut sizes = [0u32; MAX_LAYER_SIZES];
        for (d, s) in sizes.iter_mut().zip(layout.sizes()) {
            *d = *s as u32;
        }
        let cfg = WireConfig {
            protocol: PROTOCOL_VERSION,
            frames: 2,
            num_sizes: 4,
            num_actors: 8,
            sizes,
            fingerprint: layout.fingerprint(),
            seed: 1,
            schedule_kind: schedule_kind::APEX,
            send_batch: 16,
            eps: [0.4, 7.0, 0.0],
            dueling: 0,
            actor_priorities: 0,
            gamma: 0.99,
            window: 64,
            envs: 1,
            link_window: 0,
            env: 0,
            obs_dim: 0,
            num_actions: 0,
            time_limit: 0,
            obs_dtype: 0,
            obs_shape: [0; 3],
            obs_high: 0.0,
            _pad: 0,
            env_name: [0; shared::env::MAX_ENV_NAME],
        };
        assert_eq!(cfg.layout(), Some(layout.clone()));
        assert_eq!(cfg.schedule_for(0), Some(EpsilonSchedule::Constant { epsilon: 0.4 }));
        let EpsilonSchedule::Constant { epsilon } = cfg.schedule_for(7).unwrap() else { panic!() };
        assert!((epsilon - 0.4f64.powi(8)).abs() < 1e-15);
        assert!(WireConfig { num_sizes: 17, ..cfg }.layout().is_none());
        assert!(WireConfig { dueling: 2, ..cfg }.layout().is_none());
        let dueling = WireConfig { dueling: 1, ..cfg }.layout().unwrap();
        assert!(dueling.is_dueling() && dueling.sizes() == layout.sizes());
        assert!(WireConfig { schedule_kind: 9, ..cfg }.schedule_for(0).is_none());
        // With 4 envs per actor, Ape-X ε spreads over the 32 streams: env 3 of actor 7 is the last.
        let four = WireConfig { envs: 4, ..cfg };
        let EpsilonSchedule::Constant { epsilon } = four.schedule_for_env(7, 3).unwrap() else { panic!() };
        assert!((epsilon - 0.4f64.powi(8)).abs() < 1e-15);
        assert_eq!(four.schedule_for(0), cfg.schedule_for(0));
        assert_eq!(WireConfig::read_from(cfg.as_bytes()), Some(cfg));
        assert_eq!(WireConfig::read_from(&cfg.as_bytes()[1..]), None);
    }

    /// A transition whose observation at `d` values of `dtype` counts up from `k`.
    fn obs_of(dtype: Dtype, d: usize, k: usize) -> shared::obs::ObsBuf {
        match dtype {
            Dtype::F32 => shared::obs::ObsBuf::F32((0..d).map(|i| (k * 1000 + i) as f32).collect()),
            Dtype::U8 => shared::obs::ObsBuf::U8((0..d).map(|i| ((k * 31 + i) % 256) as u8).collect()),
        }
    }

    /// Round trips of batches at every size class, `u8` images and `f32` vectors, with
    /// and without a start record: the bytes are the header and exactly the records
    /// (`40 + b` bytes each, `b` the observation's bytes in whole words), and lies about
    /// the count, the length or the format are refused.
    #[test]
    fn batch_bytes_round_trip_trimmed_to_count_at_every_size_class() {
        let formats = [
            ObsFormat::vector(1),
            ObsFormat::vector(4),
            ObsFormat::vector(256),
            ObsFormat::vector(65_536),
            ObsFormat { dtype: Dtype::U8, shape: Shape::Image { h: 1, w: 1, c: 1 } },
            ObsFormat { dtype: Dtype::U8, shape: Shape::Image { h: 10, w: 10, c: 4 } },
            ObsFormat { dtype: Dtype::U8, shape: Shape::Image { h: 84, w: 84, c: 1 } },
            ObsFormat { dtype: Dtype::U8, shape: Shape::Image { h: 210, w: 160, c: 3 } },
        ];
        for f in formats {
            let d = f.len();
            let meta = TransitionMeta { policy_version: 7, step: 0, reward: 1.0, action: 1, ..Default::default() };
            let header = BatchHeader { seq: 5, sent_total: 9, incarnation: 11, actor: 1, ..Default::default() };
            let mut b = OwnedBatch::new(header, &f);
            let (first, o0, o1) = (obs_of(f.dtype, d, 0), obs_of(f.dtype, d, 1), obs_of(f.dtype, d, 2));
            b.push(&Transition { meta, start: Some(first.view()), obs: o0.view() });
            b.push(&Transition { meta: TransitionMeta { step: 1, ..meta }, start: None, obs: o1.view() });
            assert_eq!((b.header.count, b.header.transitions), (3, 2));
            let bytes = b.view().used_bytes().unwrap();
            let record = 40 + f.bytes().div_ceil(8) * 8;
            assert_eq!(bytes.len(), BATCH_HEADER_BYTES + 3 * record, "no padding beyond a word at {f}");
            let back = OwnedBatch::from_used_bytes(&bytes).unwrap();
            assert_eq!(back, b);
            assert_eq!(back.view().well_formed(), Some(true));
            let got: Vec<_> = back.view().transitions().unwrap().map(|(i, t)| (i, t.step, t.start, t.obs)).collect();
            assert_eq!(got, [(1, 0, Some(first.view()), o0.view()), (2, 1, None, o1.view())], "{f}");
            assert_eq!(back.view().record(2).map(|t| t.obs), Some(o1.view()));
            assert_eq!(back.view().record(0), None, "record 0 is a start, not a step");
            // A count that does not match the length, or a count beyond the payload, is refused.
            assert!(OwnedBatch::from_used_bytes(&bytes[..bytes.len() - 1]).is_none());
            let mut lying = bytes.to_vec();
            lying[8..12].copy_from_slice(&4u32.to_ne_bytes());
            assert!(OwnedBatch::from_used_bytes(&lying).is_none());
            lying[8..12].copy_from_slice(&1000u32.to_ne_bytes());
            assert!(OwnedBatch::from_used_bytes(&lying).is_none());
            // A header that claims another format than the records have.
            let mut other = b.header;
            other.obs_shape[0] += 1;
            let lie = [other.as_bytes(), &bytes[BATCH_HEADER_BYTES..]].concat();
            // (The header's format is checked against the run's by validate::check_batch; here
            // only a claim that makes the records another size is caught.)
            let same_size = other.format().is_some_and(|l| record_words(l.bytes()) == record_words(f.bytes()));
            assert_eq!(OwnedBatch::from_used_bytes(&lie).is_some(), same_size, "{f}");
            // In place, a payload shorter than `count` records reads as malformed.
            let short = Batch { header: &b.header, records: &b.records[..b.records.len() - 1] };
            assert!(short.transitions().is_none());
            // A start record not followed by a step, or a step count that lies, is not well formed.
            let dangling = BatchHeader { count: 1, transitions: 0, ..b.header };
            assert_eq!(Batch { header: &dangling, records: &b.records }.well_formed(), Some(false));
            let miscounted = BatchHeader { transitions: 3, ..b.header };
            assert_eq!(Batch { header: &miscounted, records: &b.records }.well_formed(), Some(false));
        }
        let cartpole = OwnedBatch::new(BatchHeader::default(), &cartpole());
        assert_eq!(record_words(cartpole.header.format().unwrap().bytes()) * 8, 56, "a CartPole record is 56 bytes");
    }

    #[test]
    fn a_config_carries_the_envs_spec_and_names_what_differs() {
        let mut cfg = WireConfig::read_from(&[0; std::mem::size_of::<WireConfig>()]).unwrap();
        let acrobot = shared::acrobot::SPEC.clone();
        cfg.set_env(&acrobot, 1);
        assert_eq!((cfg.env_name(), cfg.obs_dim, cfg.num_actions, cfg.time_limit), ("Acrobot-v1".into(), 6, 3, 500));
        assert_eq!(cfg.check_env(&acrobot), Ok(()));
        let e = cfg.check_env(&shared::cartpole::SPEC).unwrap_err();
        assert_eq!(e, ("env", "CartPole-v1".into(), "Acrobot-v1".into()));
        let wider = shared::env::EnvSpec { obs_dim: 8, obs_shape: Shape::Vector(8), ..acrobot.clone() };
        let e = cfg.check_env(&wider).unwrap_err();
        assert_eq!(e, ("observations", "f32 [8] (Acrobot-v1)".into(), "f32 [6] (Acrobot-v1)".into()));
        // An image env: same values, another shape or type, is another env.
        let img = shared::env::EnvSpec {
            obs_dim: 6,
            obs_shape: Shape::Image { h: 1, w: 2, c: 3 },
            obs_dtype: Dtype::U8,
            obs_high: 255.0,
            ..acrobot.clone()
        };
        cfg.set_env(&img, ENV_CUSTOM);
        assert_eq!(cfg.obs_format(), Some(img.obs_format()));
        assert_eq!(cfg.check_env(&img), Ok(()));
        let e = cfg.check_env(&acrobot).unwrap_err();
        assert_eq!(e, ("observations", "f32 [6] (Acrobot-v1)".into(), "u8 [1, 2, 3] (Acrobot-v1)".into()));
        let flipped = shared::env::EnvSpec { obs_shape: Shape::Image { h: 2, w: 1, c: 3 }, ..img.clone() };
        assert_eq!(cfg.check_env(&flipped).unwrap_err().0, "observations");
        let rescaled = shared::env::EnvSpec { obs_high: 1.0, ..img };
        assert_eq!(cfg.check_env(&rescaled).unwrap_err().0, "observation scale");
        let _ = Obs::U8(&[]);
    }
}
