//! The crate's one SIMD vocabulary: vectors of eight f32 ([`Lanes`]) over three instruction
//! sets, and running a computation on the best of them.
//!
//! The workspace forbids `unsafe`, and the crate is compiled for baseline x86-64 (SSE2), so the
//! AVX2 + FMA code comes from `pulp`: [`Avx2`] carries pulp's `V3` token (detected at run time)
//! and [`Avx2::run`] (or [`dispatch`]) executes a computation inside `V3::vectorize`, which
//! compiles it with those target features enabled. Everything it calls must be
//! `#[inline(always)]` to be compiled in that context too. (pulp's own `Arch::new()` only ever
//! picks `V3` with pulp's `x86-v3` feature, which the tree builds without; enabling it would
//! rebuild gemm and burn-flex, so the token is used directly.)
//!
//! Two plain fallbacks over `[f32; 8]`, for machines without AVX2 + FMA, differ in one thing,
//! on purpose:
//!
//! - [`Plain`] multiplies and adds with one rounding (`f32::mul_add`), as [`Avx2`] does, so both
//!   give the same bits: the training kernels ([`crate::fast`]'s products) need that, since a
//!   seed fixes a training bit for bit whatever the CPU. Both are [`Fused`].
//! - [`Portable`] multiplies and adds separately: without FMA in the target `mul_add` is a libm
//!   call per value, too slow for the streamer ([`crate::stream`]), whose outputs are compared
//!   within a tolerance, not by bits.

use std::array;

/// f32 lanes per vector (one AVX register).
pub(crate) const LANES: usize = 8;

/// One vector in memory.
pub(crate) type Tile = [f32; LANES];

/// An instruction set for the kernels: vectors of [`LANES`] f32 and a scalar multiply-add.
pub(crate) trait Lanes: Copy {
    type V: Copy;
    fn splat(self, x: f32) -> Self::V;
    #[inline(always)]
    fn zero(self) -> Self::V {
        self.splat(0.0)
    }
    fn load(self, x: &Tile) -> Self::V;
    fn store(self, v: Self::V, out: &mut Tile);
    fn add(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a · b + c`: one rounding on [`Fused`] lanes, two on [`Portable`].
    fn madd(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// `a · b + c` on scalars, rounded as [`Lanes::madd`] rounds.
    fn madd1(self, a: f32, b: f32, c: f32) -> f32;
}

/// Lanes whose multiply-add rounds once: every [`Fused`] instruction set computes the same bits.
pub(crate) trait Fused: Lanes {}

/// AVX2 + FMA through pulp's `V3` token.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx2(pulp::x86::V3);

#[cfg(target_arch = "x86_64")]
impl Avx2 {
    /// The token, when this CPU has AVX2 and FMA.
    pub(crate) fn detect() -> Option<Self> {
        pulp::x86::V3::try_new().map(Self)
    }

    /// Runs `f` compiled with AVX2 and FMA enabled (see the module docs). `f` must be an
    /// `#[inline(always)]` closure: LLVM inlines a target-feature intrinsic only into a function
    /// that has the feature, so every function between `vectorize`'s and the kernels' must be
    /// inlined first (measured: without the attribute a streamer's push took 120 µs, every
    /// vector operation a call).
    #[inline(always)]
    pub(crate) fn run<R>(self, f: impl FnOnce(Self) -> R) -> R {
        self.0.vectorize(
            #[inline(always)]
            move || f(self),
        )
    }
}

#[cfg(target_arch = "x86_64")]
impl Lanes for Avx2 {
    type V = pulp::f32x8;

    #[inline(always)]
    fn splat(self, x: f32) -> Self::V {
        pulp::Simd::splat_f32s(self.0, x)
    }

    // By reference, not `pulp::cast` by value: with debug assertions on the by-value cast goes
    // through a stack slot, a store and a reload per vector (measured on the streamer: the
    // products took 5.6 µs a push instead of 3.2).
    #[inline(always)]
    fn load(self, x: &Tile) -> Self::V {
        *pulp::bytemuck::cast_ref(x)
    }

    #[inline(always)]
    fn store(self, v: Self::V, out: &mut Tile) {
        *pulp::bytemuck::cast_mut(out) = v;
    }

    #[inline(always)]
    fn add(self, a: Self::V, b: Self::V) -> Self::V {
        pulp::Simd::add_f32s(self.0, a, b)
    }

    #[inline(always)]
    fn madd(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        pulp::Simd::mul_add_f32s(self.0, a, b, c)
    }

    #[inline(always)]
    fn madd1(self, a: f32, b: f32, c: f32) -> f32 {
        // Inside `run` this is one vfmadd (and vectorises); outside it would be a libm call.
        a.mul_add(b, c)
    }
}

#[cfg(target_arch = "x86_64")]
impl Fused for Avx2 {}

/// Plain arrays with fused arithmetic (`f32::mul_add`): the training kernels' path without
/// AVX2 + FMA, the same bits as [`Avx2`] (and the reference the tests hold it to).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Plain;

impl Lanes for Plain {
    type V = Tile;

    #[inline(always)]
    fn splat(self, x: f32) -> Tile {
        [x; LANES]
    }

    #[inline(always)]
    fn load(self, x: &Tile) -> Tile {
        *x
    }

    #[inline(always)]
    fn store(self, v: Tile, out: &mut Tile) {
        *out = v;
    }

    #[inline(always)]
    fn add(self, a: Tile, b: Tile) -> Tile {
        array::from_fn(|i| a[i] + b[i])
    }

    #[inline(always)]
    fn madd(self, a: Tile, b: Tile, c: Tile) -> Tile {
        array::from_fn(|i| a[i].mul_add(b[i], c[i]))
    }

    #[inline(always)]
    fn madd1(self, a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

impl Fused for Plain {}

/// Plain Rust over `[f32; 8]` with separate multiply and add: what SSE2 gives, without FMA
/// (the streamer's path without AVX2 + FMA).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Portable;

impl Lanes for Portable {
    type V = Tile;

    #[inline(always)]
    fn splat(self, x: f32) -> Tile {
        [x; LANES]
    }

    #[inline(always)]
    fn load(self, x: &Tile) -> Tile {
        *x
    }

    #[inline(always)]
    fn store(self, v: Tile, out: &mut Tile) {
        *out = v;
    }

    #[inline(always)]
    fn add(self, a: Tile, b: Tile) -> Tile {
        array::from_fn(|i| a[i] + b[i])
    }

    #[inline(always)]
    fn madd(self, a: Tile, b: Tile, c: Tile) -> Tile {
        array::from_fn(|i| a[i] * b[i] + c[i])
    }

    #[inline(always)]
    fn madd1(self, a: f32, b: f32, c: f32) -> f32 {
        // Not `mul_add`: without FMA in the target that is a call into libm per value.
        a * b + c
    }
}

/// A computation generic over the [`Fused`] lanes it runs on (see [`dispatch`]).
pub(crate) trait Op {
    type Out;
    fn run<L: Fused>(self, l: L) -> Self::Out;
}

#[cfg(target_arch = "x86_64")]
struct OnAvx2<O>(O, Avx2);

#[cfg(target_arch = "x86_64")]
impl<O: Op> pulp::NullaryFnOnce for OnAvx2<O> {
    type Output = O::Out;
    #[inline(always)]
    fn call(self) -> O::Out {
        self.0.run(self.1)
    }
}

/// Whether [`dispatch`] runs on [`Avx2`] here (AVX2+FMA detected at run time).
pub(crate) fn vectorised() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        Avx2::detect().is_some()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs `op` on [`Avx2`] (compiled with AVX2+FMA enabled) when the CPU has them, else on
/// [`Plain`]: the same bits either way.
pub(crate) fn dispatch<O: Op>(op: O) -> O::Out {
    #[cfg(target_arch = "x86_64")]
    if let Some(avx) = Avx2::detect() {
        return avx.0.vectorize(OnAvx2(op, avx));
    }
    op.run(Plain)
}
