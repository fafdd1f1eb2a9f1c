//! # shared
//!
//! What every role uses: the maths and the environment, nothing about transport (that
//! is the `link` crate's):
//!
//! - [`env`]: the [`env::Env`] interface every role steps through, open to any crate's
//!   environment, with its run-time [`env::EnvSpec`] and [`env::EnvMaker`].
//! - [`envs`]: the registry of the environments this crate ports ([`envs::EnvId`],
//!   `--env`): [`cartpole::CartPole`], [`acrobot::Acrobot`] and
//!   [`mountain_car::MountainCar`], faithful ports of Gymnasium's CartPole-v1, Acrobot-v1
//!   and MountainCar-v0, whose internal state [`port::Port`] exposes for conformance.
//! - [`picture`]: how an env is drawn ([`picture::Picture`], for `learner record`).
//! - [`frames`]: [`frames::FrameStack`], the last `k` states as one observation.
//! - [`memory`]: what a configuration needs in memory, checked before allocating.
//! - [`mlp`]: [`mlp::Mlp`], a ReLU MLP on nalgebra whose parameters are one flat `f32`
//!   buffer, with a hand-written backward pass.
//! - [`conv`]: [`conv::Conv2d`], a 2-D convolution (channels last, valid padding, any
//!   stride) on the same matrix product (im2col), forward and backward.
//! - [`net`]: [`net::NetSpec`], a Q-network's layer stack as `--net` text
//!   (`conv16k3s1,fc128`, the `minatar` and `nature` presets), checked against the
//!   observation's shape.
//! - [`optim`]: [`optim::Optimizer`] (RMSprop, Adam) and gradient clamping.
//! - [`schedule`]: exploration schedules as pure functions.
//! - [`seeds`]: every random stream of a run, named in one place.
//! - [`transition`]: [`transition::Transition`], what an actor emits per step.
//! - [`sys`]: a machine-wide clock, process CPU time, signals, latency percentiles.
//! - [`config`]: [`config::TrainConfig`], the typed run configuration, one struct per
//!   concern (network, exploration, dqn, run), each in its own file.
//! - [`files`]: whole-file writes a crash cannot leave half done.
//! - [`hash`]: FNV-1a, behind layout fingerprints and checkpoint checksums.
//! - [`conformance`]: the reader and replayer of conformance fixtures, for every env.
//!
//! Data flow: an actor steps an `Env`, stacks frames, picks actions with its copy
//! of the `Mlp` and emits `Transition`s; the learner rebuilds the stacks, trains its
//! `Mlp` with an `Optimizer`, and hands the flat parameter buffer back to actors.
#![deny(missing_docs)]

pub mod acrobot;
pub mod cartpole;
pub mod config;
pub mod conformance;
pub mod conv;
pub mod env;
pub mod envs;
pub mod files;
pub mod frames;
pub mod hash;
pub mod memory;
pub mod mlp;
pub mod mountain_car;
pub mod net;
pub mod obs;
pub mod optim;
pub mod picture;
pub mod port;
pub mod schedule;
pub mod seeds;
pub mod sys;
pub mod transition;
