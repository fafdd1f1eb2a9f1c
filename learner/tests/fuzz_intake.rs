//! Fuzzing the multi-process learner's intake with proptest: arbitrary bytes read as
//! a batch, and well-formed batches with arbitrary field values mutated in, from
//! honest-looking senders on arbitrary slots. Whatever comes, nothing panics, the
//! intake allocates no more than a fixed bound however many batches arrive, and the
//! books stay exact: every batch is refused, stale or booked; every transition of a
//! booked batch is taken in or refused; and what the senders sent is exactly what was
//! taken in plus what was refused, lost in seq gaps, or in flight at a death.

use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::cell::Cell;
use std::path::PathBuf;

use clap::Parser;
use learner::checkpoint::RunProgress;
use learner::dqn::DqnLearner;
use learner::intake::Intake;
use learner::output::{CsvLog, METRICS_HEADER};
use link::validate::Rules;
use link::wire::{Plain, TransitionBatch, BATCH_FINAL, MAX_SEND_BATCH};
use proptest::prelude::*;
use rand::{rngs::StdRng, SeedableRng};
use shared::config::DqnConfig;
use shared::env::padded;
use shared::mlp::{Layout, Mlp};
use shared::transition::Transition;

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

/// The most the intake may allocate beyond its start, however much arrives: books of
/// at most 8 processes and one frame stack per slot, and metrics.csv's buffer.
const ALLOC_BOUND: isize = 256 * 1024;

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
) -> TransitionBatch {
    let mut b = TransitionBatch {
        actor,
        incarnation,
        seq,
        count,
        sent_total: sent_before + u64::from(count),
        ..Default::default()
    };
    let (mut e, mut s) = (episode, step);
    for t in b.items.iter_mut().take(count as usize) {
        let x = s as f32 * 0.001;
        let last = s == 9;
        *t = Transition {
            actor,
            episode: e,
            step: s,
            state: padded(&[x; 4]),
            next_state: padded(&[x + 0.001; 4]),
            reward: 1.0,
            epsilon: 0.1,
            action: (s % 2) as u8,
            terminated: u8::from(last),
            ..Default::default()
        };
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
    Header { field: u8, value: u64 },
    Item { index: usize, field: u8, bits: u32 },
    Raw(Vec<u8>),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => Just(Mutation::None),
        2 => (0u8..7, any::<u64>()).prop_map(|(field, value)| Mutation::Header { field, value }),
        3 => (0..MAX_SEND_BATCH, 0u8..9, any::<u32>()).prop_map(|(index, field, bits)| Mutation::Item { index, field, bits }),
        1 => prop::collection::vec(any::<u8>(), 0..std::mem::size_of::<TransitionBatch>() + 8).prop_map(Mutation::Raw),
    ]
}

fn apply(b: &mut TransitionBatch, m: &Mutation) {
    match m {
        Mutation::None => {}
        Mutation::Header { field, value } => match field {
            0 => b.protocol = *value as u32,
            1 => b.actor = *value as u32,
            2 => b.count = *value as u32,
            3 => b.flags = *value as u32,
            4 => b.seq = *value,
            5 => b.sent_total = *value,
            _ => b.incarnation = *value,
        },
        Mutation::Item { index, field, bits } => {
            let t = &mut b.items[*index];
            match field {
                0 => t.actor = *bits,
                1 => t.action = *bits as u8,
                2 => t.state[(*bits % 4) as usize] = f32::from_bits(*bits),
                3 => t.next_state[(*bits % 4) as usize] = f32::from_bits(*bits),
                4 => t.reward = f32::from_bits(*bits),
                5 => t.epsilon = f32::from_bits(*bits),
                6 => t.step = *bits,
                7 => t.episode = u64::from(*bits),
                _ => t.terminated = *bits as u8,
            }
        }
        Mutation::Raw(bytes) => {
            let mut full = vec![0u8; std::mem::size_of::<TransitionBatch>()];
            let n = bytes.len().min(full.len());
            full[..n].copy_from_slice(&bytes[..n]);
            *b = TransitionBatch::read_from(&full).expect("full size");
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

fn run(plan: &[(usize, u8, u32, bool, Mutation)]) {
    static RUNS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("zc-dqn-fuzz-intake-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let _scratch = Scratch(dir.clone());
    let cfg = Cli::parse_from(["x", "--batch", "8", "--buffer", "4096", "--learning-starts", "8"]).dqn;
    let net = Mlp::new(Layout::new(4 * FRAMES, &[8], 2).unwrap(), &mut StdRng::seed_from_u64(0));
    let mut learner = DqnLearner::new(&cfg, FRAMES, net, 1);
    let metrics = CsvLog::create(&dir.join("metrics.csv"), METRICS_HEADER).unwrap();
    // Quiet: the test harness's capture of stderr would grow across cases and be counted.
    let mut intake = Intake::new(SLOTS, 256, &[], Rules::CARTPOLE, metrics).quiet();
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
        let mut b = honest(s.slot as u32, s.incarnation, s.seq, s.sent, count, s.episode, s.step);
        if *last {
            b.flags = BATCH_FINAL;
        }
        apply(&mut b, m);
        let before = (intake.malformed_batches(), learner.transitions());
        let t = intake.ingest(s.slot, &b, &mut learner, 0.0);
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
            *s = Sender { incarnation: s.incarnation * 31 + 7, seq: 0, sent: 0, episode: 0, step: 0, ..*s };
        }
    }
    let grown = PEAK.with(Cell::get) - base;
    assert!(grown <= ALLOC_BOUND, "the intake allocated {grown} bytes for {} batches", plan.len());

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
}

fn plan() -> impl Strategy<Value = Vec<(usize, u8, u32, bool, Mutation)>> {
    prop::collection::vec((0usize..8, any::<u8>(), any::<u32>(), prop::bool::weighted(0.05), mutation()), 1..120)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 600, ..ProptestConfig::default() })]

    #[test]
    fn intake_never_panics_stays_bounded_and_books_exactly(p in plan()) {
        run(&p);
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
    run(&plan);
}
