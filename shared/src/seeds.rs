//! Every random stream of a run, named in one place.
//!
//! A run has one `--seed`; each component draws from its own stream of it, so that
//! adding an actor or an evaluation never shifts another component's draws, and no two
//! components ever share a stream. [`Stream`] lists them with their ids; [`seed_for`]
//! turns (run seed, stream) into the seed of that component's RNG with [`derive_seed`]
//! (SplitMix64 of `seed ⊕ id·φ`, a bijection of the id for a given run seed, so
//! distinct ids give distinct seeds).
//!
//! | stream | id | who draws from it |
//! |---|---|---|
//! | [`Stream::LearnerInit`] | 0 | the online network's initial weights |
//! | [`Stream::Actor`]`(i)` | 1 + i | actor `i`: resets and ε draws |
//! | [`Stream::Evaluation`]`(k)` | 2³² + k | the `k`-th periodic greedy evaluation |
//! | [`Stream::FinalEvaluation`] | 2³³ − 1 | the evaluation at the end of a run |
//! | [`Stream::ReplaySampling`] | 2³³ | the learner's minibatch draws |
//! | [`Stream::ActorEnv`]`(i, e)` | 3·2³² + 256·i + e | env `e` ≥ 1 of actor `i` (`actor --envs M`; env 0 is [`Stream::Actor`]`(i)`) |

/// A named random stream of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    /// The online network's initial weights (the actors' first policy too).
    LearnerInit,
    /// Replay sampling in the learner.
    ReplaySampling,
    /// Actor `i`'s environment resets and ε-greedy draws (`i` < 2³² − 1).
    Actor(u32),
    /// Env `e` of actor `i` (`actor --envs M`, `e` < 256): its resets and ε-greedy
    /// draws. Env 0 is [`Stream::Actor`]`(i)`, so an actor with one env draws as before.
    ActorEnv(u32, u8),
    /// The `k`-th periodic greedy evaluation of the run (`k` < 2³² − 1).
    Evaluation(u64),
    /// The greedy evaluation of the delivered policy at the end.
    FinalEvaluation,
}

const EVALUATIONS: u64 = 1 << 32;

impl Stream {
    /// The stream's id (see the module table); distinct for distinct streams within
    /// the documented ranges.
    pub const fn id(self) -> u64 {
        match self {
            Stream::LearnerInit => 0,
            Stream::Actor(i) => 1 + i as u64,
            Stream::Evaluation(k) => EVALUATIONS + k,
            Stream::FinalEvaluation => EVALUATIONS + (EVALUATIONS - 1),
            Stream::ReplaySampling => 2 * EVALUATIONS,
            Stream::ActorEnv(i, 0) => 1 + i as u64,
            Stream::ActorEnv(i, e) => 3 * EVALUATIONS + ((i as u64) << 8) + e as u64,
        }
    }
}

/// The seed of `stream` in a run seeded with `run_seed`.
pub fn seed_for(run_seed: u64, stream: Stream) -> u64 {
    derive_seed(run_seed, stream.id())
}

/// Derives a seed from `seed` and a stream number (SplitMix64 of `seed ⊕ stream·φ`):
/// for a fixed `seed`, distinct streams give distinct seeds.
pub fn derive_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    /// With 64 actors (the most a learner serves), every stream of a run has its own
    /// seed: learner init, replay sampling, each actor, a thousand evaluations and the
    /// final one. (Replay sampling once shared actor 6's seed.)
    #[test]
    fn every_stream_of_a_64_actor_run_is_distinct() {
        for run_seed in [0, 1, 7, u64::MAX] {
            let mut streams = vec![Stream::LearnerInit, Stream::ReplaySampling, Stream::FinalEvaluation];
            streams.extend((0..64).map(Stream::Actor));
            streams.extend((0..1000).map(Stream::Evaluation));
            // Every env of 64 actors with 256 envs each (env 0 is the actor's own stream).
            streams.extend((0..64).flat_map(|i| (1..=255).map(move |e| Stream::ActorEnv(i, e))));
            let seeds: HashSet<u64> = streams.iter().map(|&s| seed_for(run_seed, s)).collect();
            assert_eq!(seeds.len(), streams.len(), "run seed {run_seed}");
        }
    }

    #[test]
    fn seeds_differ_per_stream_and_run() {
        assert_ne!(derive_seed(1, 0), derive_seed(1, 1));
        assert_ne!(derive_seed(1, 0), derive_seed(2, 0));
        // The ids of the streams that existed before the table keep their values, so
        // actors, network init and evaluations draw what they always drew.
        assert_eq!(Stream::Actor(0).id(), 1);
        assert_eq!(Stream::Evaluation(3).id(), (1 << 32) + 3);
        assert_eq!(Stream::FinalEvaluation.id(), (1 << 32) + u64::from(u32::MAX));
        assert_eq!(Stream::ActorEnv(5, 0), Stream::ActorEnv(5, 0));
        assert_eq!(Stream::ActorEnv(5, 0).id(), Stream::Actor(5).id());
    }
}
