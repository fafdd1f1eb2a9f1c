//! The maths of the update as small pure functions.

use shared::config::LossKind;
use shared::mlp::argmax;

/// TD target `r + discount·next_value`, or `r` when `discount` is 0 (terminal).
/// One step: `discount = γ`; n steps: `r` is the discounted reward sum, `discount = γ^n`.
pub fn td_target(reward: f32, discount: f32, next_value: f32) -> f32 {
    if discount == 0.0 {
        reward
    } else {
        reward + discount * next_value
    }
}

/// DQN's bootstrap value: `max_a Q_target(s', a)`.
pub fn dqn_next_value(q_next_target: &[f32]) -> f32 {
    q_next_target.iter().copied().fold(f32::NEG_INFINITY, f32::max)
}

/// Double DQN's bootstrap value: `Q_target(s', argmax_a Q_online(s', a))`.
pub fn double_q_next_value(q_next_online: &[f32], q_next_target: &[f32]) -> f32 {
    q_next_target[argmax(q_next_online)]
}

/// Loss of TD errors `delta = Q(s,a) − target` and its derivative with respect to
/// each `Q(s,a)`, written to `grad`. `batch` is the whole batch's size: the mean
/// losses divide by it, so slices of a batch can be computed apart and summed.
/// With `weights` (prioritized replay's importance weights) sample `i`'s loss and
/// gradient are multiplied by `weights[i]`.
pub fn loss_and_grad(kind: LossKind, delta: &[f32], weights: Option<&[f32]>, batch: usize, grad: &mut [f32]) -> f32 {
    let n = batch as f32;
    let mut loss = 0.0;
    for (i, (g, &d)) in grad.iter_mut().zip(delta).enumerate() {
        let before = loss;
        match kind {
            LossKind::SumSquares => {
                loss += d * d;
                *g = 2.0 * d;
            }
            LossKind::Mse => {
                loss += d * d / n;
                *g = 2.0 * d / n;
            }
            LossKind::Huber => {
                loss += if d.abs() < 1.0 { 0.5 * d * d } else { d.abs() - 0.5 } / n;
                *g = d.clamp(-1.0, 1.0) / n;
            }
        }
        if let Some(w) = weights.map(|w| w[i]) {
            loss = before + w * (loss - before);
            *g *= w;
        }
    }
    loss
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn td_target_hand_values() {
        assert_eq!(td_target(1.0, 0.99, 10.0), 1.0 + 0.99 * 10.0);
        assert_eq!(td_target(1.0, 0.0, 10.0), 1.0);
        assert_eq!(td_target(1.0, 0.0, f32::INFINITY), 1.0, "no bootstrap at all when terminal");
    }

    #[test]
    fn dqn_vs_double_q() {
        // Online prefers action 0, target values action 1 more.
        let online = [5.0, 1.0];
        let target = [2.0, 7.0];
        assert_eq!(dqn_next_value(&target), 7.0);
        assert_eq!(double_q_next_value(&online, &target), 2.0);
        // A full DDQN target by hand: 1 + 0.9·2 = 2.8.
        assert!((td_target(1.0, 0.9, double_q_next_value(&online, &target)) - 2.8).abs() < 1e-6);
    }

    #[test]
    fn losses_hand_values() {
        let delta = [0.5, -2.0];
        let mut g = [0.0; 2];
        assert_eq!(loss_and_grad(LossKind::SumSquares, &delta, None, 2, &mut g), 4.25);
        assert_eq!(g, [1.0, -4.0]);
        assert_eq!(loss_and_grad(LossKind::Mse, &delta, None, 2, &mut g), 2.125);
        assert_eq!(g, [0.5, -2.0]);
        // Huber: 0.5·0.25 = 0.125 and 2 − 0.5 = 1.5, mean 0.8125; grads 0.5/2, −1/2.
        assert_eq!(loss_and_grad(LossKind::Huber, &delta, None, 2, &mut g), 0.8125);
        assert_eq!(g, [0.25, -0.5]);
        // Importance weights scale each sample: 0.5·0.25 + 0.25·4 = 1.125.
        let w = [0.5, 0.25];
        assert_eq!(loss_and_grad(LossKind::SumSquares, &delta, Some(&w), 2, &mut g), 1.125);
        assert_eq!(g, [0.5, -1.0]);
        assert_eq!(loss_and_grad(LossKind::Huber, &delta, Some(&w), 2, &mut g), (0.125 * 0.5 + 1.5 * 0.25) / 2.0);
        assert_eq!(g, [0.125, -0.125]);
    }
}
