//! Stable seeding: never std's randomly keyed hasher.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// FNV-1a over bytes: a hash that is the same on every machine and run.
pub fn stable_hash(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The RNG of one component: seeded from the run's seed and the component's id, so adding a
/// component does not change the draws of the others.
pub fn component_rng(seed: u64, component_id: &str) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ stable_hash(component_id.as_bytes()))
}

#[cfg(test)]
mod tests {
    use rand::Rng;

    use super::*;

    #[test]
    fn seeds_are_stable() {
        // FNV-1a reference value of "a".
        assert_eq!(stable_hash(b"a"), 0xaf63_dc4c_8601_ec8c);
        let a: u64 = component_rng(1, "x").gen();
        let b: u64 = component_rng(1, "x").gen();
        let c: u64 = component_rng(1, "y").gen();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
