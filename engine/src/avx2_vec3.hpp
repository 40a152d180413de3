#pragma once
// Internal to the engine's AVX2 kernels: four Vec3 at a time in three registers (x, y, z),
// loaded and stored whole or read by index, and the Vec3 operations in vec3.hpp's order.
// The AVX-512 kernels' twin (avx512_vec3.hpp) for CPUs without AVX-512 (AMD before Zen 4, most
// Intel desktops). Include only from files whose functions carry VGL_AVX2.
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>

#include <cstdint>

#include "vgl/engine/vec3.hpp"

// GCC 12's gathers start from _mm256_undefined_pd(), which it then reports as "may be used
// uninitialized" wherever they are inlined: the false positive avx512_vec3.hpp also silences.
#if !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

// AVX2 without FMA: a fused multiply-add would round once where the scalar kernel rounds twice.
#define VGL_AVX2 __attribute__((target("avx2")))

namespace vgl::engine::detail::avx2 {

struct V3 {
  __m256d x, y, z;
};

// Four Vec3 (x0 y0 z0 x1 | y1 z1 x2 y2 | z2 x3 y3 z3) to and from registers of x, y and z: three
// lane swaps and three in-lane shuffles or blends each way.
VGL_AVX2 inline V3 load_vec3s(const Vec3* p) {
  const double* d = &p->x;
  const __m256d m0 = _mm256_loadu_pd(d), m1 = _mm256_loadu_pd(d + 4), m2 = _mm256_loadu_pd(d + 8);
  const __m256d a = _mm256_permute2f128_pd(m0, m1, 0x30);  // x0 y0 | x2 y2
  const __m256d b = _mm256_permute2f128_pd(m0, m2, 0x21);  // z0 x1 | z2 x3
  const __m256d c = _mm256_permute2f128_pd(m1, m2, 0x30);  // y1 z1 | y3 z3
  return {_mm256_blend_pd(a, b, 0b1010), _mm256_shuffle_pd(a, c, 0b0101), _mm256_blend_pd(b, c, 0b1010)};
}

VGL_AVX2 inline void store_vec3s(Vec3* p, const V3& v) {
  double* d = &p->x;
  const __m256d a = _mm256_shuffle_pd(v.x, v.y, 0b0000);  // x0 y0 | x2 y2
  const __m256d b = _mm256_blend_pd(v.z, v.x, 0b1010);    // z0 x1 | z2 x3
  const __m256d c = _mm256_shuffle_pd(v.y, v.z, 0b1111);  // y1 z1 | y3 z3
  _mm256_storeu_pd(d, _mm256_permute2f128_pd(a, b, 0x20));
  _mm256_storeu_pd(d + 4, _mm256_permute2f128_pd(c, a, 0x30));
  _mm256_storeu_pd(d + 8, _mm256_permute2f128_pd(b, c, 0x31));
}

// The grains' Vec3 at four indices: each one's x y z in one masked load (the fourth lane is
// not read, so the last grain does not read past its array), then a 4x3 transpose. On Zen 3
// this beats three gathers.
VGL_AVX2 inline V3 load_vec3s_at(const Vec3* base, const std::uint32_t* index) {
  const __m256i xyz = _mm256_setr_epi64x(-1, -1, -1, 0);
  const __m256d r0 = _mm256_maskload_pd(&base[index[0]].x, xyz), r1 = _mm256_maskload_pd(&base[index[1]].x, xyz);
  const __m256d r2 = _mm256_maskload_pd(&base[index[2]].x, xyz), r3 = _mm256_maskload_pd(&base[index[3]].x, xyz);
  const __m256d t0 = _mm256_unpacklo_pd(r0, r1), t1 = _mm256_unpackhi_pd(r0, r1);  // x0 x1 | z0 z1, y0 y1 | 0 0
  const __m256d t2 = _mm256_unpacklo_pd(r2, r3), t3 = _mm256_unpackhi_pd(r2, r3);
  return {_mm256_permute2f128_pd(t0, t2, 0x20), _mm256_permute2f128_pd(t1, t3, 0x20),
          _mm256_permute2f128_pd(t0, t2, 0x31)};
}

// A mask is a register of all-ones or all-zero lanes (a comparison's result); bits() packs it.
VGL_AVX2 inline int bits(__m256d m) { return _mm256_movemask_pd(m); }
VGL_AVX2 inline __m256d cmp_lt(__m256d a, __m256d b) { return _mm256_cmp_pd(a, b, _CMP_LT_OQ); }
VGL_AVX2 inline __m256d cmp_gt(__m256d a, __m256d b) { return _mm256_cmp_pd(a, b, _CMP_GT_OQ); }
VGL_AVX2 inline __m256d blend(__m256d m, __m256d a, __m256d b) { return _mm256_blendv_pd(b, a, m); }  // m ? a : b
VGL_AVX2 inline __m256d keep(__m256d m, __m256d a) { return _mm256_and_pd(m, a); }                    // m ? a : +0

VGL_AVX2 inline __m256d add(__m256d a, __m256d b) { return _mm256_add_pd(a, b); }
VGL_AVX2 inline __m256d sub(__m256d a, __m256d b) { return _mm256_sub_pd(a, b); }
VGL_AVX2 inline __m256d mul(__m256d a, __m256d b) { return _mm256_mul_pd(a, b); }
VGL_AVX2 inline V3 add(const V3& a, const V3& b) { return {add(a.x, b.x), add(a.y, b.y), add(a.z, b.z)}; }
VGL_AVX2 inline V3 sub(const V3& a, const V3& b) { return {sub(a.x, b.x), sub(a.y, b.y), sub(a.z, b.z)}; }
VGL_AVX2 inline V3 mul(const V3& a, __m256d s) { return {mul(a.x, s), mul(a.y, s), mul(a.z, s)}; }
// As vec3.hpp: (a.x b.x + a.y b.y) + a.z b.z, and the same cross product.
VGL_AVX2 inline __m256d dot(const V3& a, const V3& b) { return add(add(mul(a.x, b.x), mul(a.y, b.y)), mul(a.z, b.z)); }
VGL_AVX2 inline V3 cross(const V3& a, const V3& b) {
  return {sub(mul(a.y, b.z), mul(a.z, b.y)), sub(mul(a.z, b.x), mul(a.x, b.z)), sub(mul(a.x, b.y), mul(a.y, b.x))};
}
VGL_AVX2 inline V3 select(__m256d m, const V3& a, const V3& b) {
  return {blend(m, a.x, b.x), blend(m, a.y, b.y), blend(m, a.z, b.z)};
}
VGL_AVX2 inline V3 keep(__m256d m, const V3& a) { return {keep(m, a.x), keep(m, a.y), keep(m, a.z)}; }

}  // namespace vgl::engine::detail::avx2

#endif
