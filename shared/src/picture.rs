//! How an env is drawn: a [`Picture`] of simple filled shapes and lines in pixel
//! coordinates (x right, y down), which an env hands out for its current state
//! ([`crate::env::Env::picture`]). `learner record` rasterizes the pictures of an
//! episode into a GIF; the env alone knows what it looks like.

/// An RGB colour.
pub type Rgb = [u8; 3];

/// A point in pixels.
pub type Point = (f64, f64);

/// One thing drawn.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A polyline `width` pixels wide.
    Line {
        /// Its points, in order.
        points: Vec<Point>,
        /// Its colour.
        color: Rgb,
        /// Its width in pixels.
        width: u32,
    },
    /// A filled axis-aligned rectangle between two corners.
    Rect {
        /// Two opposite corners.
        corners: [Point; 2],
        /// Its colour.
        color: Rgb,
    },
    /// A filled circle.
    Circle {
        /// Its centre.
        center: Point,
        /// Its radius in whole pixels.
        radius: u32,
        /// Its colour.
        color: Rgb,
    },
    /// A filled polygon.
    Polygon {
        /// Its corners, in order.
        points: Vec<Point>,
        /// Its colour.
        color: Rgb,
    },
}

/// One frame of an env: its size, how long a step lasts when played back, and the
/// shapes drawn on white, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Picture {
    /// Width and height in pixels.
    pub size: (u32, u32),
    /// Seconds one step lasts (CartPole's `tau`, Acrobot's `dt`…), for playback.
    pub step_seconds: f64,
    /// What is drawn, back to front.
    pub shapes: Vec<Shape>,
}
