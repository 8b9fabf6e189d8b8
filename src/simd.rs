//! Proof tokens for the CPU features that the hot loops are compiled for.
//!
//! A function compiled with `#[target_feature(enable = "avx2")]` is undefined behaviour on a
//! CPU without AVX2, so no safe function may take "this CPU has AVX2" from its caller as a
//! `bool`. Instead the safe wrappers take a token: a zero-sized value whose only constructor is
//! run-time detection, so holding one *is* the proof. Safe code can copy a token it was given,
//! but cannot make one on a CPU that lacks the feature. Every `unsafe` call of a
//! feature-compiled function in the crate is guarded by one of these (docs/ARCHITECTURE.md,
//! "Unsafe code").

/// This CPU runs AVX2 and POPCNT code. Only [`Avx2::detect`] makes one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Avx2 {
    _proof: (),
}

impl Avx2 {
    /// `Some` when this CPU has AVX2 and POPCNT (never on other architectures).
    pub fn detect() -> Option<Avx2> {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("popcnt") {
            return Some(Avx2 { _proof: () });
        }
        None
    }
}

/// This CPU runs AVX-512 F + BW code with the vector population count (VPOPCNTDQ). Only
/// [`Avx512Popcnt::detect`] makes one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Avx512Popcnt {
    _proof: (),
}

impl Avx512Popcnt {
    /// `Some` when this CPU has AVX-512 F, BW and VPOPCNTDQ (never on other architectures).
    pub fn detect() -> Option<Avx512Popcnt> {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512bw")
            && std::is_x86_feature_detected!("avx512vpopcntdq")
        {
            return Some(Avx512Popcnt { _proof: () });
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_token_exists_only_where_the_cpu_has_its_features() {
        #[cfg(target_arch = "x86_64")]
        {
            assert_eq!(
                Avx2::detect().is_some(),
                std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("popcnt")
            );
            assert_eq!(
                Avx512Popcnt::detect().is_some(),
                std::is_x86_feature_detected!("avx512vpopcntdq")
                    && std::is_x86_feature_detected!("avx512bw")
            );
        }
        #[cfg(not(target_arch = "x86_64"))]
        assert!(Avx2::detect().is_none() && Avx512Popcnt::detect().is_none());
    }
}
