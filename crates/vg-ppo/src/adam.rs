//! Adam over one flat buffer that holds every trainable parameter, and one that holds their
//! gradients.
//!
//! The update is libtorch's `torch::optim::Adam::step` (PyTorch's `Adam` without weight decay
//! or amsgrad), term for term. libtorch's optimizer runs about eight tensor ops per parameter
//! tensor, and gradient clipping three more; on the 13 small tensors of a 64 x 64 actor-critic
//! those ops' fixed costs were a sixth of an update. Here each variable's data and gradient are
//! views into the two buffers, so zeroing, clipping and the Adam step are a few ops on one
//! tensor each.

use tch::{Kind, Tensor};

/// Adam on flat parameter and gradient buffers (see the module docs).
#[derive(Debug)]
pub(crate) struct FlatAdam {
    vars: Vec<Tensor>,
    /// `(offset, numel)` of each variable in the buffers.
    spans: Vec<(i64, i64)>,
    params: Tensor,
    grads: Tensor,
    /// Whether every variable's `.grad` is a view into `grads` (from the first backward on).
    linked: bool,
    exp_avg: Tensor,
    exp_avg_sq: Tensor,
    step: i32,
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
}

impl FlatAdam {
    /// Moves the data of `vars` (float tensors, e.g. a `VarStore`'s trainable variables) into
    /// one buffer; the variables keep their identity, shape and values.
    pub(crate) fn new(vars: Vec<Tensor>, lr: f64, eps: f64) -> Self {
        let mut spans = Vec::with_capacity(vars.len());
        let mut total = 0i64;
        for v in &vars {
            let n = v.numel() as i64;
            spans.push((total, n));
            total += n;
        }
        let opts = (Kind::Float, tch::Device::Cpu);
        let params = Tensor::zeros([total], opts);
        tch::no_grad(|| {
            for (v, &(off, n)) in vars.iter().zip(&spans) {
                let mut dst = params.narrow(0, off, n);
                dst.copy_(&v.detach().to_kind(Kind::Float).reshape([-1]));
                let mut v = v.shallow_clone();
                v.set_data(&dst.view(v.size().as_slice()));
            }
        });
        Self {
            vars,
            spans,
            grads: Tensor::zeros([total], opts),
            exp_avg: Tensor::zeros([total], opts),
            exp_avg_sq: Tensor::zeros([total], opts),
            params,
            linked: false,
            step: 0,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps,
        }
    }

    /// Sets the learning rate of the next steps.
    pub(crate) fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// Zeroes the gradients.
    pub(crate) fn zero_grad(&mut self) {
        if self.linked {
            let _ = self.grads.zero_();
        } else {
            for v in &self.vars {
                let mut g = v.grad();
                if g.defined() {
                    let _ = g.zero_();
                }
            }
        }
    }

    /// Gathers the gradients of the last backward into the flat buffer; the first time every
    /// variable has one, makes each a view into it, so later backward passes accumulate there.
    fn gather(&mut self) {
        if self.linked {
            return;
        }
        tch::no_grad(|| {
            let mut all = true;
            for (v, &(off, n)) in self.vars.iter().zip(&self.spans) {
                let g = v.grad();
                let mut dst = self.grads.narrow(0, off, n);
                if g.defined() {
                    dst.copy_(&g.reshape([-1]));
                } else {
                    let _ = dst.zero_();
                    all = false;
                }
            }
            if all {
                for (v, &(off, n)) in self.vars.iter().zip(&self.spans) {
                    let mut g = v.grad();
                    g.set_data(&self.grads.narrow(0, off, n).view(v.size().as_slice()));
                }
                self.linked = true;
            }
        });
    }

    /// The global L2 norm of the gradients (accumulated in f64); when it exceeds `max_norm`
    /// they are scaled by `max_norm / (norm + 1e-6)` (PyTorch's `clip_grad_norm_`). Returns the
    /// norm before clipping; a non-finite norm leaves the gradients as they are.
    pub(crate) fn clip_grad_norm(&mut self, max_norm: f64) -> f64 {
        self.gather();
        tch::no_grad(|| {
            let norm = self
                .grads
                .square()
                .sum(Kind::Double)
                .double_value(&[])
                .sqrt();
            if norm.is_finite() {
                let coef = max_norm / (norm + 1e-6);
                if coef < 1.0 {
                    let _ = self.grads.g_mul_scalar_(coef);
                }
            }
            norm
        })
    }

    /// One Adam step with the current gradients.
    pub(crate) fn step(&mut self) {
        self.gather();
        self.step += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let bias1 = 1.0 - b1.powi(self.step);
        let bias2 = 1.0 - b2.powi(self.step);
        tch::no_grad(|| {
            let g = &self.grads;
            let _ = self.exp_avg.g_mul_scalar_(b1);
            let _ = self.exp_avg.g_add_(&(g * (1.0 - b1)));
            let _ = self.exp_avg_sq.g_mul_scalar_(b2);
            let _ = self.exp_avg_sq.addcmul_(&(g * (1.0 - b2)), g);
            let mut denom = self.exp_avg_sq.sqrt() / bias2.sqrt();
            let _ = denom.g_add_scalar_(self.eps);
            let step_size = self.lr / bias1;
            let _ = self.params.g_add_(&((&self.exp_avg / &denom) * -step_size));
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::{self, OptimizerConfig};

    /// Two copies of a small least-squares problem, one stepped by libtorch's Adam and one by
    /// FlatAdam with clipping, stay equal to float rounding over 50 steps.
    #[test]
    fn matches_libtorch_adam() {
        tch::manual_seed(0);
        let x = Tensor::randn([32, 5], (Kind::Float, tch::Device::Cpu));
        let y = Tensor::randn([32, 3], (Kind::Float, tch::Device::Cpu));
        let make = || {
            let vs = nn::VarStore::new(tch::Device::Cpu);
            let w = vs.root().var("w", &[3, 5], nn::Init::Const(0.1));
            let b = vs.root().var("b", &[3], nn::Init::Const(-0.2));
            (vs, w, b)
        };
        let loss = |w: &Tensor, b: &Tensor| (x.linear(w, Some(b)) - &y).square().mean(Kind::Float);
        let (vs1, w1, b1) = make();
        let mut reference = nn::Adam {
            eps: 1e-5,
            ..nn::Adam::default()
        }
        .build(&vs1, 0.05)
        .unwrap();
        let (vs2, w2, b2) = make();
        let mut flat = FlatAdam::new(vs2.trainable_variables(), 0.05, 1e-5);
        for k in 0..50 {
            let lr = 0.05 * (1.0 - k as f64 / 100.0);
            reference.set_lr(lr);
            flat.set_lr(lr);
            reference.zero_grad();
            loss(&w1, &b1).backward();
            let mut sq = 0.0;
            for v in vs1.trainable_variables() {
                sq += v.grad().square().sum(Kind::Double).double_value(&[]);
            }
            let norm1 = sq.sqrt();
            if norm1 > 0.5 {
                for v in vs1.trainable_variables() {
                    let _ = v.grad().g_mul_scalar_(0.5 / (norm1 + 1e-6));
                }
            }
            reference.step();
            flat.zero_grad();
            loss(&w2, &b2).backward();
            let norm2 = flat.clip_grad_norm(0.5);
            flat.step();
            assert!(
                (norm1 - norm2).abs() <= 1e-5 * norm1,
                "step {k}: {norm1} vs {norm2}"
            );
            for (a, b) in [(&w1, &w2), (&b1, &b2)] {
                let d = (a - b).abs().max().double_value(&[]);
                assert!(d <= 1e-5, "step {k}: parameters differ by {d}");
            }
        }
        // The variables still are the VarStore's: a forward on them sees the stepped values.
        let moved = (&w2 - 0.1).abs().max().double_value(&[]);
        assert!(moved > 0.01, "the variables did not move ({moved})");
        assert_eq!(vs2.trainable_variables()[0].size(), w2.size());
    }
}
