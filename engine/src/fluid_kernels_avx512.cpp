// The pore fluid's per-grain work eight grains at a time with AVX-512: the trilinear weights
// and their gradients (PoreFluid::weights), and the fluid force from them. Each lane does the
// scalar code's operations in its order, so both give the same bits (the angle's atan2 stays
// the C library's, lane by lane). Where a fluid step comes every DEM step (low permeability),
// these were most of the fluid stage.
#include "kernels.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <cmath>
#include <numbers>

#include "avx512_vec3.hpp"

// The same false positive as avx512_vec3.hpp's, here reported as "used uninitialized" (the
// rounding, conversion and gather intrinsics start from an undefined register).
#if !defined(__clang__)
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif

namespace vgl::engine::detail {

using namespace avx512;

namespace {

constexpr double kPi = std::numbers::pi;

// One axis of cell coordinates (pore_fluid.cpp's axis_weights): two cells, weights, d(weight)/du.
struct AxisV {
  __m256i i0, i1;
  __m512d w0, w1, dw0, dw1;
};

VGL_AVX512 AxisV axis(__m512d u, int n, bool periodic, bool drained_low, bool drained_high) {
  AxisV a;
  const __m512d c = sub(u, _mm512_set1_pd(0.5));
  a.i0 = _mm512_cvttpd_epi32(_mm512_roundscale_pd(c, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC));
  const __m512d f = sub(c, _mm512_cvtepi32_pd(a.i0));
  a.w0 = sub(_mm512_set1_pd(1.0), f);
  a.w1 = f;
  a.dw0 = _mm512_set1_pd(-1.0);
  a.dw1 = _mm512_set1_pd(1.0);
  a.i1 = _mm256_add_epi32(a.i0, _mm256_set1_epi32(1));
  const __m256i zero = _mm256_setzero_si256(), nn = _mm256_set1_epi32(n), last = _mm256_set1_epi32(n - 1);
  if (periodic) {
    a.i0 = _mm256_mask_add_epi32(a.i0, _mm256_cmplt_epi32_mask(a.i0, zero), a.i0, nn);
    a.i1 = _mm256_mask_sub_epi32(a.i1, _mm256_cmpge_epi32_mask(a.i1, nn), a.i1, nn);
    const __mmask8 out = _mm256_cmplt_epi32_mask(a.i0, zero) | _mm256_cmpge_epi32_mask(a.i0, nn) |
                         _mm256_cmplt_epi32_mask(a.i1, zero) | _mm256_cmpge_epi32_mask(a.i1, nn);
    if (out != 0) {  // beyond one wrap (not from an angle): the scalar code's modulo
      alignas(32) int i0[8], i1[8];
      _mm256_store_si256(reinterpret_cast<__m256i*>(i0), a.i0);
      _mm256_store_si256(reinterpret_cast<__m256i*>(i1), a.i1);
      for (int l = 0; l < 8; ++l) {
        if (!(out >> l & 1)) continue;
        i0[l] = ((i0[l] % n) + n) % n;
        i1[l] = ((i1[l] % n) + n) % n;
      }
      a.i0 = _mm256_load_si256(reinterpret_cast<const __m256i*>(i0));
      a.i1 = _mm256_load_si256(reinterpret_cast<const __m256i*>(i1));
    }
  } else {
    const __mmask8 low = _mm256_cmplt_epi32_mask(a.i0, zero);
    const __mmask8 high = _mm256_cmpgt_epi32_mask(a.i1, last) & static_cast<__mmask8>(~low);
    if ((low | high) != 0) {
      a.i0 = _mm256_mask_mov_epi32(_mm256_mask_mov_epi32(a.i0, low, zero), high, last);
      a.i1 = _mm256_mask_mov_epi32(_mm256_mask_mov_epi32(a.i1, low, zero), high, last);
      // The pressure's slope across the outer half-cell: falling to the back pressure where drained.
      const __m512d slope_low = _mm512_set1_pd(drained_low ? 1.0 : 0.0),
                    slope_high = _mm512_set1_pd(drained_high ? -1.0 : 0.0);
      a.dw0 = _mm512_mask_mov_pd(_mm512_mask_mov_pd(a.dw0, low, slope_low), high, slope_high);
      a.dw1 = _mm512_mask_mov_pd(_mm512_mask_mov_pd(a.dw1, low, slope_low), high, slope_high);
    }
  }
  return a;
}

VGL_AVX512 inline __m256i pick(const AxisV& a, int s) { return s ? a.i1 : a.i0; }
VGL_AVX512 inline __m512d weight(const AxisV& a, int s) { return s ? a.w1 : a.w0; }
VGL_AVX512 inline __m512d slope(const AxisV& a, int s) { return s ? a.dw1 : a.dw0; }

}  // namespace

VGL_AVX512 void fluid_weights_avx512(const fluid_detail::Grid& f, const Vec3* positions, fluid_detail::WeightBlock& out,
                                     fluid_detail::CoreBlock& core) {
  const V3 p = load_vec3s(positions);
  const __m512d w = _mm512_div_pd(mul(_mm512_set1_pd(f.n3), sub(p.z, _mm512_set1_pd(f.z0))), _mm512_set1_pd(f.height));
  const bool lat = f.drained_lateral;
  const AxisV c = axis(w, f.n3, false, f.drained_bottom, f.drained_top);
  const __m256i row = _mm256_set1_epi32(f.n1), layer = _mm256_set1_epi32(f.n1 * f.n2);
  const __m512d dwz = _mm512_set1_pd(f.dwz);
  AxisV a, b;
  __m512d du0, du1, dv0, dv1;
  __mmask8 in_core = 0;  // the lanes within the fade radius, with their sectors' share and its gradient
  __m512d fade = _mm512_set1_pd(1.0), dfade0 = _mm512_setzero_pd(), dfade1 = _mm512_setzero_pd();
  if (f.cylinder) {
    const __m512d zero = _mm512_setzero_pd(), r2 = _mm512_set1_pd(f.r2), two_n1 = _mm512_set1_pd(f.two_n1);
    const __m512d rho2 = add(mul(p.x, p.x), mul(p.y, p.y));
    const __m512d u = _mm512_div_pd(mul(_mm512_set1_pd(f.n1), rho2), r2);
    du0 = _mm512_div_pd(mul(two_n1, p.x), r2);
    du1 = _mm512_div_pd(mul(two_n1, p.y), r2);
    alignas(64) double xs[8], ys[8], theta[8];
    _mm512_store_pd(xs, p.x);
    _mm512_store_pd(ys, p.y);
    for (int l = 0; l < 8; ++l) theta[l] = std::atan2(ys[l], xs[l]);
    __m512d th = _mm512_load_pd(theta);
    th = _mm512_mask_add_pd(th, _mm512_cmp_pd_mask(th, zero, _CMP_LT_OQ), th, _mm512_set1_pd(2 * kPi));
    const __m512d two_pi = _mm512_set1_pd(2 * kPi), n2 = _mm512_set1_pd(f.n2);
    const __m512d v = _mm512_div_pd(mul(n2, th), two_pi);
    const __m512d inv = _mm512_maskz_div_pd(_mm512_cmp_pd_mask(rho2, zero, _CMP_GT_OQ), n2, mul(two_pi, rho2));
    const __m512d fade2 = _mm512_set1_pd(f.rho_fade2), two = _mm512_set1_pd(2.0);
    in_core = _mm512_cmp_pd_mask(rho2, fade2, _CMP_LT_OQ);
    if (in_core) {
      fade = _mm512_mask_div_pd(fade, in_core, rho2, fade2);
      dfade0 = _mm512_maskz_div_pd(in_core, mul(two, p.x), fade2);
      dfade1 = _mm512_maskz_div_pd(in_core, mul(two, p.y), fade2);
    }
    dv0 = mul(_mm512_xor_pd(p.y, _mm512_set1_pd(-0.0)), inv);
    dv1 = mul(p.x, inv);
    a = axis(u, f.n1, false, false, lat);
    b = axis(v, f.n2, true, lat, lat);
  } else {
    a = axis(_mm512_div_pd(mul(_mm512_set1_pd(f.n1), sub(p.x, _mm512_set1_pd(f.x0))), _mm512_set1_pd(f.lx)), f.n1, false,
             lat, lat);
    b = axis(_mm512_div_pd(mul(_mm512_set1_pd(f.n2), sub(p.y, _mm512_set1_pd(f.y0))), _mm512_set1_pd(f.ly)), f.n2, false,
             lat, lat);
    du0 = _mm512_set1_pd(f.dux);
    dv1 = _mm512_set1_pd(f.dvy);
    du1 = dv0 = _mm512_setzero_pd();
  }
  int m = 0;
  for (int kk = 0; kk < 2; ++kk)
    for (int jj = 0; jj < 2; ++jj)
      for (int ii = 0; ii < 2; ++ii, ++m) {
        const __m256i cell = _mm256_add_epi32(
            _mm256_add_epi32(_mm256_mullo_epi32(pick(c, kk), layer), _mm256_mullo_epi32(pick(b, jj), row)), pick(a, ii));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(out.cell[m]), cell);
        const __m512d ab = mul(weight(a, ii), weight(b, jj));
        const __m512d t = mul(ab, weight(c, kk));
        const __m512d gu = mul(mul(slope(a, ii), weight(b, jj)), weight(c, kk));
        const __m512d gv = mul(mul(weight(a, ii), slope(b, jj)), weight(c, kk));
        const __m512d gw = mul(ab, slope(c, kk));
        __m512d g0 = add(mul(gu, du0), mul(gv, dv0)), g1 = add(mul(gu, du1), mul(gv, dv1)), g2 = mul(gw, dwz);
        __m512d wm = t;
        if (in_core) {  // the scalar code's product rule, on the core's lanes only
          wm = _mm512_mask_mul_pd(t, in_core, fade, t);
          g0 = _mm512_mask_add_pd(g0, in_core, mul(fade, g0), mul(t, dfade0));
          g1 = _mm512_mask_add_pd(g1, in_core, mul(fade, g1), mul(t, dfade1));
          g2 = _mm512_mask_mul_pd(g2, in_core, fade, g2);
        }
        _mm512_storeu_pd(out.w[m], wm);
        _mm512_storeu_pd(out.grad[0][m], g0);
        _mm512_storeu_pd(out.grad[1][m], g1);
        _mm512_storeu_pd(out.grad[2][m], g2);
      }
  out.core_lanes = in_core;
  if (!in_core) return;
  const __m512d one_less = sub(_mm512_set1_pd(1.0), fade), minus = _mm512_set1_pd(-0.0);
  for (int kk = 0; kk < 2; ++kk) {
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(core.layer[kk]), pick(c, kk));
    const __m512d cw = weight(c, kk);
    _mm512_storeu_pd(core.w[kk], mul(one_less, cw));
    _mm512_storeu_pd(core.grad[0][kk], mul(_mm512_xor_pd(dfade0, minus), cw));
    _mm512_storeu_pd(core.grad[1][kk], mul(_mm512_xor_pd(dfade1, minus), cw));
    _mm512_storeu_pd(core.grad[2][kk], mul(mul(one_less, slope(c, kk)), dwz));
  }
}

VGL_AVX512 void fluid_forces_avx512(const fluid_detail::WeightBlock& wt, const fluid_detail::CoreBlock& core,
                                    const double* pressure, const double* porosity, const double* core_pressure,
                                    const double* core_porosity, const double* radius, Vec3* force) {
  V3 grad{_mm512_setzero_pd(), _mm512_setzero_pd(), _mm512_setzero_pd()};
  __m512d nloc = _mm512_setzero_pd();
  for (int m = 0; m < 8; ++m) {
    const __m256i cell = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(wt.cell[m]));
    const __m512d p = _mm512_i32gather_pd(cell, pressure, 8);
    grad.x = add(grad.x, mul(_mm512_loadu_pd(wt.grad[0][m]), p));
    grad.y = add(grad.y, mul(_mm512_loadu_pd(wt.grad[1][m]), p));
    grad.z = add(grad.z, mul(_mm512_loadu_pd(wt.grad[2][m]), p));
    nloc = add(nloc, mul(_mm512_loadu_pd(wt.w[m]), _mm512_i32gather_pd(cell, porosity, 8)));
  }
  if (const __mmask8 in_core = wt.core_lanes) {  // the layers' core shares, on their lanes only
    const __m512d zero = _mm512_setzero_pd();
    for (int kk = 0; kk < 2; ++kk) {
      const __m256i layer = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(core.layer[kk]));
      const __m512d p = _mm512_mask_i32gather_pd(zero, in_core, layer, core_pressure, 8);
      const __m512d n = _mm512_mask_i32gather_pd(zero, in_core, layer, core_porosity, 8);
      grad.x = _mm512_mask_add_pd(grad.x, in_core, grad.x, mul(_mm512_loadu_pd(core.grad[0][kk]), p));
      grad.y = _mm512_mask_add_pd(grad.y, in_core, grad.y, mul(_mm512_loadu_pd(core.grad[1][kk]), p));
      grad.z = _mm512_mask_add_pd(grad.z, in_core, grad.z, mul(_mm512_loadu_pd(core.grad[2][kk]), p));
      nloc = _mm512_mask_add_pd(nloc, in_core, nloc, mul(_mm512_loadu_pd(core.w[kk]), n));
    }
  }
  const __m512d r = _mm512_loadu_pd(radius);
  const __m512d vol = mul(mul(mul(_mm512_set1_pd(4.0 / 3.0 * kPi), r), r), r);
  const __m512d s = _mm512_div_pd(_mm512_xor_pd(vol, _mm512_set1_pd(-0.0)), sub(_mm512_set1_pd(1.0), nloc));
  store_vec3s(force, mul(grad, s));
}

}  // namespace vgl::engine::detail

#else  // not x86-64 with GCC or Clang: the scalar loops run everywhere

namespace vgl::engine::detail {
void fluid_weights_avx512(const fluid_detail::Grid&, const Vec3*, fluid_detail::WeightBlock&, fluid_detail::CoreBlock&) {}
void fluid_forces_avx512(const fluid_detail::WeightBlock&, const fluid_detail::CoreBlock&, const double*, const double*,
                         const double*, const double*, const double*, Vec3*) {}
}  // namespace vgl::engine::detail

#endif
