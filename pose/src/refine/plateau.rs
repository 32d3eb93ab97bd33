//! `torch.optim.lr_scheduler.ReduceLROnPlateau` in its default mode (`min`, threshold mode `rel`,
//! cooldown 0, min_lr 0, eps 1e-8), one per candidate as in the original refinement.

/// Changes of the learning rate smaller than this are skipped (torch's `eps`).
const MIN_CHANGE: f32 = 1e-8;

/// The learning rate of one candidate and the plateau it is watching.
#[derive(Clone, Debug, PartialEq)]
pub struct Plateau {
    lr: f32,
    factor: f32,
    patience: usize,
    threshold: f32,
    best: f32,
    bad_steps: usize,
}

impl Plateau {
    /// Starts at `lr`; multiplies it by `factor` after more than `patience` steps without a relative
    /// improvement of `threshold` over the best loss.
    pub fn new(lr: f32, factor: f32, patience: usize, threshold: f32) -> Plateau {
        Plateau { lr, factor, patience, threshold, best: f32::INFINITY, bad_steps: 0 }
    }

    /// The current learning rate.
    pub fn lr(&self) -> f32 {
        self.lr
    }

    /// Records the loss of a step (a loss counts as better when it is below best·(1 − threshold)).
    pub fn step(&mut self, loss: f32) {
        if loss < self.best * (1.0 - self.threshold) {
            self.best = loss;
            self.bad_steps = 0;
        } else {
            self.bad_steps += 1;
        }
        if self.bad_steps > self.patience {
            let reduced = self.lr * self.factor;
            if self.lr - reduced > MIN_CHANGE {
                self.lr = reduced;
            }
            self.bad_steps = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halves_after_more_than_patience_bad_steps() {
        let mut p = Plateau::new(0.01, 0.5, 2, 1e-4);
        let mut lrs = vec![];
        for loss in [1.0, 0.9, 0.9, 0.9, 0.9, 0.9, 0.9, 0.9] {
            p.step(loss);
            lrs.push(p.lr());
        }
        // 1.0 and 0.9 improve; three bad steps (> patience 2) halve it, three more halve it again.
        assert_eq!(lrs, [0.01, 0.01, 0.01, 0.01, 0.005, 0.005, 0.005, 0.0025]);
    }

    #[test]
    fn improvements_below_the_relative_threshold_count_as_bad() {
        let mut p = Plateau::new(1.0, 0.5, 0, 0.1);
        p.step(1.0);
        p.step(0.95); // not below 1.0 · 0.9
        assert_eq!(p.lr(), 0.5);
        p.step(0.85); // below 0.9: the new best, no reduction
        assert_eq!(p.lr(), 0.5);
        p.step(0.8); // not below 0.85 · 0.9 = 0.765
        assert_eq!(p.lr(), 0.25);
    }

    #[test]
    fn stops_reducing_when_the_change_is_below_eps() {
        let mut p = Plateau::new(1.5e-8, 0.5, 0, 0.0);
        p.step(1.0);
        p.step(1.0); // the change 0.75e-8 < 1e-8 is skipped
        assert_eq!(p.lr(), 1.5e-8);
    }
}
