//! The one run-time choice of vector code: which instruction set this CPU has ([`Isa`]), and
//! [`with_simd!`], which compiles a function body for AVX-512, for AVX2 + FMA and portably and
//! calls the one the CPU runs. Every vectorised loop of the CPU kernels goes through these.

/// The instruction sets the kernels are compiled for, fastest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Isa {
    Avx512,
    /// AVX2 with FMA (the two come together on every CPU that has AVX2 and is still made).
    Avx2,
    Portable,
}

impl Isa {
    /// What this CPU runs (std caches the CPU's answer, so this costs a load).
    #[inline]
    pub(crate) fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                return Isa::Avx2;
            }
        }
        Isa::Portable
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::Portable => "portable",
        }
    }
}

/// Which vector code the kernels run on this CPU ("avx512", "avx2" or "portable").
pub fn vector_isa() -> &'static str {
    Isa::detect().name()
}

/// Defines `fn $name(args)` running `$body` compiled for AVX-512, for AVX2 + FMA or portably,
/// whichever [`Isa::detect`] finds, so that plain loops over slices vectorise (with the
/// branch-free exp of [`super::cell`] the gate loops are plain arithmetic). Inside the body the
/// const `FMA` says whether the multiply–add instruction exists: `mul_add` without it is a
/// slow library call.
macro_rules! with_simd {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) {
            #[inline(always)]
            #[allow(non_snake_case)]
            fn body<const FMA: bool>($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx2,fma")]
                fn avx512($($arg: $ty),*) { body::<true>($($arg),*) }
                #[target_feature(enable = "avx2,fma")]
                fn avx2($($arg: $ty),*) { body::<true>($($arg),*) }
                match $crate::model::kernels::simd::Isa::detect() {
                    // SAFETY: the CPU has the features `avx512` is compiled for (detected).
                    $crate::model::kernels::simd::Isa::Avx512 => return unsafe { avx512($($arg),*) },
                    // SAFETY: as above, for `avx2`.
                    $crate::model::kernels::simd::Isa::Avx2 => return unsafe { avx2($($arg),*) },
                    $crate::model::kernels::simd::Isa::Portable => {}
                }
            }
            body::<false>($($arg),*)
        }
    };
}
pub(crate) use with_simd;
