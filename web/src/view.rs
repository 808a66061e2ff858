//! World ↔ canvas transform: pan, zoom, follow.

use glam::DVec2;

/// Maps world metres to canvas pixels (y up in the world, down on the canvas).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// World point at the canvas centre.
    pub center: DVec2,
    /// Pixels per metre.
    pub scale: f64,
    pub width: f64,
    pub height: f64,
}

impl View {
    /// A view that fits the box `lo..hi` into a `width × height` canvas with a margin.
    pub fn fit(lo: DVec2, hi: DVec2, width: f64, height: f64) -> Self {
        let size = (hi - lo).max(DVec2::splat(1.0));
        let scale = (width / size.x).min(height / size.y) * 0.92;
        View {
            center: (lo + hi) * 0.5,
            scale,
            width,
            height,
        }
    }

    /// Like [`View::fit`], but never less than `min_scale` px/m (centred on the box).
    pub fn fit_at_least(lo: DVec2, hi: DVec2, width: f64, height: f64, min_scale: f64) -> Self {
        let mut v = View::fit(lo, hi, width, height);
        v.scale = v.scale.max(min_scale);
        v
    }

    /// The same view on a canvas of another size (centre and scale kept).
    pub fn resized(self, width: f64, height: f64) -> Self {
        View {
            width,
            height,
            ..self
        }
    }

    /// The world box the canvas shows.
    pub fn visible(&self) -> (DVec2, DVec2) {
        let a = self.to_world(DVec2::new(0.0, self.height));
        let b = self.to_world(DVec2::new(self.width, 0.0));
        (a.min(b), a.max(b))
    }

    pub fn to_screen(&self, p: DVec2) -> DVec2 {
        DVec2::new(
            self.width * 0.5 + (p.x - self.center.x) * self.scale,
            self.height * 0.5 - (p.y - self.center.y) * self.scale,
        )
    }

    pub fn to_world(&self, s: DVec2) -> DVec2 {
        DVec2::new(
            self.center.x + (s.x - self.width * 0.5) / self.scale,
            self.center.y - (s.y - self.height * 0.5) / self.scale,
        )
    }

    /// Moves the view by a drag of `(dx, dy)` pixels.
    pub fn pan(&mut self, dx: f64, dy: f64) {
        self.center -= DVec2::new(dx, -dy) / self.scale;
    }

    /// Zooms by `factor` keeping the world point under pixel `(sx, sy)` fixed.
    pub fn zoom(&mut self, factor: f64, sx: f64, sy: f64) {
        let anchor = self.to_world(DVec2::new(sx, sy));
        self.scale = (self.scale * factor).clamp(0.01, 400.0);
        let moved = self.to_world(DVec2::new(sx, sy));
        self.center += anchor - moved;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn screen_world_round_trip_and_anchored_zoom() {
        let mut v = View::fit(
            DVec2::new(-100.0, -10.0),
            DVec2::new(100.0, 10.0),
            800.0,
            400.0,
        );
        let p = DVec2::new(12.5, -3.0);
        assert!((v.to_world(v.to_screen(p)) - p).length() < 1e-9);
        let before = v.to_world(DVec2::new(100.0, 50.0));
        v.zoom(2.0, 100.0, 50.0);
        assert!((v.to_world(DVec2::new(100.0, 50.0)) - before).length() < 1e-9);
        v.pan(10.0, 0.0);
        assert!(v.to_world(DVec2::new(100.0, 50.0)).x < before.x);
        let (lo, hi) = v.visible();
        assert!((hi.x - lo.x - 800.0 / v.scale).abs() < 1e-9);
        let r = v.resized(400.0, 200.0);
        assert_eq!((r.center, r.scale), (v.center, v.scale));
        let f = View::fit_at_least(DVec2::ZERO, DVec2::new(1000.0, 10.0), 800.0, 400.0, 3.0);
        assert_eq!(f.scale, 3.0);
    }
}
