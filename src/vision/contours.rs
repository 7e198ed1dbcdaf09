//! Border following (Suzuki and Abe, 1985) on a thresholded image: imageproc's
//! `find_contours_with_threshold`, step for step (the same borders, points, order, types and
//! parents; a test compares the two on many images), without its per-pixel bounds-checked reads
//! and its rotating queue of directions. The corner detector spends a third of its time here.

use image::GrayImage;
use imageproc::contours::BorderType;
use imageproc::point::Point;

/// A border of a region of pixels above the threshold.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Contour {
    pub points: Vec<Point<i32>>,
    pub border_type: BorderType,
    pub parent: Option<usize>,
}

/// The eight neighbours in imageproc's order: w, nw, n, ne, e, se, s, sw.
const DIRS: [(i32, i32); 8] = [(-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1)];
const EAST: usize = 4;

#[expect(clippy::expect_used, reason = "border following steps only between 8-neighbours")]
fn dir_index(d: (i32, i32)) -> usize {
    DIRS.iter().position(|&x| x == d).expect("a neighbour")
}

/// The borders of the regions of `image` brighter than `threshold`, as imageproc's
/// `find_contours_with_threshold` finds them.
pub fn find_contours_with_threshold(image: &GrayImage, threshold: u8) -> Vec<Contour> {
    let width = image.width() as usize;
    let height = image.height() as usize;
    let mut values: Vec<i32> = image.as_raw().iter().map(|&p| (p > threshold) as i32).collect();
    let at = |x: usize, y: usize| x + width * y;
    // The pixel at `p` + `d` when it lies in the image and is set.
    let set = |values: &[i32], p: (usize, usize), d: (i32, i32)| -> Option<(usize, usize)> {
        let (x, y) = (p.0 as i32 + d.0, p.1 as i32 + d.1);
        (x >= 0 && (x as usize) < width && y >= 0 && (y as usize) < height && values[at(x as usize, y as usize)] != 0)
            .then_some((x as usize, y as usize))
    };
    let delta = |a: (usize, usize), b: (usize, usize)| (a.0 as i32 - b.0 as i32, a.1 as i32 - b.1 as i32);
    let mut contours: Vec<Contour> = Vec::new();
    let mut curr_border_num = 1;
    for y in 0..height {
        let mut parent_border_num = 1;
        let mut x = 0;
        while x < width {
            // Runs of unset pixels are skipped at once.
            match values[at(x, y)..at(0, y) + width].iter().position(|&v| v != 0) {
                Some(k) => x += k,
                None => break,
            }
            let v = values[at(x, y)];
            let start = if v == 1 && x > 0 && values[at(x - 1, y)] == 0 {
                Some(((x - 1, y), BorderType::Outer))
            } else if v > 0 && x + 1 < width && values[at(x + 1, y)] == 0 {
                if v > 1 {
                    parent_border_num = v as usize;
                }
                Some(((x + 1, y), BorderType::Hole))
            } else {
                None
            };
            if let Some((adj, border_type)) = start {
                curr_border_num += 1;
                let parent = if parent_border_num > 1 {
                    let parent_index = parent_border_num - 2;
                    let parent_contour = &contours[parent_index];
                    if (border_type == BorderType::Outer) ^ (parent_contour.border_type == BorderType::Outer) {
                        Some(parent_index)
                    } else {
                        parent_contour.parent
                    }
                } else {
                    None
                };
                let mut points = Vec::new();
                let curr = (x, y);
                // Clockwise from the neighbour the border was entered from.
                let s = dir_index(delta(adj, curr));
                match (0..8).find_map(|i| set(&values, curr, DIRS[(s + i) % 8])) {
                    Some(pos1) => {
                        let (mut pos2, mut pos3) = (pos1, curr);
                        loop {
                            points.push(Point::new(pos3.0 as i32, pos3.1 as i32));
                            // Counter-clockwise from the previous border pixel.
                            let s = dir_index(delta(pos2, pos3));
                            #[expect(
                                clippy::expect_used,
                                reason = "the previous border pixel is set, so the search finds it"
                            )]
                            let (k4, pos4) = (0..8)
                                .rev()
                                .find_map(|i| set(&values, pos3, DIRS[(s + i) % 8]).map(|p| (i, p)))
                                .expect("the previous border pixel is set");
                            // Whether the east neighbour was examined (and unset) before pos4.
                            let is_right_edge = (k4 + 1..8).rev().any(|i| (s + i) % 8 == EAST);
                            let p3 = at(pos3.0, pos3.1);
                            if pos3.0 + 1 == width || is_right_edge {
                                values[p3] = -curr_border_num;
                            } else if values[p3] == 1 {
                                values[p3] = curr_border_num;
                            }
                            if pos4 == curr && pos3 == pos1 {
                                break;
                            }
                            pos2 = pos3;
                            pos3 = pos4;
                        }
                    }
                    None => {
                        points.push(Point::new(x as i32, y as i32));
                        values[at(x, y)] = -curr_border_num;
                    }
                }
                contours.push(Contour { points, border_type, parent });
            }
            let v = values[at(x, y)];
            if v != 1 {
                parent_border_num = v.unsigned_abs() as usize;
            }
            x += 1;
        }
    }
    contours
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn same_as_imageproc(img: &GrayImage, threshold: u8) {
        let ours = find_contours_with_threshold(img, threshold);
        let theirs = imageproc::contours::find_contours_with_threshold::<i32>(img, threshold);
        assert_eq!(ours.len(), theirs.len());
        for (a, b) in ours.iter().zip(&theirs) {
            assert_eq!(a.points, b.points);
            assert_eq!(a.border_type, b.border_type);
            assert_eq!(a.parent, b.parent);
        }
    }

    #[test]
    fn the_borders_are_imageprocs_on_noise_blobs_rings_and_edges() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for k in 0..300 {
            let (w, h) = (rng.random_range(1..60u32), rng.random_range(1..60u32));
            let img = match k % 3 {
                // Speckle: many small regions, holes, single pixels, pixels on the borders.
                0 => GrayImage::from_fn(w, h, |_, _| image::Luma([rng.random_range(0..=255u8)])),
                // Discs and rings (holes inside outer borders inside holes).
                1 => {
                    let (cx, cy) = (rng.random_range(0.0..w as f64), rng.random_range(0.0..h as f64));
                    let r = rng.random_range(2.0..30.0);
                    GrayImage::from_fn(w, h, |x, y| {
                        let d = ((x as f64 - cx).powi(2) + (y as f64 - cy).powi(2)).sqrt() / r;
                        image::Luma([if (d as u32).is_multiple_of(2) { 200 } else { 10 }])
                    })
                }
                // Blocks touching the image's edges.
                _ => GrayImage::from_fn(w, h, |x, y| image::Luma([if (x / 3 + y / 4) % 3 == 0 { 255 } else { 0 }])),
            };
            for threshold in [0, 100, 127, 254] {
                same_as_imageproc(&img, threshold);
            }
        }
    }
}
