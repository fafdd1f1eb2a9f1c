//! What crosses process boundaries: `#[repr(C)]`, `ZeroCopySend`, fixed-size, no
//! pointers, each with a stable `type_name` so every process agrees on the type.
//!
//! | service (under `zcdqn/<run id>/`) | payload | direction |
//! |---|---|---|
//! | `transitions` | [`TransitionBatch`] | actors → learner |
//! | `weights` | `[f32]` with a [`WeightsHeader`] user header | learner → actors |
//! | `config` | [`WireConfig`] | learner → actors (history 1: late joiners get it) |
//! | `control` | [`Control`] | learner → actors (credits, stop, heartbeat) |
//!
//! plus the event services `transitions-ev` (actors wake the learner) and
//! `control-ev` (the learner wakes blocked actors).

use iceoryx2::prelude::ZeroCopySend;

use shared::mlp::Layout;
use shared::schedule::EpsilonSchedule;
use shared::transition::Transition;

/// Bumped on any change to these types; peers of another version are refused.
/// 3: transitions carry the actor's priority; the config carries the head, who
/// computes priorities, and γ.
/// 4: transitions carry their env (`Transition::env`, a stream is (actor, env)); the
/// config carries the envs per actor.
/// 5: observations are [`shared::env::Obs`] (8 floats, padded); the config names the
/// run's environment (`WireConfig::env`).
pub const PROTOCOL_VERSION: u32 = 5;
/// Most transitions in one batch sample (`--send-batch` is at most this).
pub const MAX_SEND_BATCH: usize = 64;
/// Most layer sizes (input, hidden…, output) a config can describe.
pub const MAX_LAYER_SIZES: usize = 16;
/// Most actors one learner serves.
pub const MAX_ACTORS: usize = 64;
/// [`TransitionBatch::flags`]: the actor's last batch (it is exiting).
pub const BATCH_FINAL: u32 = 1;

/// Up to [`MAX_SEND_BATCH`] transitions of one actor, written in place into shared memory.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransitionBatch {
    /// [`PROTOCOL_VERSION`] of the sender.
    pub protocol: u32,
    /// Sending actor's index.
    pub actor: u32,
    /// Valid entries in `items`.
    pub count: u32,
    /// Bit set of `BATCH_*` flags.
    pub flags: u32,
    /// Batch sequence number of this actor, from 0.
    pub seq: u64,
    /// Transitions this actor has sent including this batch.
    pub sent_total: u64,
    /// Random id of the sending actor process (nonzero), new for every start and
    /// every reconnect: `seq` and `sent_total` count from 0 within one incarnation,
    /// so a restarted actor's books never mix with its dead predecessor's.
    pub incarnation: u64,
    /// The transitions; only the first `count` are meaningful.
    pub items: [Transition; MAX_SEND_BATCH],
}

impl Default for TransitionBatch {
    fn default() -> Self {
        Self {
            protocol: PROTOCOL_VERSION,
            actor: 0,
            count: 0,
            flags: 0,
            seq: 0,
            sent_total: 0,
            incarnation: 0,
            items: [Transition::default(); MAX_SEND_BATCH],
        }
    }
}

impl TransitionBatch {
    /// The valid transitions, or `None` if `count` is beyond the payload (malformed).
    pub fn transitions(&self) -> Option<&[Transition]> {
        self.items.get(..self.count as usize)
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
    /// The run's environment: [`shared::env::EnvId::code`].
    pub env: u32,
    /// Always 0.
    pub _reserved: u32,
}

impl WireConfig {
    /// The run's environment, or `None` if the code is not one this build knows.
    pub fn env(&self) -> Option<shared::env::EnvId> {
        shared::env::EnvId::from_code(self.env)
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

const _: () = assert!(std::mem::size_of::<TransitionBatch>() == 40 + 104 * MAX_SEND_BATCH);
const _: () = assert!(std::mem::size_of::<WeightsHeader>() == 40);
const _: () = assert!(std::mem::size_of::<WireConfig>() == 168);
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

// SAFETY: `#[repr(C)]`, fixed-size, no pointers or handles: integer fields and an array of
// `Transition`, itself `#[repr(C)]` with integer/float fields only (sizes asserted above).
// Written by hand rather than derived because `Transition` lives in `shared`, which has no
// iceoryx2 dependency; the type name is the one the derive gave it before (protocol 2).
unsafe impl ZeroCopySend for TransitionBatch {
    unsafe fn type_name() -> &'static str {
        "zcdqn::TransitionBatch"
    }
}

// SAFETY: for all four: `#[repr(C)]`, integer/float fields only, sizes asserted above.
unsafe impl Plain for TransitionBatch {}
unsafe impl Plain for WeightsHeader {}
unsafe impl Plain for WireConfig {}
unsafe impl Plain for Control {}

/// Bytes of a batch's header (everything before `items`).
pub const BATCH_HEADER_BYTES: usize = std::mem::offset_of!(TransitionBatch, items);

impl TransitionBatch {
    /// The bytes that matter: the header and the first `count` transitions (`None` if
    /// `count` is beyond the payload).
    pub fn used_bytes(&self) -> Option<&[u8]> {
        let n = BATCH_HEADER_BYTES + std::mem::size_of_val(self.transitions()?);
        Some(&self.as_bytes()[..n])
    }

    /// A batch from [`Self::used_bytes`] (the transitions not sent are zero), or `None`
    /// if the bytes are not a header plus exactly `count` transitions.
    pub fn from_used_bytes(bytes: &[u8]) -> Option<Self> {
        let mut full = [0u8; std::mem::size_of::<TransitionBatch>()];
        full.get_mut(..bytes.len())?.copy_from_slice(bytes);
        let b = Self::read_from(&full)?;
        (b.used_bytes()?.len() == bytes.len()).then_some(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batch_count_beyond_payload_is_rejected() {
        let mut b = TransitionBatch { count: 3, ..Default::default() };
        assert_eq!(b.transitions().map(<[_]>::len), Some(3));
        b.count = MAX_SEND_BATCH as u32 + 1;
        assert!(b.transitions().is_none());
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
            _reserved: 0,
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

    #[test]
    fn batch_bytes_round_trip_trimmed_to_count() {
        let t = Transition { policy_version: 7, step: 3, reward: 1.0, action: 1, ..Default::default() };
        let mut b =
            TransitionBatch { count: 2, seq: 5, sent_total: 9, incarnation: 11, actor: 1, ..Default::default() };
        b.items[0] = t;
        b.items[1] = Transition { step: 4, ..t };
        let bytes = b.used_bytes().unwrap();
        assert_eq!(bytes.len(), BATCH_HEADER_BYTES + 2 * std::mem::size_of::<Transition>());
        let back = TransitionBatch::from_used_bytes(bytes).unwrap();
        assert_eq!(back.transitions(), b.transitions());
        assert_eq!((back.seq, back.sent_total, back.incarnation, back.actor), (5, 9, 11, 1));
        // A count that does not match the length, or a count beyond the payload, is refused.
        assert!(TransitionBatch::from_used_bytes(&bytes[..bytes.len() - 1]).is_none());
        let mut lying = bytes.to_vec();
        lying[8..12].copy_from_slice(&3u32.to_ne_bytes());
        assert!(TransitionBatch::from_used_bytes(&lying).is_none());
        lying[8..12].copy_from_slice(&1000u32.to_ne_bytes());
        assert!(TransitionBatch::from_used_bytes(&lying).is_none());
        let too_long = vec![0u8; std::mem::size_of::<TransitionBatch>() + 1];
        assert!(TransitionBatch::from_used_bytes(&too_long).is_none());
    }
}
