//! Fuzzing the multi-process learner's intake with proptest: arbitrary bytes read as
//! a batch, and well-formed batches with arbitrary field values mutated in, from
//! honest-looking senders on arbitrary slots. Whatever comes, nothing panics, the
//! intake allocates no more than a fixed bound however many batches arrive, and the
//! books stay exact: every batch is refused, stale or booked; every transition of a
//! booked batch is taken in or refused; and what the senders sent is exactly what was
//! taken in plus what was refused, lost in seq gaps, or in flight at a death. Each
//! case runs at one observation size of 1, 4, 6, 128 or 256 floats, and senders may
//! claim another size than the records they write.

use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::cell::Cell;
use std::path::PathBuf;

use clap::Parser;
use learner::dqn::DqnLearner;
use learner::output::{CsvLog, METRICS_HEADER};
use learner::run::intake::Intake;
use learner::totals::RunProgress;
use link::validate::Rules;
use link::wire::{BatchHeader, OwnedBatch, Plain, BATCH_FINAL, BATCH_HEADER_BYTES, MAX_SEND_BATCH};
use proptest::prelude::*;
use rand::{rngs::StdRng, SeedableRng};
use shared::config::DqnConfig;
use shared::mlp::{Layout, Mlp};
use shared::transition::{Transition, TransitionMeta};

/// Counts this thread's live heap bytes and their peak (other test threads' allocations
/// are not counted).
struct Counting;

thread_local! {
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

fn track(delta: isize) {
    // `try_with`: allocations while the thread's locals are torn down are not counted.
    let _ = LIVE.try_with(|live| {
        let now = live.get() + delta;
        live.set(now);
        let _ = PEAK.try_with(|p| p.set(p.get().max(now)));
    });
}

// SAFETY: every call is forwarded to the system allocator unchanged; the counters are
// thread-local `Cell`s with const initialisers, which never allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: AllocLayout) -> *mut u8 {
        track(layout.size() as isize);
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: AllocLayout) {
        track(-(layout.size() as isize));
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: AllocLayout, new_size: usize) -> *mut u8 {
        track(new_size as isize - layout.size() as isize);
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    dqn: DqnConfig,
}

const SLOTS: usize = 6;
const FRAMES: usize = 4;

/// The observation sizes the cases run at.
const OBS_DIMS: [usize; 5] = [1, 4, 6, 128, 256];

/// The most the intake may allocate beyond its start at observation size `d`, however
/// much arrives: books of at most 8 processes, one frame stack and one last
/// observation per stream, the staging of one batch, and metrics.csv's buffer.
fn alloc_bound(d: usize) -> isize {
    let staging = 2 * MAX_SEND_BATCH * (40 + 8 * d);
    let streams = 16 * (SLOTS + 2) * 4 * (FRAMES + 2) * d;
    (256 * 1024 + staging + streams) as isize
}

struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A batch an honest actor of slot `actor` could have sent: process `incarnation`,
/// `seq`, transitions continuing from `(episode, step)`.
#[allow(clippy::too_many_arguments)]
fn honest(
    actor: u32,
    incarnation: u64,
    seq: u64,
    sent_before: u64,
    count: u32,
    episode: u64,
    step: u32,
    obs_dim: usize,
) -> OwnedBatch {
    let header =
        BatchHeader { actor, incarnation, seq, sent_total: sent_before + u64::from(count), ..Default::default() };
    let mut b = OwnedBatch::new(header, obs_dim);
    let (mut e, mut s) = (episode, step);
    for _ in 0..count {
        let x = s as f32 * 0.001;
        let last = s == 9;
        let meta = TransitionMeta {
            actor,
            episode: e,
            step: s,
            reward: 1.0,
            epsilon: 0.1,
            action: (s % 2) as u8,
            terminated: u8::from(last),
            ..Default::default()
        };
        // The next state is the next step's state exactly (x + 0.001 need not round to it).
        let next = (s + 1) as f32 * 0.001;
        b.push(&Transition { meta, state: &vec![x; obs_dim], next_state: &vec![next; obs_dim] });
        if last {
            (e, s) = (e + 1, 0);
        } else {
            s += 1;
        }
    }
    b
}

/// One change to an honest batch, of the kinds a broken or hostile sender makes.
#[derive(Debug, Clone)]
enum Mutation {
    None,
    Header {
        field: u8,
        value: u64,
    },
    Item {
        index: usize,
        field: u8,
        bits: u32,
    },
    /// The header claims observations of another size than the records have.
    ObsDim(u32),
    /// The payload loses (or gains) words at its end.
    Resize(i8),
    Raw(Vec<u8>),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => Just(Mutation::None),
        2 => (0u8..7, any::<u64>()).prop_map(|(field, value)| Mutation::Header { field, value }),
        3 => (0..MAX_SEND_BATCH, 0u8..9, any::<u32>()).prop_map(|(index, field, bits)| Mutation::Item { index, field, bits }),
        1 => prop_oneof![Just(0u32), 1u32..=300, any::<u32>()].prop_map(Mutation::ObsDim),
        1 => any::<i8>().prop_map(Mutation::Resize),
        1 => prop::collection::vec(any::<u8>(), 0..BATCH_HEADER_BYTES + 64 * 8).prop_map(Mutation::Raw),
    ]
}

fn apply(b: &mut OwnedBatch, m: &Mutation) {
    let h = &mut b.header;
    let d = h.obs_dim as usize;
    match m {
        Mutation::None => {}
        Mutation::Header { field, value } => match field {
            0 => h.protocol = *value as u32,
            1 => h.actor = *value as u32,
            2 => h.count = *value as u32,
            3 => h.flags = *value as u32,
            4 => h.seq = *value,
            5 => h.sent_total = *value,
            _ => h.incarnation = *value,
        },
        Mutation::Item { index, field, bits } => {
            // Field by field on the record's words: the meta's, then the observations'.
            let stride = shared::transition::record_words(d);
            let Some(r) = b.records.get_mut(index * stride..(index + 1) * stride) else { return };
            let words: &mut [u32] = bytemuck::cast_slice_mut(r);
            let at = match field {
                0 => 4,                             // actor
                1 => 8,                             // action and flags (the low byte is the action)
                2 => 10 + (*bits as usize % d),     // state
                3 => 10 + d + (*bits as usize % d), // next_state
                4 => 6,                             // reward
                5 => 7,                             // epsilon
                6 => 5,                             // step
                7 => 2,                             // episode
                _ => 8,                             // flags: terminated in the second byte
            };
            words[at] = if *field == 8 { (words[at] & 0xffff_00ff) | ((*bits & 0xff) << 8) } else { *bits };
        }
        Mutation::ObsDim(claimed) => h.obs_dim = *claimed,
        Mutation::Resize(k) => {
            let len = (b.records.len() as isize + isize::from(*k)).max(0) as usize;
            b.records.resize(len, 0x3f80_0000_3f80_0000);
        }
        Mutation::Raw(bytes) => {
            let mut full = vec![0u8; BATCH_HEADER_BYTES];
            let n = bytes.len().min(BATCH_HEADER_BYTES);
            full[..n].copy_from_slice(&bytes[..n]);
            b.header = BatchHeader::read_from(&full).expect("header size");
            let rest = bytes.get(BATCH_HEADER_BYTES..).unwrap_or_default();
            b.records = rest.chunks_exact(8).map(|c| u64::from_ne_bytes(c.try_into().unwrap())).collect();
        }
    }
}

/// A sender: a slot, a process id, and where its honest stream stands.
#[derive(Debug, Clone, Copy)]
struct Sender {
    slot: usize,
    incarnation: u64,
    seq: u64,
    sent: u64,
    episode: u64,
    step: u32,
}

/// Plays `plan` into a fresh intake at observation size `obs_dim`, checks the bounds
/// and the books, and returns (batches refused, batches booked, transitions taken in).
fn run(obs_dim: usize, plan: &[(usize, u8, u32, bool, Mutation)]) -> (u64, u64, u64) {
    static RUNS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("zc-dqn-fuzz-intake-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let _scratch = Scratch(dir.clone());
    let cfg = Cli::parse_from(["x", "--batch", "8", "--buffer", "4096", "--learning-starts", "8"]).dqn;
    let net = Mlp::new(Layout::new(obs_dim * FRAMES, &[8], 2).unwrap(), &mut StdRng::seed_from_u64(0));
    let mut learner = DqnLearner::new(&cfg, FRAMES, net, 1);
    let metrics = CsvLog::create(&dir.join("metrics.csv"), METRICS_HEADER).unwrap();
    // Quiet: the test harness's capture of stderr would grow across cases and be counted.
    let rules = Rules { obs_dim, ..Rules::CARTPOLE };
    let mut intake = Intake::new(SLOTS, 256, &[], rules, metrics).quiet();
    let mut senders: Vec<Sender> = (0..8)
        .map(|k| Sender { slot: k % (SLOTS + 2), incarnation: 100 + k as u64, seq: 0, sent: 0, episode: 0, step: 0 })
        .collect();

    let base = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(base));
    let (mut refused, mut booked, mut taken) = (0u64, 0u64, 0u64);
    for (who, count, skip, last, m) in plan {
        let n = senders.len();
        let s = &mut senders[who % n];
        let count = u32::from(*count) % (MAX_SEND_BATCH as u32 + 1);
        // A seq gap now and then: `skip` batches of 3 transitions never arrive.
        let skip = u64::from(*skip % 4 == 0) * u64::from(*skip % 3);
        s.seq += skip;
        s.sent += 3 * skip;
        let mut b = honest(s.slot as u32, s.incarnation, s.seq, s.sent, count, s.episode, s.step, obs_dim);
        if *last {
            b.header.flags = BATCH_FINAL;
        }
        apply(&mut b, m);
        let before = (intake.malformed_batches(), learner.transitions());
        let t = intake.ingest(s.slot, b.view(), &mut learner, 0.0);
        taken += t.transitions;
        assert_eq!(learner.transitions() - before.1, t.transitions, "taken in = observed");
        if t.booked {
            booked += 1;
        } else if intake.malformed_batches() > before.0 {
            refused += 1;
        }
        // The honest stream moves on as the sender would (its next batch follows this one).
        s.seq += 1;
        s.sent += u64::from(count);
        for _ in 0..count {
            if s.step == 9 {
                (s.episode, s.step) = (s.episode + 1, 0);
            } else {
                s.step += 1;
            }
        }
        if *last {
            // A new process takes the slot over.
            *s = Sender {
                incarnation: s.incarnation.wrapping_mul(31).wrapping_add(7),
                seq: 0,
                sent: 0,
                episode: 0,
                step: 0,
                ..*s
            };
        }
    }
    let grown = PEAK.with(Cell::get) - base;
    assert!(grown <= alloc_bound(obs_dim), "the intake allocated {grown} bytes for {} batches", plan.len());

    assert!(refused + booked <= plan.len() as u64);
    assert_eq!(intake.malformed_batches(), refused, "every refused batch counted once");
    let p = intake.progress(&RunProgress::default(), true);
    assert_eq!(p.transitions_received, taken);
    // sent = received + refused + lost in gaps + in flight at deaths, exactly.
    let dropped = p.transitions_sent - p.transitions_received;
    assert_eq!(
        dropped,
        intake.malformed_transitions() + intake.transitions_lost() + p.faults.transitions_dropped_by_death,
        "{p:?}"
    );
    assert!(learner.skipped() <= taken);
    (refused, booked, taken)
}

fn plan() -> impl Strategy<Value = Vec<(usize, u8, u32, bool, Mutation)>> {
    prop::collection::vec((0usize..8, any::<u8>(), any::<u32>(), prop::bool::weighted(0.05), mutation()), 1..120)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 600, ..ProptestConfig::default() })]

    #[test]
    fn intake_never_panics_stays_bounded_and_books_exactly(d in prop::sample::select(OBS_DIMS.to_vec()), p in plan()) {
        let _ = run(d, &p);
    }
}

/// At every size class, honest batches go through unchanged (every transition taken
/// in), and batches that claim another observation size than the run's, or whose
/// records are of another size than they claim, are refused whole.
#[test]
fn every_observation_size_is_taken_in_and_a_size_lie_is_refused() {
    for d in OBS_DIMS {
        // Sender 0 (slot 0) sends 20 batches of 16 in order (skip 1: no gap).
        let honest_plan: Vec<_> = (0..20).map(|_| (0usize, 16u8, 1u32, false, Mutation::None)).collect();
        assert_eq!(run(d, &honest_plan), (0, 20, 320), "obs_dim {d}");
        let lies: Vec<_> = [d as u32 + 1, d as u32 - 1, 4, 6]
            .into_iter()
            .filter(|&c| c != d as u32)
            .map(|c| (0usize, 8u8, 1u32, false, Mutation::ObsDim(c)))
            .collect();
        assert_eq!(run(d, &lies), (lies.len() as u64, 0, 0), "obs_dim {d}");
        // A payload a word short of its records, or a word long: no whole number of records.
        let ragged = [(0usize, 8u8, 1u32, false, Mutation::Resize(-1)), (1, 8, 1, false, Mutation::Resize(1))];
        assert_eq!(run(d, &ragged), (2, 0, 0), "obs_dim {d}");
    }
}

/// Ten thousand batches from processes that keep replacing each other on one slot
/// (each a new incarnation, some after a seq gap, some refused) allocate no more than
/// a hundred: the books are bounded, and the totals of the folded ones stay exact.
#[test]
fn endless_new_processes_do_not_grow_the_books() {
    let plan: Vec<_> = (0..10_000u32)
        .map(|k| {
            let m = if k % 7 == 3 { Mutation::Item { index: 0, field: 1, bits: 9 } } else { Mutation::None };
            (0usize, 2u8, if k % 5 == 0 { 4 } else { 1 }, k % 3 == 2, m)
        })
        .collect();
    let _ = run(4, &plan);
}
