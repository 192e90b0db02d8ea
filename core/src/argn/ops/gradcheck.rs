//! Test helpers: seeded random tensors and finite-difference gradient checks in f64.

use candle::{DType, Device, Result, Shape, Tensor, Var};
use rand::{seq::index::sample, Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A tensor of uniform values in `[lo, hi)` from a seeded generator.
pub fn random_tensor(
    shape: impl Into<Shape>,
    lo: f64,
    hi: f64,
    seed: u64,
    dtype: DType,
    dev: &Device,
) -> Tensor {
    let shape = shape.into();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let data: Vec<f64> = (0..shape.elem_count())
        .map(|_| rng.gen_range(lo..hi))
        .collect();
    Tensor::from_vec(data, shape, dev)
        .unwrap()
        .to_dtype(dtype)
        .unwrap()
}

/// Norm-wise relative error `‖analytic − numeric‖ / max(‖analytic‖, ‖numeric‖)` of the
/// gradient of the scalar `loss()` with respect to `samples` random entries of each var,
/// numeric gradients by central differences (step 1e-6). Vars must be f64.
pub fn check_var_gradients(vars: &[Var], loss: impl Fn() -> Result<Tensor>, samples: usize) -> f64 {
    const EPS: f64 = 1e-6;
    let eval = || loss().unwrap().to_scalar::<f64>().unwrap();
    let grads = loss().unwrap().backward().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1234);
    let (mut diff2, mut an2, mut nu2) = (0.0, 0.0, 0.0);
    for var in vars {
        assert_eq!(var.dtype(), DType::F64, "gradient checks run in f64");
        let analytic: Vec<f64> = match grads.get(var) {
            Some(g) => g.flatten_all().unwrap().to_vec1().unwrap(),
            None => vec![0.0; var.elem_count()],
        };
        let original = var.as_tensor().copy().unwrap();
        let mut values: Vec<f64> = original.flatten_all().unwrap().to_vec1().unwrap();
        let count = samples.min(values.len());
        for i in sample(&mut rng, values.len(), count) {
            let x = values[i];
            let mut at = |v: f64| {
                values[i] = v;
                var.set(&Tensor::from_slice(&values, var.shape(), var.device()).unwrap())
                    .unwrap();
                eval()
            };
            let numeric = (at(x + EPS) - at(x - EPS)) / (2.0 * EPS);
            values[i] = x;
            diff2 += (analytic[i] - numeric).powi(2);
            an2 += analytic[i].powi(2);
            nu2 += numeric.powi(2);
        }
        var.set(&original).unwrap();
    }
    assert!(
        an2 > 0.0,
        "all sampled gradients are zero: the check would be vacuous"
    );
    diff2.sqrt() / an2.sqrt().max(nu2.sqrt())
}

/// Gradient check of `f(inputs)` through the random projection `Σ f(x) ⊙ r`.
pub fn check_gradients(
    inputs: &[Tensor],
    f: impl Fn(&[Tensor]) -> Result<Tensor>,
    samples: usize,
) -> f64 {
    let vars: Vec<Var> = inputs
        .iter()
        .map(|t| Var::from_tensor(t).unwrap())
        .collect();
    let tensors: Vec<Tensor> = vars.iter().map(|v| v.as_tensor().clone()).collect();
    let out = f(&tensors).unwrap();
    let r = random_tensor(out.shape(), -1.0, 1.0, 77, DType::F64, out.device());
    check_var_gradients(&vars, || (f(&tensors)? * &r)?.sum_all(), samples)
}
