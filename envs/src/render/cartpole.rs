//! The cart-pole drawn as gymnasium's `CartPole-v1` renders it (600 × 400, 125 pixels a metre,
//! the cart 50 × 30 on the track at y = 100, the pole 10 × 125 turned by θ about the axle).
use plotters::prelude::*;

use super::Frame;

const WIDTH: u32 = 600;
const HEIGHT: u32 = 400;
/// Pixels per metre: the screen spans the track, twice `x_threshold` = 4.8 m.
const SCALE: f64 = WIDTH as f64 / 4.8;
const CART_Y: f64 = 100.0;
const CART: (f64, f64) = (50.0, 30.0);
const POLE_WIDTH: f64 = 10.0;
/// Twice the half-length l = 0.5 m.
const POLE_LEN: f64 = SCALE * 1.0;
const POLE_COLOUR: RGBColor = RGBColor(202, 152, 101);
const AXLE_COLOUR: RGBColor = RGBColor(129, 132, 203);

/// The frame of cart position `x` and pole angle `theta` (radians, 0 upright).
pub fn cartpole_frame(x: f64, theta: f64) -> Frame {
    let mut frame = Frame::blank(WIDTH as usize, HEIGHT as usize, false);
    {
        let root = BitMapBackend::with_buffer(&mut frame.rgb, (WIDTH, HEIGHT)).into_drawing_area();
        // Screen coordinates with y up, as gymnasium draws before flipping the surface.
        let px = |(u, v): (f64, f64)| (u.round() as i32, (HEIGHT as f64 - v).round() as i32);
        let cart_x = x * SCALE + WIDTH as f64 / 2.0;
        let axle = (cart_x, CART_Y + CART.1 / 4.0);
        let (hw, hh) = (CART.0 / 2.0, CART.1 / 2.0);
        let cart = [(-hw, -hh), (-hw, hh), (hw, hh), (hw, -hh)].map(|(u, v)| px((cart_x + u, CART_Y + v)));
        let (l, r, t, b) = (
            -POLE_WIDTH / 2.0,
            POLE_WIDTH / 2.0,
            POLE_LEN - POLE_WIDTH / 2.0,
            -POLE_WIDTH / 2.0,
        );
        let (s, c) = (-theta).sin_cos();
        let pole = [(l, b), (l, t), (r, t), (r, b)].map(|(u, v)| px((axle.0 + u * c - v * s, axle.1 + u * s + v * c)));
        let track = [px((0.0, CART_Y)), px((WIDTH as f64, CART_Y))];
        // Drawing into an in-memory buffer of the right size cannot fail.
        let _ = root.draw(&PathElement::new(track.to_vec(), BLACK));
        let _ = root.draw(&Polygon::new(cart.to_vec(), BLACK.filled()));
        let _ = root.draw(&Polygon::new(pole.to_vec(), POLE_COLOUR.filled()));
        let _ = root.draw(&Circle::new(px(axle), (POLE_WIDTH / 2.0) as i32, AXLE_COLOUR.filled()));
        let _ = root.present();
    }
    frame
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixel(f: &Frame, x: usize, y: usize) -> [u8; 3] {
        let i = (y * f.width + x) * 3;
        [f.rgb[i], f.rgb[i + 1], f.rgb[i + 2]]
    }

    /// The cart sits on the track where x says; an upright pole stands above the axle, a
    /// tilted one leans towards positive x for positive θ (gymnasium's convention).
    #[test]
    fn cart_and_pole_are_where_the_state_puts_them() {
        let f = cartpole_frame(0.0, 0.0);
        assert_eq!(pixel(&f, 300, 50), [255, 255, 255], "background above the pole");
        assert_eq!(pixel(&f, 100, 250), [255, 255, 255], "background beside the cart");
        assert_eq!(pixel(&f, 290, 300), [0, 0, 0], "the cart at the centre");
        assert_eq!(pixel(&f, 300, 400 - 170), [202, 152, 101], "the pole above the axle");
        let moved = cartpole_frame(1.0, 0.0);
        assert_eq!(pixel(&moved, 425 - 10, 300), [0, 0, 0], "1 m is 125 pixels");
        let tilted = cartpole_frame(0.0, 0.5);
        let (dx, dy) = (0.5f64.sin() * 100.0, 0.5f64.cos() * 100.0);
        let (u, v) = ((300.0 + dx) as usize, (400.0 - (107.5 + dy)) as usize);
        assert_eq!(pixel(&tilted, u, v), [202, 152, 101], "θ > 0 leans right");
    }
}
