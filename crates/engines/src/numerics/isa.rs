//! Run-time choice of the vector instruction set: the engines' kernels are
//! compiled for each and [`Isa::detect`] picks the widest this CPU has.

use std::sync::OnceLock;

/// Instruction sets the kernels are compiled for, narrowest first (chosen at
/// run time, so the binary needs no `-C target-cpu`). A kernel performs the
/// same IEEE operations in the same order per lane on each (no fused
/// multiply-add), so all give identical bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    Scalar,
    /// 8 lanes in two 256-bit registers.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// 16 lanes in two 512-bit registers; AVX-512DQ vectorises the 64-bit
    /// multiplies of the random-number generator.
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Isa {
    /// The widest instruction set this CPU has (detected once).
    #[inline]
    pub fn detect() -> Isa {
        static WIDEST: OnceLock<Isa> = OnceLock::new();
        *WIDEST.get_or_init(|| *Isa::available().last().expect("scalar is always available"))
    }

    /// Every instruction set this CPU has, narrowest first.
    pub fn available() -> Vec<Isa> {
        #[allow(unused_mut)]
        let mut v = vec![Isa::Scalar];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                v.push(Isa::Avx2);
            }
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512dq")
            {
                v.push(Isa::Avx512);
            }
        }
        v
    }
}
