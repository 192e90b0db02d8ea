//! Seeded k-means initialisation: greedy k-means++ seeding, then Lloyd iterations.
//!
//! scikit-learn's default `init_params="kmeans"` runs `KMeans(n_init=1)` (greedy k-means++
//! seeding + Lloyd) and starts EM from its hard labels; `"k-means++"` starts from the seeding
//! alone (one sample per component). rgmp does the same two things with its own seeded
//! ChaCha RNG, so starts are reproducible across runs and machines but are not the same draws
//! as scikit-learn's. For a start shared with scikit-learn, pass responsibilities
//! ([`super::Init::Responsibilities`]).

use rand::Rng;

use super::data::Data;

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Greedy k-means++ (as scikit-learn: `2 + ⌊ln k⌋` candidates per step, keep the one that
/// lowers the potential most). Returns the indices of the `k` chosen samples.
pub(crate) fn kmeans_plusplus<R: Rng>(data: &Data, k: usize, rng: &mut R) -> Vec<usize> {
    let n = data.n_samples();
    let trials = 2 + (k as f64).ln().floor() as usize;
    let mut centers = vec![rng.gen_range(0..n)];
    let mut closest: Vec<f64> = data
        .rows()
        .map(|r| sq_dist(r, data.row(centers[0])))
        .collect();
    let mut cand_d = vec![0.0; n];
    while centers.len() < k {
        let potential: f64 = closest.iter().sum();
        let mut best: Option<(usize, f64, Vec<f64>)> = None;
        for _ in 0..trials {
            let cand = if potential > 0.0 {
                let target = rng.gen::<f64>() * potential;
                let mut acc = 0.0;
                let mut pick = n - 1;
                for (i, &c) in closest.iter().enumerate() {
                    acc += c;
                    if acc > target {
                        pick = i;
                        break;
                    }
                }
                pick
            } else {
                rng.gen_range(0..n)
            };
            let c = data.row(cand);
            for (o, (r, cl)) in cand_d.iter_mut().zip(data.rows().zip(&closest)) {
                *o = sq_dist(r, c).min(*cl);
            }
            let pot: f64 = cand_d.iter().sum();
            if best.as_ref().is_none_or(|b| pot < b.1) {
                best = Some((cand, pot, cand_d.clone()));
            }
        }
        let (cand, _, dists) = best.expect("at least two trials");
        centers.push(cand);
        closest = dists;
    }
    centers
}

/// k-means labels: k-means++ seeding, then Lloyd until no label changes (at most 300
/// iterations). An emptied cluster is re-seeded with the sample farthest from its centre.
pub(crate) fn kmeans_labels<R: Rng>(data: &Data, k: usize, rng: &mut R) -> Vec<usize> {
    let (n, d) = (data.n_samples(), data.dim());
    let mut centers: Vec<f64> = kmeans_plusplus(data, k, rng)
        .into_iter()
        .flat_map(|i| data.row(i).to_vec())
        .collect();
    let mut labels = vec![usize::MAX; n];
    let mut dist = vec![0.0; n];
    for _ in 0..300 {
        let mut changed = false;
        for ((r, label), di) in data.rows().zip(labels.iter_mut()).zip(dist.iter_mut()) {
            let (best, dd) = (0..k)
                .map(|c| (c, sq_dist(r, &centers[c * d..(c + 1) * d])))
                .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
            if *label != best {
                *label = best;
                changed = true;
            }
            *di = dd;
        }
        let mut counts = vec![0usize; k];
        for &l in &labels {
            counts[l] += 1;
        }
        for c in 0..k {
            if counts[c] == 0 {
                // Give the empty cluster the worst-fitted sample of a cluster that can spare
                // one (there is one, since n >= k).
                let far = (0..n)
                    .filter(|&i| counts[labels[i]] > 1)
                    .max_by(|&a, &b| dist[a].total_cmp(&dist[b]))
                    .expect("n >= k leaves a cluster with two samples");
                counts[labels[far]] -= 1;
                labels[far] = c;
                counts[c] = 1;
                dist[far] = 0.0;
                changed = true;
            }
        }
        let mut sums = vec![0.0; k * d];
        for (r, &l) in data.rows().zip(&labels) {
            for (s, v) in sums[l * d..(l + 1) * d].iter_mut().zip(r) {
                *s += v;
            }
        }
        for c in 0..k {
            for j in 0..d {
                centers[c * d + j] = sums[c * d + j] / counts[c] as f64;
            }
        }
        if !changed {
            break;
        }
    }
    labels
}
