#pragma once
// Internal to the engine's AVX-512 kernels: eight Vec3 at a time in three registers (x, y, z),
// loaded and stored whole or read by index, and the Vec3 operations in vec3.hpp's order.
// Include only from files whose functions carry VGL_AVX512.
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>

#include <cstdint>

#include "vgl/engine/vec3.hpp"

// GCC 12's AVX-512 intrinsics start from _mm512_undefined_pd(), which it then reports as
// "may be used uninitialized" wherever they are inlined: a known false positive.
#if !defined(__clang__)  // clang has no such warning (and warns of the unknown name)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#define VGL_AVX512 __attribute__((target("avx512f,avx512vl,avx512bw,avx512dq")))

namespace vgl::engine::detail::avx512 {

// Eight Vec3 (24 doubles, x0 y0 z0 x1 ...) to and from three registers of x, y and z. Each
// output takes two two-source permutes; the tables were generated and checked by script.
alignas(64) constexpr long long kStoreXY[3][8] = {
    {0, 8, 0, 1, 9, 0, 2, 10}, {0, 3, 11, 0, 4, 12, 0, 5}, {13, 0, 6, 14, 0, 7, 15, 0}};
alignas(64) constexpr long long kStoreZ[3][8] = {
    {0, 1, 8, 3, 4, 9, 6, 7}, {10, 1, 2, 11, 4, 5, 12, 7}, {0, 13, 2, 3, 14, 5, 6, 15}};
alignas(64) constexpr long long kLoad01[3][8] = {
    {0, 3, 6, 9, 12, 15, 0, 0}, {1, 4, 7, 10, 13, 0, 0, 0}, {2, 5, 8, 11, 14, 0, 0, 0}};
alignas(64) constexpr long long kLoad2[3][8] = {
    {0, 1, 2, 3, 4, 5, 10, 13}, {0, 1, 2, 3, 4, 8, 11, 14}, {0, 1, 2, 3, 4, 9, 12, 15}};

struct V3 {
  __m512d x, y, z;
};

VGL_AVX512 inline __m512i table(const long long (&t)[8]) { return _mm512_load_si512(t); }

VGL_AVX512 inline V3 load_vec3s(const Vec3* p) {
  const double* d = &p->x;
  const __m512d m0 = _mm512_loadu_pd(d), m1 = _mm512_loadu_pd(d + 8), m2 = _mm512_loadu_pd(d + 16);
  V3 v;
  v.x = _mm512_permutex2var_pd(_mm512_permutex2var_pd(m0, table(kLoad01[0]), m1), table(kLoad2[0]), m2);
  v.y = _mm512_permutex2var_pd(_mm512_permutex2var_pd(m0, table(kLoad01[1]), m1), table(kLoad2[1]), m2);
  v.z = _mm512_permutex2var_pd(_mm512_permutex2var_pd(m0, table(kLoad01[2]), m1), table(kLoad2[2]), m2);
  return v;
}

VGL_AVX512 inline void store_vec3s(Vec3* p, const V3& v) {
  double* d = &p->x;
  for (int o = 0; o < 3; ++o)
    _mm512_storeu_pd(d + 8 * o, _mm512_permutex2var_pd(_mm512_permutex2var_pd(v.x, table(kStoreXY[o]), v.y),
                                                       table(kStoreZ[o]), v.z));
}

// The grains' Vec3 at eight indices: each one's x y z by a masked load (the fourth lane is not
// read, so the last grain does not read past its array), then an 8x3 transpose. Zen 5: 11-22%
// faster than three gathers (docs/benchmarks.md).
alignas(64) constexpr long long kPairLanes[2][8] = {{0, 1, 8, 9, 4, 5, 12, 13}, {2, 3, 10, 11, 6, 7, 14, 15}};
VGL_AVX512 inline __m512d load_two_vec3s(const Vec3* a, const Vec3* b) {  // x y z _ | x y z _
  return _mm512_insertf64x4(_mm512_zextpd256_pd512(_mm256_maskz_loadu_pd(0x7, &a->x)),
                            _mm256_maskz_loadu_pd(0x7, &b->x), 1);
}
VGL_AVX512 inline V3 load_vec3s_at(const Vec3* base, const std::uint32_t* index) {
  const __m512d r04 = load_two_vec3s(base + index[0], base + index[4]);
  const __m512d r15 = load_two_vec3s(base + index[1], base + index[5]);
  const __m512d r26 = load_two_vec3s(base + index[2], base + index[6]);
  const __m512d r37 = load_two_vec3s(base + index[3], base + index[7]);
  const __m512d xz01 = _mm512_unpacklo_pd(r04, r15), y01 = _mm512_unpackhi_pd(r04, r15);  // x0 x1 z0 z1 x4 x5 z4 z5
  const __m512d xz23 = _mm512_unpacklo_pd(r26, r37), y23 = _mm512_unpackhi_pd(r26, r37);
  return {_mm512_permutex2var_pd(xz01, table(kPairLanes[0]), xz23),
          _mm512_permutex2var_pd(y01, table(kPairLanes[0]), y23),
          _mm512_permutex2var_pd(xz01, table(kPairLanes[1]), xz23)};
}

VGL_AVX512 inline __m512d add(__m512d a, __m512d b) { return _mm512_add_pd(a, b); }
VGL_AVX512 inline __m512d sub(__m512d a, __m512d b) { return _mm512_sub_pd(a, b); }
VGL_AVX512 inline __m512d mul(__m512d a, __m512d b) { return _mm512_mul_pd(a, b); }
VGL_AVX512 inline V3 add(const V3& a, const V3& b) { return {add(a.x, b.x), add(a.y, b.y), add(a.z, b.z)}; }
VGL_AVX512 inline V3 sub(const V3& a, const V3& b) { return {sub(a.x, b.x), sub(a.y, b.y), sub(a.z, b.z)}; }
VGL_AVX512 inline V3 mul(const V3& a, __m512d s) { return {mul(a.x, s), mul(a.y, s), mul(a.z, s)}; }
// As vec3.hpp: (a.x b.x + a.y b.y) + a.z b.z, and the same cross product.
VGL_AVX512 inline __m512d dot(const V3& a, const V3& b) {
  return add(add(mul(a.x, b.x), mul(a.y, b.y)), mul(a.z, b.z));
}
VGL_AVX512 inline V3 cross(const V3& a, const V3& b) {
  return {sub(mul(a.y, b.z), mul(a.z, b.y)), sub(mul(a.z, b.x), mul(a.x, b.z)), sub(mul(a.x, b.y), mul(a.y, b.x))};
}
VGL_AVX512 inline V3 select(__mmask8 m, const V3& a, const V3& b) {  // lanes of m from a, others from b
  return {_mm512_mask_blend_pd(m, b.x, a.x), _mm512_mask_blend_pd(m, b.y, a.y), _mm512_mask_blend_pd(m, b.z, a.z)};
}
VGL_AVX512 inline V3 keep(__mmask8 m, const V3& a) {  // lanes of m, zero elsewhere
  return {_mm512_maskz_mov_pd(m, a.x), _mm512_maskz_mov_pd(m, a.y), _mm512_maskz_mov_pd(m, a.z)};
}

}  // namespace vgl::engine::detail::avx512

#endif
