//! A uniform 2D grid over map items (segments or points) for exact nearest-item searches:
//! rings of cells are visited outwards until no unvisited item can be closer than the best.

/// Items bucketed by the grid cells their bounding boxes overlap (compressed rows).
#[derive(Debug, Clone)]
pub struct Grid {
    x0: f32,
    y0: f32,
    cell: f32,
    nx: usize,
    ny: usize,
    offsets: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    /// Builds the grid from one axis-aligned box `[xmin, ymin, xmax, ymax]` per item.
    pub fn new(boxes: &[[f32; 4]], target_cell: f32) -> Grid {
        let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
        for b in boxes {
            x0 = x0.min(b[0]);
            y0 = y0.min(b[1]);
            x1 = x1.max(b[2]);
            y1 = y1.max(b[3]);
        }
        if boxes.is_empty() {
            (x0, y0, x1, y1) = (0.0, 0.0, 0.0, 0.0);
        }
        let mut cell = target_cell;
        // Keep the grid at a few million cells at most, whatever the map extent.
        while ((x1 - x0) / cell + 1.0) * ((y1 - y0) / cell + 1.0) > 1.0e6 {
            cell *= 2.0;
        }
        let nx = ((x1 - x0) / cell) as usize + 1;
        let ny = ((y1 - y0) / cell) as usize + 1;
        let mut g = Grid {
            x0,
            y0,
            cell,
            nx,
            ny,
            offsets: vec![0; nx * ny + 1],
            items: Vec::new(),
        };
        let ranges: Vec<(usize, usize, usize, usize)> =
            boxes.iter().map(|b| g.cell_range(b)).collect();
        for &(i0, i1, j0, j1) in &ranges {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    g.offsets[j * nx + i + 1] += 1;
                }
            }
        }
        for k in 1..g.offsets.len() {
            g.offsets[k] += g.offsets[k - 1];
        }
        let mut fill = g.offsets.clone();
        g.items = vec![0; *g.offsets.last().unwrap_or(&0) as usize];
        for (item, &(i0, i1, j0, j1)) in ranges.iter().enumerate() {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let c = j * nx + i;
                    g.items[fill[c] as usize] = item as u32;
                    fill[c] += 1;
                }
            }
        }
        g
    }

    fn clamp_cell(&self, v: f32, origin: f32, n: usize) -> usize {
        let c = ((v - origin) / self.cell).floor();
        if c.is_nan() || c < 0.0 {
            0
        } else {
            (c as usize).min(n - 1)
        }
    }

    fn cell_range(&self, b: &[f32; 4]) -> (usize, usize, usize, usize) {
        (
            self.clamp_cell(b[0], self.x0, self.nx),
            self.clamp_cell(b[2], self.x0, self.nx),
            self.clamp_cell(b[1], self.y0, self.ny),
            self.clamp_cell(b[3], self.y0, self.ny),
        )
    }

    /// Visits items outwards from `(px, py)`. `visit(item)` evaluates one item and returns the
    /// best distance found so far; the search stops once every unvisited item is provably
    /// farther than that (plus a float tolerance). Items may be visited more than once.
    pub fn search(&self, px: f32, py: f32, mut visit: impl FnMut(u32) -> f32) {
        let ci = self.clamp_cell(px, self.x0, self.nx) as isize;
        let cj = self.clamp_cell(py, self.y0, self.ny) as isize;
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        let mut best = f32::INFINITY;
        let max_r = (ci.max(nx - 1 - ci)).max(cj.max(ny - 1 - cj));
        for r in 0..=max_r {
            if r > 0 {
                // Distance from the point to the part of the grid outside rings 0..r.
                let side = |lo_cell: isize, hi_cell: isize, n: isize, p: f32, origin: f32| {
                    let lo = if lo_cell <= 0 {
                        f32::INFINITY
                    } else {
                        p - (origin + lo_cell as f32 * self.cell)
                    };
                    let hi = if hi_cell >= n - 1 {
                        f32::INFINITY
                    } else {
                        origin + (hi_cell + 1) as f32 * self.cell - p
                    };
                    lo.min(hi)
                };
                let lb = side(ci - r + 1, ci + r - 1, nx, px, self.x0)
                    .min(side(cj - r + 1, cj + r - 1, ny, py, self.y0))
                    .max(0.0);
                if lb > best + 1e-3 + best * 1e-5 {
                    return;
                }
            }
            for j in (cj - r).max(0)..=(cj + r).min(ny - 1) {
                let on_edge_row = j == cj - r || j == cj + r;
                let mut i = (ci - r).max(0);
                while i <= (ci + r).min(nx - 1) {
                    if on_edge_row || i == ci - r || i == ci + r {
                        let c = (j * nx + i) as usize;
                        for &item in
                            &self.items[self.offsets[c] as usize..self.offsets[c + 1] as usize]
                        {
                            best = visit(item);
                        }
                    }
                    // Inside a middle row only the two ring cells matter.
                    i = if on_edge_row || i == ci + r {
                        i + 1
                    } else {
                        ci + r
                    };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_exact_nearest_point_with_first_index_on_ties() {
        // Points on a jittered lattice plus duplicates; compare with brute force.
        let mut pts = vec![];
        for k in 0..400u32 {
            let x = (k % 20) as f32 * 3.7 + ((k * 7919) % 13) as f32 * 0.1;
            let y = (k / 20) as f32 * 2.9 + ((k * 104_729) % 11) as f32 * 0.1;
            pts.push([x, y]);
        }
        pts.push(pts[17]);
        let boxes: Vec<[f32; 4]> = pts.iter().map(|p| [p[0], p[1], p[0], p[1]]).collect();
        let grid = Grid::new(&boxes, 4.0);
        for q in 0..300u32 {
            let (px, py) = ((q * 37 % 101) as f32 - 10.0, (q * 53 % 89) as f32 - 15.0);
            let dist = |i: usize| ((pts[i][0] - px).powi(2) + (pts[i][1] - py).powi(2)).sqrt();
            let mut want = (f32::INFINITY, 0usize);
            for i in 0..pts.len() {
                if dist(i) < want.0 {
                    want = (dist(i), i);
                }
            }
            let mut got = (f32::INFINITY, usize::MAX);
            grid.search(px, py, |item| {
                let i = item as usize;
                let d = dist(i);
                if d < got.0 || (d == got.0 && i < got.1) {
                    got = (d, i);
                }
                got.0
            });
            assert_eq!(got, want, "query {px},{py}");
        }
    }
}
