//! The frame-time benchmark of the real window (`superdense gui --bench-frames N`): once every
//! shown run has arrived, the app drives itself through three phases of N/3 frames each —
//! hovering (the crosshair and readout follow the pointer over every view), panning at 4× zoom
//! (a drag), and changing the colour range every frame — and times each frame from one `ui`
//! call to the next, which includes egui's tessellation, wgpu's rendering and the present.
//! The input goes in through eframe's raw-input hook, the same path as a real pointer.

use std::time::Instant;

use eframe::egui::{self, Pos2, Rect};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Hover,
    Pan,
    Range,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::Hover => "hover",
            Phase::Pan => "pan (4× zoom)",
            Phase::Range => "range change",
        }
    }
}

pub struct FrameBench {
    frames: usize,
    out: Option<std::path::PathBuf>,
    /// Frames driven so far.
    k: usize,
    last: Option<Instant>,
    /// (phase, frame ms, the app's CPU ms in that frame) of every timed frame.
    times: Vec<(Phase, f64, f64)>,
    pressed: bool,
    pub done: bool,
}

impl FrameBench {
    pub fn new(frames: usize, out: Option<std::path::PathBuf>) -> FrameBench {
        FrameBench {
            frames: frames.max(30),
            out,
            k: 0,
            last: None,
            times: Vec::new(),
            pressed: false,
            done: false,
        }
    }

    fn phase(&self) -> Phase {
        let third = self.frames / 3;
        match self.k {
            k if k < third => Phase::Hover,
            k if k < 2 * third => Phase::Pan,
            _ => Phase::Range,
        }
    }

    /// A point on a slow Lissajous path inside `r`.
    fn path(&self, r: Rect) -> Pos2 {
        let t = self.k as f32 * 0.05;
        Pos2::new(
            r.center().x + 0.45 * r.width() * (1.3 * t).sin(),
            r.center().y + 0.45 * r.height() * (0.7 * t).cos(),
        )
    }

    /// Adds this frame's synthetic input; returns the phase being driven.
    pub fn drive(&mut self, grid: Rect, input: &mut egui::RawInput) -> Phase {
        let phase = self.phase();
        let pos = self.path(grid.shrink(40.0));
        let button = |pressed| egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        };
        match phase {
            Phase::Hover | Phase::Range => {
                if self.pressed {
                    input.events.push(button(false));
                    self.pressed = false;
                }
                input.events.push(egui::Event::PointerMoved(pos));
            }
            Phase::Pan => {
                input.events.push(egui::Event::PointerMoved(pos));
                if !self.pressed {
                    input.events.push(button(true));
                    self.pressed = true;
                }
            }
        }
        phase
    }

    /// Records the time since the previous frame and the CPU time eframe measured for the
    /// app's code in the previous frame; true once every frame is timed.
    pub fn tick(&mut self, phase: Phase, cpu_s: Option<f32>) -> bool {
        let now = Instant::now();
        if let Some(t) = self.last {
            self.times.push((
                phase,
                now.duration_since(t).as_secs_f64() * 1e3,
                cpu_s.unwrap_or(f32::NAN) as f64 * 1e3,
            ));
        }
        self.last = Some(now);
        self.k += 1;
        self.k > self.frames
    }

    /// The k-th frame of the range phase sets this range (a sweep around `base`).
    pub fn range_for(&self, base: (f32, f32)) -> (f32, f32) {
        let s = 0.2 * (self.k as f32 * 0.2).sin();
        let span = base.1 - base.0;
        (base.0 + s * span, base.1 - s * span)
    }

    /// Median, 95th percentile and maximum frame time (ms) per phase, as Markdown rows.
    pub fn report(&self, what: &str) -> String {
        let mut s = String::new();
        for p in [Phase::Hover, Phase::Pan, Phase::Range] {
            let of = |i: usize| {
                let mut v: Vec<f64> = self
                    .times
                    .iter()
                    .filter(|t| t.0 == p)
                    .map(|t| if i == 1 { t.1 } else { t.2 })
                    .collect();
                v.sort_by(f64::total_cmp);
                v
            };
            let (v, cpu) = (of(1), of(2));
            if v.is_empty() {
                continue;
            }
            let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
            s.push_str(&format!(
                "| {what} | {} | {} | {:.1} | {:.1} | {:.1} | {:.0} | {:.1} |\n",
                p.name(),
                v.len(),
                q(&v, 0.5),
                q(&v, 0.95),
                q(&v, 1.0),
                1e3 / q(&v, 0.5),
                q(&cpu, 0.5),
            ));
        }
        s
    }

    pub fn out(&self) -> Option<&std::path::Path> {
        self.out.as_deref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_split_the_frames_in_thirds_and_the_report_has_a_row_each() {
        let mut b = FrameBench::new(30, None);
        let grid = Rect::from_min_size(Pos2::ZERO, egui::vec2(900.0, 600.0));
        let mut seen = Vec::new();
        loop {
            let mut input = egui::RawInput::default();
            let p = b.drive(grid, &mut input);
            assert!(!input.events.is_empty());
            if seen.last() != Some(&p) {
                seen.push(p);
            }
            if b.tick(p, Some(0.001)) {
                break;
            }
        }
        assert_eq!(seen, vec![Phase::Hover, Phase::Pan, Phase::Range]);
        let r = b.report("x");
        assert_eq!(r.lines().count(), 3, "{r}");
        assert!(r.contains("| x | hover | 9 |"), "{r}");
    }
}
