//! Binning of boxes into the cells of a regular 2D grid as one counting sort: each cell's items are
//! a contiguous run, in input order, so a cell's order never depends on threads.

/// Items binned into a grid of `cols` columns: cell (x, y) is `cell(y * cols + x)`.
pub struct Bins {
    /// Start of each cell's run in `items` (one more entry than cells).
    start: Vec<u32>,
    /// Item indices, grouped by cell, ascending within a cell.
    items: Vec<u32>,
}

impl Bins {
    /// Bins item i into every cell of its box `boxes[i]` = [x0, y0, x1, y1) (cell coordinates inside
    /// a `cols` x `rows` grid; empty boxes are allowed).
    pub fn new(cols: usize, rows: usize, boxes: &[[u32; 4]]) -> Bins {
        let cells = |b: &[u32; 4]| {
            let [x0, y0, x1, y1] = b.map(|v| v as usize);
            (y0..y1).flat_map(move |y| (x0..x1).map(move |x| y * cols + x))
        };
        let mut start = vec![0u32; cols * rows + 1];
        for b in boxes {
            for c in cells(b) {
                start[c + 1] += 1;
            }
        }
        for c in 1..start.len() {
            start[c] += start[c - 1];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; start[cols * rows] as usize];
        for (i, b) in boxes.iter().enumerate() {
            for c in cells(b) {
                items[fill[c] as usize] = i as u32;
                fill[c] += 1;
            }
        }
        Bins { start, items }
    }

    /// The items of cell `c`.
    #[inline]
    pub fn cell(&self, c: usize) -> &[u32] {
        &self.items[self.start[c] as usize..self.start[c + 1] as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_lands_in_exactly_the_cells_of_its_box() {
        let boxes = [[0, 0, 2, 1], [1, 0, 3, 2], [2, 1, 3, 2], [1, 1, 1, 2]];
        let bins = Bins::new(3, 2, &boxes);
        let expected: [&[u32]; 6] = [&[0], &[0, 1], &[1], &[], &[1], &[1, 2]];
        for (c, want) in expected.iter().enumerate() {
            assert_eq!(bins.cell(c), *want, "cell {c}");
        }
    }
}
