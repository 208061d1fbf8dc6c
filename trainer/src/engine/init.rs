//! Seeded weight initialisation.
//!
//! Uniform weights with standard deviation `gain / √fan_in`. For the sparse binary first
//! layer of MazeBase networks the fan-in that matters is the number of active inputs, not the
//! width of the vector, so callers pass it explicitly.
use hgr_core::nn::Linear;
use hgr_core::rng::Pcg32;

/// Fills `layer` with uniform values of standard deviation `gain / √fan_in`.
pub fn uniform<const IN: usize, const OUT: usize>(
    layer: &mut Linear<IN, OUT>,
    fan_in: usize,
    gain: f32,
    rng: &mut Pcg32,
) {
    let bound = gain * (3.0 / fan_in.max(1) as f32).sqrt();
    for w in layer.as_mut_slice() {
        *w = (rng.next_f32() * 2.0 - 1.0) * bound;
    }
}
