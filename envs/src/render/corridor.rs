//! The corridor as a strip of cells (16 pixels each): the L corridor cells in the middle row,
//! the up and down cells above and below the last one, each in the colour the agent would see
//! there, and the agent as a black square.
use crate::corridor::{Corridor, CorridorCell};

use super::Frame;

/// Pixels per cell side.
const CELL: usize = 16;
/// The agent's square inside its cell.
const AGENT: usize = 8;

/// The colour of observation `colour` (white, blue, red, yellow, grey).
fn rgb(colour: usize) -> [u8; 3] {
    match colour {
        Corridor::BLUE => [40, 90, 220],
        Corridor::RED => [220, 50, 40],
        Corridor::YELLOW => [240, 200, 40],
        Corridor::GREY => [128, 128, 128],
        _ => [235, 235, 235],
    }
}

/// The strip of a corridor of `length` cells with the agent on `cell` and the target up or
/// down.
pub fn corridor_frame(length: usize, cell: CorridorCell, target_up: bool) -> Frame {
    let mut frame = Frame::blank((length + 1) * CELL, 3 * CELL, true);
    let end = |up: bool| {
        if up == target_up {
            Corridor::YELLOW
        } else {
            Corridor::GREY
        }
    };
    let start = if target_up { Corridor::BLUE } else { Corridor::RED };
    let mut cells: Vec<(usize, usize, usize)> = (0..length)
        .map(|i| (i, 1, if i == 0 { start } else { Corridor::WHITE }))
        .collect();
    cells.push((length, 0, end(true)));
    cells.push((length, 2, end(false)));
    for &(col, row, colour) in &cells {
        fill(&mut frame, col * CELL + 1, row * CELL + 1, CELL - 2, rgb(colour));
    }
    let (col, row) = match cell {
        CorridorCell::Row(i) => (i, 1),
        CorridorCell::Up => (length, 0),
        CorridorCell::Down => (length, 2),
    };
    let inset = (CELL - AGENT) / 2;
    fill(&mut frame, col * CELL + inset, row * CELL + inset, AGENT, [0, 0, 0]);
    frame
}

/// Paints the `side × side` square at pixel (x, y).
fn fill(frame: &mut Frame, x: usize, y: usize, side: usize, colour: [u8; 3]) {
    for yy in y..y + side {
        for xx in x..x + side {
            let i = (yy * frame.width + xx) * 3;
            frame.rgb[i..i + 3].copy_from_slice(&colour);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_strip_shows_the_cue_the_ends_and_the_agent() {
        let f = corridor_frame(3, CorridorCell::Row(1), true);
        assert_eq!((f.width, f.height), (64, 48));
        let px = |x: usize, y: usize| f.rgb[(y * f.width + x) * 3..(y * f.width + x) * 3 + 3].to_vec();
        assert_eq!(px(3, 24), vec![40, 90, 220], "a blue start cell: the target is up");
        assert_eq!(px(24, 24), vec![0, 0, 0], "the agent on cell 1");
        assert_eq!(px(3 * 16 + 3, 3), vec![240, 200, 40], "the up cell is the target");
        assert_eq!(px(3 * 16 + 3, 40), vec![128, 128, 128]);
    }
}
