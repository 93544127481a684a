//! Run-time choice of the vector unit for the metrics' inner loops.
//!
//! Strata is built for the x86-64 baseline (SSE2), which leaves most of a modern CPU's
//! vector width unused. [`vectorised!`] compiles one generic loop three times — for the
//! baseline, AVX2 and AVX-512 — with the register's lane count `L` as a constant, and calls
//! the widest one the CPU has. The loops do the same multiplies and adds in the same order
//! on every unit (Rust never fuses them into FMAs), so results are bit-identical whichever
//! runs; `blur`'s tests check that.

/// The vector units a CPU may have beyond the x86-64 baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Vector {
    Baseline,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

/// The widest vector unit of this CPU, detected once.
pub fn vector_unit() -> Vector {
    static UNIT: std::sync::OnceLock<Vector> = std::sync::OnceLock::new();
    *UNIT.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx512f") {
                return Vector::Avx512;
            }
            if is_x86_feature_detected!("avx2") {
                return Vector::Avx2;
            }
        }
        Vector::Baseline
    })
}

/// Every unit this CPU can run, the baseline first (for tests that compare them).
pub fn available_units() -> Vec<Vector> {
    let mut units = vec![Vector::Baseline];
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx2") {
            units.push(Vector::Avx2);
        }
        if is_x86_feature_detected!("avx512f") {
            units.push(Vector::Avx512);
        }
    }
    units
}

/// `vectorised! { fn name<L>(args) -> T { body } }` defines `name(unit, args) -> T`, which
/// runs `body` compiled for `unit` with `L` its f32 lanes (4, 8 or 16). `unit` must come
/// from [`vector_unit`] or [`available_units`].
macro_rules! vectorised {
    ($(#[$meta:meta])* $vis:vis fn $name:ident<L>($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$meta])*
        // The only unsafe code in strata: calling a function compiled for a vector unit
        // after checking at run time that the CPU has it.
        #[allow(unsafe_code)]
        $vis fn $name(unit: $crate::metrics::simd::Vector, $($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn generic<const L: usize>($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            fn avx2($($arg: $ty),*) $(-> $ret)? {
                generic::<8>($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f")]
            fn avx512($($arg: $ty),*) $(-> $ret)? {
                generic::<16>($($arg),*)
            }
            match unit {
                $crate::metrics::simd::Vector::Baseline => generic::<4>($($arg),*),
                // SAFETY: `vector_unit` and `available_units` give Avx2 only when the CPU
                // reports AVX2.
                #[cfg(target_arch = "x86_64")]
                $crate::metrics::simd::Vector::Avx2 => unsafe { avx2($($arg),*) },
                // SAFETY: as above, for AVX-512F.
                #[cfg(target_arch = "x86_64")]
                $crate::metrics::simd::Vector::Avx512 => unsafe { avx512($($arg),*) },
            }
        }
    };
}

pub(crate) use vectorised;
