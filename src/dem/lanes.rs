//! The lane abstraction the contact law is written over: [`Real`], a real number per lane
//! (implemented here for `f64`, one contact, and in `dem::simd` for four lanes), and [`V3`], a
//! 3-vector per lane. A leaf module: `contact` and `simd` both build on it.

use std::ops::{Add, Div, Mul, Neg, Sub};

use nalgebra::Vector3;

/// A real number per lane: one contact (`f64`) or several side by side. Comparisons give a
/// [`Real::Mask`]; a branch of the one-contact law is a select of both computed sides.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// Per-lane truth values.
    type Mask: Copy;
    /// Contacts side by side.
    const LANES: usize;
    /// Every lane `x`.
    fn splat(x: f64) -> Self;
    /// Lane `l` is `f(l)`.
    fn from_fn(f: impl Fn(usize) -> f64) -> Self;
    /// Lane `l`.
    fn lane(self, l: usize) -> f64;
    /// The first `LANES` values of `s` (panics when shorter).
    fn load(s: &[f64]) -> Self;
    /// Writes the lanes to the first `LANES` values of `s` (panics when shorter).
    fn store(self, s: &mut [f64]);
    /// The vectors `a[at[l]]` of the lanes (`at` has `LANES` indices, checked).
    #[inline(always)]
    fn gather3(a: &[Vector3<f64>], at: &[usize]) -> V3<Self> {
        V3::from_fn(|l| a[at[l]])
    }
    /// Square root per lane.
    fn sqrt(self) -> Self;
    /// `if self > o { self } else { o }` per lane (`maxpd`: `o` where either is NaN).
    fn max(self, o: Self) -> Self;
    /// `self < o` (false where either is NaN).
    fn lt(self, o: Self) -> Self::Mask;
    /// `self > o` (false where either is NaN).
    fn gt(self, o: Self) -> Self::Mask;
    /// `self != o` as Rust has it (true where either is NaN).
    fn ne(self, o: Self) -> Self::Mask;
    /// `a` where `m`, else `b`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// `self` where `m`, else +0.
    fn keep(self, m: Self::Mask) -> Self;
    /// `a && b` per lane.
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `a && !b` per lane.
    fn and_not(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// Whether any lane is true.
    fn any(m: Self::Mask) -> bool;
}

/// One contact: the reference.
impl Real for f64 {
    type Mask = bool;
    const LANES: usize = 1;
    #[inline(always)]
    fn splat(x: f64) -> f64 {
        x
    }
    #[inline(always)]
    fn from_fn(f: impl Fn(usize) -> f64) -> f64 {
        f(0)
    }
    #[inline(always)]
    fn lane(self, _: usize) -> f64 {
        self
    }
    #[inline(always)]
    fn load(s: &[f64]) -> f64 {
        s[0]
    }
    #[inline(always)]
    fn store(self, s: &mut [f64]) {
        s[0] = self;
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn max(self, o: f64) -> f64 {
        if self > o { self } else { o }
    }
    #[inline(always)]
    fn lt(self, o: f64) -> bool {
        self < o
    }
    #[inline(always)]
    fn gt(self, o: f64) -> bool {
        self > o
    }
    #[inline(always)]
    fn ne(self, o: f64) -> bool {
        self != o
    }
    #[inline(always)]
    fn select(m: bool, a: f64, b: f64) -> f64 {
        if m { a } else { b }
    }
    #[inline(always)]
    fn keep(self, m: bool) -> f64 {
        if m { self } else { 0.0 }
    }
    #[inline(always)]
    fn and(a: bool, b: bool) -> bool {
        a & b
    }
    #[inline(always)]
    fn and_not(a: bool, b: bool) -> bool {
        a & !b
    }
    #[inline(always)]
    fn any(m: bool) -> bool {
        m
    }
}

/// A 3-vector per lane, one [`Real`] per component.
#[derive(Clone, Copy, Debug)]
pub struct V3<R> {
    /// x components.
    pub x: R,
    /// y components.
    pub y: R,
    /// z components.
    pub z: R,
}

impl<R: Real> V3<R> {
    /// Every lane `v`.
    #[inline(always)]
    pub fn splat(v: &Vector3<f64>) -> V3<R> {
        V3 {
            x: R::splat(v.x),
            y: R::splat(v.y),
            z: R::splat(v.z),
        }
    }

    /// Lane `l` is `f(l)`.
    #[inline(always)]
    pub fn from_fn(f: impl Fn(usize) -> Vector3<f64>) -> V3<R> {
        V3 {
            x: R::from_fn(|l| f(l).x),
            y: R::from_fn(|l| f(l).y),
            z: R::from_fn(|l| f(l).z),
        }
    }

    /// Lane `l`.
    #[inline(always)]
    pub fn lane(&self, l: usize) -> Vector3<f64> {
        Vector3::new(self.x.lane(l), self.y.lane(l), self.z.lane(l))
    }

    /// Every lane zero.
    #[inline(always)]
    pub fn zero() -> V3<R> {
        V3::splat(&Vector3::zeros())
    }

    /// Component times a per-lane scalar (nalgebra's `v * s`).
    #[inline(always)]
    pub fn scale(self, s: R) -> V3<R> {
        V3 {
            x: self.x * s,
            y: self.y * s,
            z: self.z * s,
        }
    }

    /// nalgebra's 3-vector dot: (x x' + y y') + z z'.
    #[inline(always)]
    pub fn dot(self, o: V3<R>) -> R {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// nalgebra's cross product.
    #[inline(always)]
    pub fn cross(self, b: V3<R>) -> V3<R> {
        V3 {
            x: self.y * b.z - self.z * b.y,
            y: self.z * b.x - self.x * b.z,
            z: self.x * b.y - self.y * b.x,
        }
    }

    /// `a` where `m`, else `b`, per lane.
    #[inline(always)]
    pub fn select(m: R::Mask, a: V3<R>, b: V3<R>) -> V3<R> {
        V3 {
            x: R::select(m, a.x, b.x),
            y: R::select(m, a.y, b.y),
            z: R::select(m, a.z, b.z),
        }
    }

    /// Zero in the lanes where `m` is false.
    #[inline(always)]
    pub fn keep(self, m: R::Mask) -> V3<R> {
        V3 {
            x: self.x.keep(m),
            y: self.y.keep(m),
            z: self.z.keep(m),
        }
    }
}

impl<R: Real> Add for V3<R> {
    type Output = V3<R>;
    #[inline(always)]
    fn add(self, o: V3<R>) -> V3<R> {
        V3 {
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
        }
    }
}

impl<R: Real> Sub for V3<R> {
    type Output = V3<R>;
    #[inline(always)]
    fn sub(self, o: V3<R>) -> V3<R> {
        V3 {
            x: self.x - o.x,
            y: self.y - o.y,
            z: self.z - o.z,
        }
    }
}

impl<R: Real> Neg for V3<R> {
    type Output = V3<R>;
    #[inline(always)]
    fn neg(self) -> V3<R> {
        V3 {
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }
}

impl From<Vector3<f64>> for V3<f64> {
    #[inline(always)]
    fn from(v: Vector3<f64>) -> V3<f64> {
        V3 {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

impl From<V3<f64>> for Vector3<f64> {
    #[inline(always)]
    fn from(v: V3<f64>) -> Vector3<f64> {
        Vector3::new(v.x, v.y, v.z)
    }
}
