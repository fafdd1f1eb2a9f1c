//! `learner record`: one greedy CartPole episode of a trained policy as an animated
//! GIF — track, cart, pole and a step counter — as the original study recorded
//! videos of its agent.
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
use shared::cartpole::CartPole;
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
    /// Cart position and pole angle at every step, the initial state first.
    pub states: Vec<[f64; 4]>,
    /// Return of the episode.
    pub ret: f32,
}

/// Plays one greedy episode of `policy` from the initial state drawn with `seed`.
pub fn play(policy: &Mlp, frames: usize, seed: u64) -> Recording {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut env = CartPole::new();
    let mut stack = FrameStack::new(frames);
    let mut ws = Workspace::default();
    stack.reset(&env.reset(&mut rng));
    let mut states = vec![env.state()];
    let mut ret = 0.0;
    // The loop leaves at the episode's end, so step cannot fail.
    while let Ok(s) = env.step(policy.argmax(stack.as_slice(), &mut ws) as u32) {
        ret += s.reward;
        states.push(env.state());
        if s.terminated || s.truncated {
            break;
        }
        stack.push(&s.obs);
    }
    Recording { states, ret }
}

const W: u32 = 480;
const H: u32 = 240;
/// Colours of the drawing; every pixel is mapped to the nearest.
const PALETTE: [[u8; 3]; 8] = [
    [255, 255, 255],
    [0, 0, 0],
    [128, 128, 128],
    [200, 200, 200],
    [202, 152, 101],
    [129, 132, 203],
    [60, 60, 60],
    [230, 230, 230],
];

fn nearest(rgb: &[u8]) -> u8 {
    let d = |p: &[u8; 3]| (0..3).map(|i| (i32::from(rgb[i]) - i32::from(p[i])).pow(2)).sum::<i32>();
    (0..PALETTE.len()).min_by_key(|&i| d(&PALETTE[i])).unwrap_or(0) as u8
}

/// Draws one frame (Gymnasium's CartPole rendering: 4.8 m of track across the image,
/// pole 1 m long) into `buf`, RGB, `W × H`.
fn draw_frame(buf: &mut [u8], state: [f64; 4], step: usize, total: usize) -> Result<(), String> {
    let root = BitMapBackend::with_buffer(buf, (W, H)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let scale = f64::from(W) / 4.8;
    let track_y = f64::from(H) * 0.7;
    let (x, theta) = (state[0], state[2]);
    let cart_x = x * scale + f64::from(W) / 2.0;
    let (cw, ch) = (50.0, 30.0);
    let px = |v: f64| v.round() as i32;
    let black = RGBColor(0, 0, 0);
    root.draw(&PathElement::new([(0, px(track_y)), (W as i32, px(track_y))], black)).map_err(|e| e.to_string())?;
    let cart = [(px(cart_x - cw / 2.0), px(track_y - ch / 2.0)), (px(cart_x + cw / 2.0), px(track_y + ch / 2.0))];
    root.draw(&Rectangle::new(cart, black.filled())).map_err(|e| e.to_string())?;
    // The pole: a thick line from the axle, `theta` from upright, clockwise positive.
    let len = scale;
    let axle = (cart_x, track_y - ch / 4.0);
    let tip = (axle.0 + len * theta.sin(), axle.1 - len * theta.cos());
    let pole = RGBColor(202, 152, 101);
    root.draw(&PathElement::new([(px(axle.0), px(axle.1)), (px(tip.0), px(tip.1))], pole.stroke_width(10)))
        .map_err(|e| e.to_string())?;
    root.draw(&Circle::new((px(axle.0), px(axle.1)), 5, RGBColor(129, 132, 203).filled()))
        .map_err(|e| e.to_string())?;
    let text = format!("step {step} / {total}");
    root.draw(&Text::new(text, (10, 10), ("sans-serif", 18).into_font().color(&RGBColor(60, 60, 60))))
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// Writes `rec` to `out` as a looping GIF, one frame every `every` steps, played in
/// real time (CartPole's step is 0.02 s).
pub fn write_gif(rec: &Recording, out: &Path, every: usize) -> Result<(), RecordError> {
    let err = |problem: String| RecordError::Write { path: out.to_owned(), problem };
    let _ = register_font("sans-serif", FontStyle::Normal, crate::plot::FONT);
    let tmp = out.with_extension("gif.tmp");
    let file = File::create(&tmp).map_err(|e| err(e.to_string()))?;
    let palette: Vec<u8> = PALETTE.iter().flatten().copied().collect();
    let mut enc =
        gif::Encoder::new(BufWriter::new(file), W as u16, H as u16, &palette).map_err(|e| err(e.to_string()))?;
    enc.set_repeat(gif::Repeat::Infinite).map_err(|e| err(e.to_string()))?;
    let every = every.max(1);
    let total = rec.states.len() - 1;
    let mut rgb = vec![0u8; (W * H * 3) as usize];
    let mut cache = std::collections::HashMap::new();
    for (step, state) in rec.states.iter().enumerate().step_by(every) {
        draw_frame(&mut rgb, *state, step, total).map_err(err)?;
        let indices: Vec<u8> =
            rgb.chunks_exact(3).map(|p| *cache.entry([p[0], p[1], p[2]]).or_insert_with(|| nearest(p))).collect();
        let mut frame = gif::Frame::from_indexed_pixels(W as u16, H as u16, indices, None);
        // Delay in 1/100 s: `every` steps of 0.02 s.
        frame.delay = (2 * every) as u16;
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
        let rec = play(&net, 1, 7);
        assert_eq!(rec.states.len(), rec.ret as usize + 1);
        assert_eq!(play(&net, 1, 7), rec, "same seed, same episode");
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
}
