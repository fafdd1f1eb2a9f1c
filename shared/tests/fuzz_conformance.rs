//! Fuzzing the conformance reader with proptest: whatever a fixture line holds, the
//! reader returns a value or an error message, and the replayer takes any state
//! (NaN and infinities included) without panicking.

use proptest::prelude::*;
use shared::conformance::{parse_env_line, parse_line, replay, replay_env};
use shared::envs::EnvId;

/// JSON-ish lines: fragments of the real format glued at random, so the parser sees
/// near misses (wrong lengths, wrong types, numbers out of range) and not only noise.
fn jsonish() -> impl Strategy<Value = String> {
    let piece = prop_oneof![
        Just("{".to_string()),
        Just("}".to_string()),
        Just("\"state\":".to_string()),
        Just("\"actions\":".to_string()),
        Just("[".to_string()),
        Just("]".to_string()),
        Just(",".to_string()),
        Just("null".to_string()),
        Just("1e309".to_string()),
        Just("-0.0".to_string()),
        any::<i64>().prop_map(|v| v.to_string()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        "[a-z\"\\\\]{0,4}",
    ];
    prop::collection::vec(piece, 0..24).prop_map(|v| v.concat())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(line in any::<String>()) {
        let _ = parse_line(&line);
    }

    #[test]
    fn near_miss_json_is_parsed_or_refused_with_a_message(line in jsonish()) {
        match parse_line(&line) {
            Ok((state, actions)) => {
                prop_assert!(actions.iter().all(|&a| a < 2));
                let t = replay(state, &actions);
                prop_assert!(t.states.len() <= actions.len());
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn any_state_replays_without_panicking(
        state in prop::array::uniform4(prop_oneof![any::<f64>(), Just(f64::NAN), Just(f64::INFINITY), -5.0..5.0f64]),
        actions in prop::collection::vec(0u32..2, 0..600),
    ) {
        let t = replay(state, &actions);
        // One entry per step taken, at most 500 (truncation), stopping at the end.
        prop_assert!(t.states.len() <= actions.len().min(500));
        prop_assert_eq!(t.states.len(), t.rewards.len());
        let ends = t.terminated.iter().zip(&t.truncated).filter(|(a, b)| **a || **b).count();
        prop_assert!(ends <= 1);
    }

    /// Acrobot and MountainCar take any state too: non-finite or huge angles neither
    /// panic nor hang the angle wrap (Gymnasium's loop would never end on them).
    #[test]
    fn any_state_of_any_env_replays_without_panicking(
        env in prop_oneof![Just(EnvId::Acrobot), Just(EnvId::MountainCar)],
        state in prop::array::uniform4(prop_oneof![any::<f64>(), Just(f64::NAN), Just(f64::INFINITY), -30.0..30.0f64]),
        actions in prop::collection::vec(0u32..3, 0..600),
    ) {
        let state = &state[..env.state_names().len()];
        let t = replay_env(env, state, &actions);
        prop_assert!(t.states.len() <= actions.len().min(env.spec().time_limit as usize));
        prop_assert!(t.states.iter().all(|s| s.len() == state.len()));
        let ends = t.terminated.iter().zip(&t.truncated).filter(|(a, b)| **a || **b).count();
        prop_assert!(ends <= 1);
    }

    #[test]
    fn near_miss_json_of_any_env_is_parsed_or_refused(line in jsonish()) {
        for env in EnvId::ALL {
            match parse_env_line(env, &line) {
                Ok((state, actions)) => {
                    prop_assert_eq!(state.len(), env.state_names().len());
                    prop_assert!(actions.iter().all(|&a| (a as usize) < env.spec().num_actions));
                    replay_env(env, &state, &actions);
                }
                Err(e) => prop_assert!(!e.to_string().is_empty()),
            }
        }
    }
}
