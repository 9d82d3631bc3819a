//! The solver's vector kernels compiled for AVX2 when the CPU has it, chosen at
//! run time, so the binary itself needs only baseline x86-64 (SSE2).
//!
//! AVX2 only widens the registers: a kernel performs the same IEEE operations in
//! the same order per value either way (Rust never fuses a multiply and an add
//! on its own), so both give the same bits. The sweep's results digest
//! (`cargo bench --bench lp -- sweep`) is the check.

use crate::numerics::isa::Isa;

/// A kernel for [`run`]: its `run` is `#[inline(always)]` (and calls only
/// `#[inline(always)]` functions), so the whole kernel is compiled into the
/// AVX2 copy. A closure would not do: its body is inlined at the compiler's
/// discretion, and a large one stays a baseline function.
pub(crate) trait Kernel {
    type Out;
    fn run(self) -> Self::Out;
}

/// Runs `kernel` compiled for AVX2 if this CPU has it, else as compiled.
#[inline(always)]
pub(crate) fn run<K: Kernel>(kernel: K) -> K::Out {
    #[cfg(target_arch = "x86_64")]
    if Isa::detect() >= Isa::Avx2 {
        #[target_feature(enable = "avx2")]
        fn wide<K: Kernel>(kernel: K) -> K::Out {
            kernel.run()
        }
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { wide(kernel) };
    }
    kernel.run()
}
