//! The latent noise of a sampling generator ([`super::ModelConfig::noise_dim`]): ε ~ N(0, I),
//! one draw per interaction episode, from the crate's own deterministic stream, so that a draw
//! is named by numbers (a seed, a draw index, an episode) and repeats on every machine.

use crate::rng::Rng;

/// Labels the latent's streams apart from every other use of a seed.
const LATENT: u64 = 0x001A_7E57;

/// One latent per row for `rows` rollouts as a [rows, d] tensor on `device` (None for a
/// deterministic generator, `d` = 0, and then nothing is drawn from `rng`).
pub fn tensor(d: usize, rows: usize, rng: &mut Rng, device: &burn::tensor::Device) -> Option<burn::tensor::Tensor<2>> {
    (d > 0).then(|| {
        let v: Vec<f32> = (0..rows).flat_map(|_| draw(d, rng)).collect();
        burn::tensor::Tensor::from_data(burn::tensor::TensorData::new(v, [rows, d]), device)
    })
}

/// `d` standard normal values from `rng`.
pub fn draw(d: usize, rng: &mut Rng) -> Vec<f32> {
    (0..d).map(|_| rng.normal() as f32).collect()
}

/// The latent of draw `index` under `seed` for the episode `episode` (e.g. a sample's name as
/// numbers): independent of which other episodes are drawn, so a sample keeps its draw whatever
/// else is evaluated with it. Empty for a deterministic generator (`d` = 0).
pub fn for_episode(d: usize, seed: u64, index: u64, episode: u64) -> Vec<f32> {
    if d == 0 {
        return Vec::new();
    }
    draw(d, &mut Rng::derive(seed, &[LATENT, index, episode]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_draw_is_named_by_its_numbers_and_is_standard_normal() {
        assert!(for_episode(0, 1, 0, 7).is_empty());
        assert_eq!(for_episode(16, 1, 3, 7), for_episode(16, 1, 3, 7));
        assert_ne!(for_episode(16, 1, 3, 7), for_episode(16, 1, 4, 7), "another draw");
        assert_ne!(for_episode(16, 1, 3, 7), for_episode(16, 2, 3, 7), "another seed");
        assert_ne!(for_episode(16, 1, 3, 7), for_episode(16, 1, 3, 8), "another episode");
        // Over many episodes: mean 0, variance 1 (within 5 standard errors).
        let v: Vec<f64> = (0..2000).flat_map(|e| for_episode(8, 5, 0, e)).map(f64::from).collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 5.0 / n.sqrt(), "mean {mean}");
        assert!((var - 1.0).abs() < 5.0 * (2.0 / n).sqrt(), "variance {var}");
    }
}
