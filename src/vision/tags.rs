//! Fiducial tags: the AprilTag 36h11 family (its code table as data, `assets/tags/tag36h11.txt`),
//! a tag's layout on a face, and decoding the bits read from an image into an id and a turn.
//!
//! A tag is 8 × 8 cells: a black border one cell wide around a 6 × 6 grid of data cells, with a
//! white border outside (the face it is printed on). Cells are addressed as printed: column `u`
//! to the right, row `v` down, both from 0 at the black square's top-left corner to 8 at its
//! bottom-right. The tag's four outer corners are numbered as OpenCV's `cv2.aruco` numbers them:
//! top-left, top-right, bottom-right, bottom-left of the printed tag.

use std::sync::OnceLock;

/// Cells across the data grid.
pub const DATA_CELLS: usize = 6;
/// Cells across the black square (the data grid and its border).
pub const TAG_CELLS: usize = DATA_CELLS + 2;

/// A family of codes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TagFamily {
    pub name: &'static str,
    /// Code of each id: bit `35 − (6 r + c)` is data cell (row r, column c), 1 = white.
    pub codes: Vec<u64>,
    /// Bit errors corrected when decoding (the family's minimum Hamming distance is 11, so up to
    /// 5 are unambiguous; fewer keep false reads out).
    pub max_correction: u32,
}

const TAG36H11: &str = include_str!("../../assets/tags/tag36h11.txt");

/// The 36h11 family, parsed once from its table.
pub fn tag36h11() -> &'static TagFamily {
    static FAMILY: OnceLock<TagFamily> = OnceLock::new();
    FAMILY.get_or_init(|| {
        let codes = TAG36H11
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .map(|l| {
                #[expect(clippy::expect_used, reason = "the table is the crate's own data, checked by a unit test")]
                u64::from_str_radix(l, 16).expect("a hexadecimal code")
            })
            .collect();
        TagFamily { name: "36h11", codes, max_correction: 3 }
    })
}

/// The families a scenario may name.
pub fn family(name: &str) -> Option<&'static TagFamily> {
    (name == "36h11").then(tag36h11)
}

/// Whether data cell (row `r`, column `c`) of `code` is white.
pub fn data_cell(code: u64, r: usize, c: usize) -> bool {
    (code >> (35 - (DATA_CELLS * r + c))) & 1 == 1
}

/// Whether cell (column `u`, row `v`) of the black square (0..8 each) is white: the border
/// is black, the data cells are the code's.
pub fn cell(code: u64, u: usize, v: usize) -> bool {
    if u == 0 || v == 0 || u >= TAG_CELLS - 1 || v >= TAG_CELLS - 1 {
        return false;
    }
    data_cell(code, v - 1, u - 1)
}

/// The code as the printed tag turned a quarter turn clockwise shows it: the cell that was at
/// (row r, column c) moves to (row c, column 5 − r).
pub fn rotate(code: u64) -> u64 {
    let mut out = 0;
    for r in 0..DATA_CELLS {
        for c in 0..DATA_CELLS {
            if data_cell(code, r, c) {
                let (r2, c2) = (c, DATA_CELLS - 1 - r);
                out |= 1 << (35 - (DATA_CELLS * r2 + c2));
            }
        }
    }
    out
}

/// A decoded tag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Decoded {
    pub id: u32,
    /// Quarter turns clockwise of the printed tag that give the bits read: the printed tag's
    /// top-left corner is the read grid's corner `turns` (0 top-left, 1 top-right, 2
    /// bottom-right, 3 bottom-left of the grid as read).
    pub turns: u32,
    /// Bits that differ from the code.
    pub errors: u32,
}

impl TagFamily {
    /// The code of `id`.
    pub fn code(&self, id: u32) -> Option<u64> {
        self.codes.get(id as usize).copied()
    }

    /// The id and turn of bits read from an image, within `max_correction` errors; the closest
    /// code wins (the family's distance makes it unique).
    pub fn decode(&self, bits: u64) -> Option<Decoded> {
        let mut best: Option<Decoded> = None;
        for (id, &code) in self.codes.iter().enumerate() {
            let mut turned = code;
            for turns in 0..4 {
                let errors = (turned ^ bits).count_ones();
                if errors <= self.max_correction && best.is_none_or(|b| errors < b.errors) {
                    best = Some(Decoded { id: id as u32, turns, errors });
                }
                turned = rotate(turned);
            }
        }
        best
    }
}

/// A tag printed on the top face of a cube, centred, axis-aligned: the printed tag's column
/// direction (u, right) along the cube's +y and its row direction (v, down) along +x, so that
/// seen from above (+z) it reads the right way round and its top-left corner is the face's
/// corner 0 (−x, −y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tag {
    pub id: u32,
    pub code: u64,
    /// The black square's side as a fraction of the face's.
    pub fraction: f64,
}

/// Which of the face's corners (numbered as the features are: 0 at (−x, −y), then 1 (+x, −y),
/// 2 (+x, +y), 3 (−x, +y)) each of the tag's OpenCV-numbered corners (top-left, top-right,
/// bottom-right, bottom-left) lies toward.
pub const FEATURE_OF_TAG_CORNER: [usize; 4] = [0, 3, 2, 1];

impl Tag {
    /// Tag cell coordinates (u, v; 0..8 over the black square) of a point (x, y) of the face, in
    /// units of the face's side from its centre.
    pub fn cell_coords(&self, x: f64, y: f64) -> (f64, f64) {
        let n = TAG_CELLS as f64;
        ((y / self.fraction + 0.5) * n, (x / self.fraction + 0.5) * n)
    }

    /// Whether the face is white at (x, y) (units of the face's side from its centre): outside
    /// the black square the face's own white.
    pub fn white_at(&self, x: f64, y: f64) -> bool {
        let (u, v) = self.cell_coords(x, y);
        let n = TAG_CELLS as f64;
        if !(0.0..n).contains(&u) || !(0.0..n).contains(&v) {
            return true;
        }
        cell(self.code, u as usize, v as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_holds_587_codes_of_36_bits_at_distance_11() {
        let f = tag36h11();
        assert_eq!(f.codes.len(), 587);
        assert!(f.codes.iter().all(|&c| c < 1 << 36));
        // The family's defining property, rotations included: at least 11 bits apart.
        let mut min = u32::MAX;
        for (i, &a) in f.codes.iter().enumerate().take(60) {
            let mut t = a;
            for turn in 0..4 {
                for (j, &b) in f.codes.iter().enumerate() {
                    if i != j || turn != 0 {
                        min = min.min((t ^ b).count_ones());
                    }
                }
                t = rotate(t);
            }
        }
        assert!(min >= 11, "minimum distance {min}");
    }

    #[test]
    fn four_quarter_turns_are_none_and_decoding_finds_id_turn_and_errors() {
        let f = tag36h11();
        let code = f.code(42).unwrap();
        assert_eq!(rotate(rotate(rotate(rotate(code)))), code);
        assert_ne!(rotate(code), code);
        let read = rotate(rotate(code)) ^ 0b101; // two bits misread
        assert_eq!(f.decode(read), Some(Decoded { id: 42, turns: 2, errors: 2 }));
        assert_eq!(f.decode(code ^ 0b1111), None, "four errors are beyond the correction");
    }

    #[test]
    fn a_quarter_turn_moves_the_top_left_cell_to_the_top_right() {
        let top_left = 1u64 << 35;
        assert!(data_cell(rotate(top_left), 0, 5));
    }

    #[test]
    fn the_tag_is_centred_with_a_black_border_and_white_outside() {
        let tag = Tag { id: 0, code: tag36h11().code(0).unwrap(), fraction: 0.8 };
        assert!(tag.white_at(0.45, 0.45), "the face's white border");
        assert!(!tag.white_at(-0.39, 0.0), "the black border");
        assert_eq!(tag.cell_coords(-0.4, -0.4), (0.0, 0.0), "top-left at face corner 0");
        assert_eq!(tag.cell_coords(-0.4, 0.4), (8.0, 0.0), "top-right toward face corner 3");
        // Data cell (0, 0) of id 0 is black, (0, 2) white (as OpenCV draws it).
        assert!(!cell(tag.code, 1, 1));
        assert!(cell(tag.code, 3, 1));
    }
}
