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
use shared::env::EnvMaker;
use shared::frames::FrameStack;
use shared::mlp::{Mlp, Workspace};
use shared::picture::{Picture, Shape};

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
    /// The env hands out no pictures.
    #[error("{0} has no drawing (its Env::picture is None), so it cannot be recorded")]
    NotDrawn(String),
}

/// The recorded episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The env's name.
    pub env: String,
    /// The env's picture at every step, the initial state first.
    pub pictures: Vec<Picture>,
    /// Return of the episode.
    pub ret: f32,
}

/// Plays one greedy episode of `policy` in an env of `env` from the initial state
/// drawn with `seed`, drawing every state.
pub fn play(policy: &Mlp, env: &EnvMaker, frames: usize, seed: u64) -> Result<Recording, RecordError> {
    let mut rng = StdRng::seed_from_u64(seed);
    let name = env.spec().name.to_string();
    let mut e = env.make();
    let mut stack = FrameStack::new(frames, env.spec().obs_dim);
    let mut ws = Workspace::default();
    stack.reset(e.reset(&mut rng));
    let picture = |e: &dyn shared::env::Env| e.picture().ok_or_else(|| RecordError::NotDrawn(name.clone()));
    let mut pictures = vec![picture(e.as_ref())?];
    let mut ret = 0.0;
    // The loop leaves at the episode's end, so step cannot fail.
    while let Ok(s) = e.step(policy.argmax(stack.as_slice(), &mut ws) as u32) {
        ret += s.reward;
        pictures.push(picture(e.as_ref())?);
        if s.terminated || s.truncated {
            break;
        }
        stack.push(e.obs());
    }
    Ok(Recording { env: name, pictures, ret })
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

fn px((x, y): (f64, f64)) -> (i32, i32) {
    (x.round() as i32, y.round() as i32)
}

fn color([r, g, b]: [u8; 3]) -> RGBColor {
    RGBColor(r, g, b)
}

/// Draws `picture` into `buf` (RGB, its size) with a step counter under `name`.
fn draw_frame(
    buf: &mut [u8],
    name: &str,
    picture: &Picture,
    step: usize,
    total: usize,
) -> Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>> {
    let root = BitMapBackend::with_buffer(buf, picture.size).into_drawing_area();
    root.fill(&WHITE)?;
    for shape in &picture.shapes {
        match shape {
            Shape::Line { points, color: c, width } => {
                let points: Vec<_> = points.iter().copied().map(px).collect();
                root.draw(&PathElement::new(points, color(*c).stroke_width(*width)))
            }
            Shape::Rect { corners: [a, b], color: c } => {
                root.draw(&Rectangle::new([px(*a), px(*b)], color(*c).filled()))
            }
            Shape::Circle { center, radius, color: c } => {
                root.draw(&Circle::new(px(*center), *radius as i32, color(*c).filled()))
            }
            Shape::Polygon { points, color: c } => {
                root.draw(&Polygon::new(points.iter().copied().map(px).collect::<Vec<_>>(), color(*c).filled()))
            }
        }?;
    }
    let text = format!("{name} step {step} / {total}");
    root.draw(&Text::new(text, (10, 10), ("sans-serif", 18).into_font().color(&RGBColor(60, 60, 60))))?;
    root.present()
}

/// Writes `rec` to `out` as a looping GIF, one frame every `every` steps, played in
/// real time (CartPole's step is 0.02 s, Acrobot's 0.2 s, MountainCar's a 30th).
pub fn write_gif(rec: &Recording, out: &Path, every: usize) -> Result<(), RecordError> {
    let err = |problem: String| RecordError::Write { path: out.to_owned(), problem };
    let _ = register_font("sans-serif", FontStyle::Normal, crate::plot::FONT);
    let tmp = out.with_extension("gif.tmp");
    let file = File::create(&tmp).map_err(|e| err(e.to_string()))?;
    let palette: Vec<u8> = PALETTE.iter().flatten().copied().collect();
    let Some(first) = rec.pictures.first() else { return Err(err("an episode of no pictures".into())) };
    let (w, h) = first.size;
    let mut enc =
        gif::Encoder::new(BufWriter::new(file), w as u16, h as u16, &palette).map_err(|e| err(e.to_string()))?;
    enc.set_repeat(gif::Repeat::Infinite).map_err(|e| err(e.to_string()))?;
    let every = every.max(1);
    let total = rec.pictures.len() - 1;
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    let mut cache = std::collections::HashMap::new();
    for (step, picture) in rec.pictures.iter().enumerate().step_by(every) {
        if picture.size != (w, h) {
            return Err(err(format!("step {step} is drawn at {:?}, the episode at {:?}", picture.size, (w, h))));
        }
        draw_frame(&mut rgb, &rec.env, picture, step, total).map_err(|e| err(e.to_string()))?;
        let indices: Vec<u8> =
            rgb.chunks_exact(3).map(|p| *cache.entry([p[0], p[1], p[2]]).or_insert_with(|| nearest(p))).collect();
        let mut frame = gif::Frame::from_indexed_pixels(w as u16, h as u16, indices, None);
        // Delay in 1/100 s: `every` steps.
        frame.delay = (100.0 * picture.step_seconds * every as f64).round().clamp(1.0, 65535.0) as u16;
        enc.write_frame(&frame).map_err(|e| err(e.to_string()))?;
    }
    drop(enc);
    std::fs::rename(&tmp, out).map_err(|e| err(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::envs::EnvId;
    use shared::mlp::Layout;

    #[test]
    fn an_episode_is_recorded_to_a_gif_with_one_frame_per_drawn_step() {
        let net = Mlp::new(Layout::new(4, &[8], 2).unwrap(), &mut StdRng::seed_from_u64(3));
        let cartpole = EnvId::CartPole.maker();
        let rec = play(&net, &cartpole, 1, 7).unwrap();
        assert_eq!(rec.pictures.len(), rec.ret as usize + 1);
        assert_eq!(play(&net, &cartpole, 1, 7).unwrap(), rec, "same seed, same episode");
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
        assert_eq!(n, rec.pictures.len().div_ceil(2));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Each env is drawn as its own picture: the pixels of one frame differ between
    /// envs, and within an env between two different states (the drawing moves).
    #[test]
    fn each_env_is_drawn_recognisably() {
        let mut frames = Vec::new();
        for env in EnvId::ALL {
            let mut e = env.make_port();
            e.reset_with_seed(1);
            let here = e.picture().unwrap();
            let (w, h) = here.size;
            let mut a = vec![0u8; (w * h * 3) as usize];
            let mut b = a.clone();
            draw_frame(&mut a, &env.to_string(), &here, 0, 10).unwrap();
            let moved: Vec<f64> = e.state().iter().map(|v| v + 0.3).collect();
            e.set_state(&moved);
            draw_frame(&mut b, &env.to_string(), &e.picture().unwrap(), 1, 10).unwrap();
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
        let rec = play(&net, &EnvId::Acrobot.maker(), 1, 2).unwrap();
        assert!(rec.pictures.iter().all(|p| p.size == (360, 360)) && rec.ret <= 0.0);
        assert_eq!(frames, [(480, 240), (360, 360), (480, 320)]);
    }
}
