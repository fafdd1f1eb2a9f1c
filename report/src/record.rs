//! `learner record`: one greedy episode of a trained policy as an animated GIF, drawn
//! as Gymnasium draws the env (CartPole's track, cart and pole; Acrobot's two links and
//! the line above; MountainCar's hill, car and flag) with a step counter, as the
//! original study recorded videos of its agent.
//!
//! Frames are drawn with plotters into an RGB buffer and encoded with the `gif`
//! crate on a fixed palette (the drawing has a handful of colours; anti-aliased edges
//! map to the nearest one), so no image library is needed.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use rand::rngs::StdRng;
use rand::SeedableRng;
use shared::env::EnvId;
use shared::frames::FrameStack;
use shared::mlp::{Mlp, Workspace};

/// Errors while recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The output could not be written.
    #[error("cannot write {path}: {problem}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        problem: String,
    },
}

/// The recorded episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The env it was played in.
    pub env: EnvId,
    /// The env's internal state at every step, the initial state first.
    pub states: Vec<Vec<f64>>,
    /// Return of the episode.
    pub ret: f32,
}

/// Plays one greedy episode of `policy` in `env` from the initial state drawn with `seed`.
pub fn play(policy: &Mlp, env: EnvId, frames: usize, seed: u64) -> Recording {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut e = env.make();
    let mut stack = FrameStack::new(frames, env.spec().obs_dim);
    let mut ws = Workspace::default();
    stack.reset(&e.reset(&mut rng));
    let mut states = vec![e.state().to_vec()];
    let mut ret = 0.0;
    // The loop leaves at the episode's end, so step cannot fail.
    while let Ok(s) = e.step(policy.argmax(stack.as_slice(), &mut ws) as u32) {
        ret += s.reward;
        states.push(e.state().to_vec());
        if s.terminated || s.truncated {
            break;
        }
        stack.push(&s.obs);
    }
    Recording { env, states, ret }
}

/// Image size of an env's drawing.
fn size(env: EnvId) -> (u32, u32) {
    match env {
        EnvId::CartPole => (480, 240),
        EnvId::Acrobot => (360, 360),
        EnvId::MountainCar => (480, 320),
    }
}

/// Seconds of one step (Gymnasium's `tau`, `dt`, and MountainCar's 30 frames a second).
fn step_seconds(env: EnvId) -> f64 {
    match env {
        EnvId::CartPole => 0.02,
        EnvId::Acrobot => 0.2,
        EnvId::MountainCar => 1.0 / 30.0,
    }
}

/// Colours of the drawing (Gymnasium's); every pixel is mapped to the nearest.
const PALETTE: [[u8; 3]; 16] = [
    [255, 255, 255],
    [0, 0, 0],
    [128, 128, 128],
    [200, 200, 200],
    [202, 152, 101],
    [129, 132, 203],
    [60, 60, 60],
    [230, 230, 230],
    [0, 204, 204],
    [204, 204, 0],
    [100, 180, 180],
    [180, 180, 100],
    [150, 150, 150],
    [50, 50, 50],
    [240, 240, 240],
    [255, 255, 255],
];

fn nearest(rgb: &[u8]) -> u8 {
    let d = |p: &[u8; 3]| (0..3).map(|i| (i32::from(rgb[i]) - i32::from(p[i])).pow(2)).sum::<i32>();
    (0..PALETTE.len()).min_by_key(|&i| d(&PALETTE[i])).unwrap_or(0) as u8
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Draws one frame of `env` in `state` into `buf` (RGB, [`size`]) with a step counter.
fn draw_frame(buf: &mut [u8], env: EnvId, state: &[f64], step: usize, total: usize) -> Result<(), String> {
    let (w, h) = size(env);
    let root = BitMapBackend::with_buffer(buf, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    match env {
        EnvId::CartPole => draw_cartpole(&root, (w, h), state),
        EnvId::Acrobot => draw_acrobot(&root, (w, h), state),
        EnvId::MountainCar => draw_mountain_car(&root, (w, h), state),
    }
    .map_err(|e| e.to_string())?;
    let text = format!("{} step {step} / {total}", env.spec().name);
    root.draw(&Text::new(text, (10, 10), ("sans-serif", 18).into_font().color(&RGBColor(60, 60, 60))))
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

type DrawResult = Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

fn px(v: f64) -> i32 {
    v.round() as i32
}

/// Gymnasium's CartPole rendering: 4.8 m of track across the image, pole 1 m long.
fn draw_cartpole(root: &Area<'_>, (w, h): (u32, u32), state: &[f64]) -> DrawResult {
    let scale = f64::from(w) / 4.8;
    let track_y = f64::from(h) * 0.7;
    let (x, theta) = (state[0], state[2]);
    let cart_x = x * scale + f64::from(w) / 2.0;
    let (cw, ch) = (50.0, 30.0);
    let black = RGBColor(0, 0, 0);
    root.draw(&PathElement::new([(0, px(track_y)), (w as i32, px(track_y))], black))?;
    let cart = [(px(cart_x - cw / 2.0), px(track_y - ch / 2.0)), (px(cart_x + cw / 2.0), px(track_y + ch / 2.0))];
    root.draw(&Rectangle::new(cart, black.filled()))?;
    // The pole: a thick line from the axle, `theta` from upright, clockwise positive.
    let len = scale;
    let axle = (cart_x, track_y - ch / 4.0);
    let tip = (axle.0 + len * theta.sin(), axle.1 - len * theta.cos());
    let pole = RGBColor(202, 152, 101);
    root.draw(&PathElement::new([(px(axle.0), px(axle.1)), (px(tip.0), px(tip.1))], pole.stroke_width(10)))?;
    root.draw(&Circle::new((px(axle.0), px(axle.1)), 5, RGBColor(129, 132, 203).filled()))
}

/// Gymnasium's Acrobot rendering: the pivot in the middle, 2.2 m to each edge, the two
/// links (teal) hanging down at θ = 0 with their joints (yellow), and the line the tip
/// must rise above, one link length over the pivot.
fn draw_acrobot(root: &Area<'_>, (w, h): (u32, u32), state: &[f64]) -> DrawResult {
    let (t1, t2) = (state[0], state[1]);
    let scale = f64::from(w.min(h)) / (2.0 * 2.2);
    let (cx, cy) = (f64::from(w) / 2.0, f64::from(h) / 2.0);
    // Physical (x right, y up) to pixels (y down).
    let at = |x: f64, y: f64| (px(cx + x * scale), px(cy - y * scale));
    let black = RGBColor(0, 0, 0);
    root.draw(&PathElement::new([at(-2.2, 1.0), at(2.2, 1.0)], black))?;
    let p1 = (t1.sin(), -t1.cos());
    let p2 = (p1.0 + (t1 + t2).sin(), p1.1 - (t1 + t2).cos());
    let link = RGBColor(0, 204, 204);
    for (a, b) in [((0.0, 0.0), p1), (p1, p2)] {
        root.draw(&PathElement::new([at(a.0, a.1), at(b.0, b.1)], link.stroke_width((0.2 * scale) as u32)))?;
    }
    for j in [(0.0, 0.0), p1] {
        root.draw(&Circle::new(at(j.0, j.1), (0.1 * scale) as i32, RGBColor(204, 204, 0).filled()))?;
    }
    Ok(())
}

/// Gymnasium's MountainCar rendering: the hill `sin(3x)·0.45 + 0.55` over
/// `[−1.2, 0.6]`, the car tilted with the slope, and the flag at the goal (0.5).
fn draw_mountain_car(root: &Area<'_>, (w, h): (u32, u32), state: &[f64]) -> DrawResult {
    use shared::mountain_car::{GOAL_POSITION, MAX_POSITION, MIN_POSITION};
    let scale = f64::from(w) / (MAX_POSITION - MIN_POSITION);
    let height = |x: f64| (3.0 * x).sin() * 0.45 + 0.55;
    // The hill top (height 1) 48 px below the frame leaves room for the flag.
    let base = f64::from(h) - 6.0;
    let at = |x: f64, y: f64| (px((x - MIN_POSITION) * scale), px(base - y * scale));
    let black = RGBColor(0, 0, 0);
    let hill: Vec<_> = (0..=100).map(|i| MIN_POSITION + (MAX_POSITION - MIN_POSITION) * f64::from(i) / 100.0).collect();
    root.draw(&PathElement::new(hill.iter().map(|&x| at(x, height(x))).collect::<Vec<_>>(), black.stroke_width(2)))?;
    // The flag.
    let (fx, fy) = at(GOAL_POSITION, height(GOAL_POSITION));
    root.draw(&PathElement::new([(fx, fy), (fx, fy - 40)], black))?;
    root.draw(&Polygon::new(vec![(fx, fy - 40), (fx, fy - 30), (fx + 20, fy - 35)], RGBColor(204, 204, 0).filled()))?;
    // The car: a body 40 × 16 px lifted off the hill by its wheels, turned by the slope.
    let pos = state[0];
    let angle = (3.0 * pos).cos();
    let (x0, y0) = ((pos - MIN_POSITION) * scale, base - height(pos) * scale);
    let turn = |dx: f64, dy: f64| {
        let (c, s) = (angle.cos(), angle.sin());
        (px(x0 + dx * c - dy * s), px(y0 - (dx * s + dy * c)))
    };
    let body = vec![turn(-20.0, 6.0), turn(20.0, 6.0), turn(20.0, 22.0), turn(-20.0, 22.0)];
    root.draw(&Polygon::new(body, black.filled()))?;
    for dx in [-12.0, 12.0] {
        root.draw(&Circle::new(turn(dx, 5.0), 5, RGBColor(128, 128, 128).filled()))?;
    }
    Ok(())
}

/// Writes `rec` to `out` as a looping GIF, one frame every `every` steps, played in
/// real time (CartPole's step is 0.02 s, Acrobot's 0.2 s, MountainCar's a 30th).
pub fn write_gif(rec: &Recording, out: &Path, every: usize) -> Result<(), RecordError> {
    let err = |problem: String| RecordError::Write { path: out.to_owned(), problem };
    let _ = register_font("sans-serif", FontStyle::Normal, crate::plot::FONT);
    let tmp = out.with_extension("gif.tmp");
    let file = File::create(&tmp).map_err(|e| err(e.to_string()))?;
    let palette: Vec<u8> = PALETTE.iter().flatten().copied().collect();
    let (w, h) = size(rec.env);
    let mut enc =
        gif::Encoder::new(BufWriter::new(file), w as u16, h as u16, &palette).map_err(|e| err(e.to_string()))?;
    enc.set_repeat(gif::Repeat::Infinite).map_err(|e| err(e.to_string()))?;
    let every = every.max(1);
    let total = rec.states.len() - 1;
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    let mut cache = std::collections::HashMap::new();
    for (step, state) in rec.states.iter().enumerate().step_by(every) {
        draw_frame(&mut rgb, rec.env, state, step, total).map_err(err)?;
        let indices: Vec<u8> =
            rgb.chunks_exact(3).map(|p| *cache.entry([p[0], p[1], p[2]]).or_insert_with(|| nearest(p))).collect();
        let mut frame = gif::Frame::from_indexed_pixels(w as u16, h as u16, indices, None);
        // Delay in 1/100 s: `every` steps.
        frame.delay = (100.0 * step_seconds(rec.env) * every as f64).round().clamp(1.0, 65535.0) as u16;
        enc.write_frame(&frame).map_err(|e| err(e.to_string()))?;
    }
    drop(enc);
    std::fs::rename(&tmp, out).map_err(|e| err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::mlp::Layout;

    #[test]
    fn an_episode_is_recorded_to_a_gif_with_one_frame_per_drawn_step() {
        let net = Mlp::new(Layout::new(4, &[8], 2).unwrap(), &mut StdRng::seed_from_u64(3));
        let rec = play(&net, EnvId::CartPole, 1, 7);
        assert_eq!(rec.states.len(), rec.ret as usize + 1);
        assert_eq!(play(&net, EnvId::CartPole, 1, 7), rec, "same seed, same episode");
        let dir = std::env::temp_dir().join(format!("zc-dqn-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("episode.gif");
        write_gif(&rec, &out, 2).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        assert!(bytes.starts_with(b"GIF89a"));
        let mut dec = gif::DecodeOptions::new().read_info(bytes.as_slice()).unwrap();
        let mut n = 0;
        while dec.read_next_frame().unwrap().is_some() {
            n += 1;
        }
        assert_eq!(n, rec.states.len().div_ceil(2));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Each env is drawn as its own picture: the pixels of one frame differ between
    /// envs, and within an env between two different states (the drawing moves).
    #[test]
    fn each_env_is_drawn_recognisably() {
        let mut frames = Vec::new();
        for env in EnvId::ALL {
            let (w, h) = size(env);
            let mut a = vec![0u8; (w * h * 3) as usize];
            let mut b = a.clone();
            let mut e = env.make();
            e.reset_with_seed(1);
            draw_frame(&mut a, env, e.state(), 0, 10).unwrap();
            let moved: Vec<f64> = e.state().iter().map(|v| v + 0.3).collect();
            draw_frame(&mut b, env, &moved, 1, 10).unwrap();
            let differ = a.chunks(3).zip(b.chunks(3)).filter(|(p, q)| p != q).count();
            assert!(differ > 200, "{env}: {differ} pixels change when the state moves");
            // Gymnasium's colours: Acrobot's teal links, MountainCar's yellow flag.
            let has = |rgb: [u8; 3]| a.chunks(3).any(|p| p == rgb);
            match env {
                EnvId::CartPole => assert!(has([202, 152, 101])),
                EnvId::Acrobot => assert!(has([0, 204, 204]) && has([204, 204, 0])),
                EnvId::MountainCar => assert!(has([204, 204, 0]) && !has([0, 204, 204])),
            }
            frames.push((w, h));
        }
        let net = Mlp::new(Layout::new(6, &[8], 3).unwrap(), &mut StdRng::seed_from_u64(3));
        let rec = play(&net, EnvId::Acrobot, 1, 2);
        assert!(rec.states.iter().all(|s| s.len() == 4) && rec.ret <= 0.0);
        assert_eq!(frames.len(), 3);
    }
}
