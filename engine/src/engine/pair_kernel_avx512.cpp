// The common case of the pair stage (linear contact, Coulomb slip; no bond, rolling or viscous
// term) eight pairs at a time with AVX-512. Each lane does exactly the scalar kernel's
// operations in its order (scene.cpp, pair_forces), so both give the same bits; branches become
// masks. The grains are read with gathers (their arrays stay as they are for every other
// stage); the pairs' Vec3 arrays are read and written whole and (de)interleaved in registers.
#include "pair_kernel.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>

// GCC 12's AVX-512 intrinsics start from _mm512_undefined_pd(), which it then reports as
// "may be used uninitialized" wherever they are inlined: a known false positive.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

namespace vgl::engine::detail {

bool cpu_has_avx512() {
  static const bool has = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
                          __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq");
  return has;
}

#define VGL_AVX512 __attribute__((target("avx512f,avx512vl,avx512bw,avx512dq")))

namespace {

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

// The grains' Vec3 at eight indices (idx3 = 3 * index).
VGL_AVX512 inline V3 gather_vec3s(const Vec3* base, __m256i idx3) {
  const double* d = &base->x;
  return {_mm512_i32gather_pd(idx3, d, 8), _mm512_i32gather_pd(idx3, d + 1, 8), _mm512_i32gather_pd(idx3, d + 2, 8)};
}

VGL_AVX512 inline __m512d add(__m512d a, __m512d b) { return _mm512_add_pd(a, b); }
VGL_AVX512 inline __m512d sub(__m512d a, __m512d b) { return _mm512_sub_pd(a, b); }
VGL_AVX512 inline __m512d mul(__m512d a, __m512d b) { return _mm512_mul_pd(a, b); }
VGL_AVX512 inline V3 add(const V3& a, const V3& b) { return {add(a.x, b.x), add(a.y, b.y), add(a.z, b.z)}; }
VGL_AVX512 inline V3 sub(const V3& a, const V3& b) { return {sub(a.x, b.x), sub(a.y, b.y), sub(a.z, b.z)}; }
VGL_AVX512 inline V3 mul(const V3& a, __m512d s) { return {mul(a.x, s), mul(a.y, s), mul(a.z, s)}; }
// As vec3.hpp: (a.x b.x + a.y b.y) + a.z b.z, and the same cross product.
VGL_AVX512 inline __m512d dot(const V3& a, const V3& b) { return add(add(mul(a.x, b.x), mul(a.y, b.y)), mul(a.z, b.z)); }
VGL_AVX512 inline V3 cross(const V3& a, const V3& b) {
  return {sub(mul(a.y, b.z), mul(a.z, b.y)), sub(mul(a.z, b.x), mul(a.x, b.z)), sub(mul(a.x, b.y), mul(a.y, b.x))};
}
VGL_AVX512 inline V3 select(__mmask8 m, const V3& a, const V3& b) {  // lanes of m from a, others from b
  return {_mm512_mask_blend_pd(m, b.x, a.x), _mm512_mask_blend_pd(m, b.y, a.y), _mm512_mask_blend_pd(m, b.z, a.z)};
}
VGL_AVX512 inline V3 keep(__mmask8 m, const V3& a) {  // lanes of m, zero elsewhere
  return {_mm512_maskz_mov_pd(m, a.x), _mm512_maskz_mov_pd(m, a.y), _mm512_maskz_mov_pd(m, a.z)};
}

}  // namespace

VGL_AVX512 void linear_pair_blocks_avx512(const PairKernelArgs& a, std::int64_t block_begin, std::int64_t block_end,
                                          bool scatter) {
  const ContactLaw& law = a.law;
  PairList& p = a.p;
  const __m512d zero = _mm512_setzero_pd(), one = _mm512_set1_pd(1.0);
  const __m512d mu = _mm512_set1_pd(law.friction), dt = _mm512_set1_pd(a.dt);
  const __m512d modulus2 = _mm512_set1_pd(2.0 * law.contact_modulus_pa), ratio = _mm512_set1_pd(law.stiffness_ratio);
  const __m512d tiny_force2 = _mm512_set1_pd(1e-200), small_c = _mm512_set1_pd(1e-4);
  const __m512d s1 = _mm512_set1_pd(0.5), s2 = _mm512_set1_pd(0.375), s3 = _mm512_set1_pd(0.3125);
  const std::uint32_t* __restrict pi_ = p.i.data();
  const std::uint32_t* __restrict pj_ = p.j.data();
  const Vec3* __restrict pos = a.g.position.data();
  const Vec3* __restrict vel = a.g.velocity.data();
  const Vec3* __restrict spin = a.g.angular_velocity.data();
  const double* __restrict rad = a.g.radius.data();
  Vec3* __restrict shear = p.shear_force.data();
  Vec3* __restrict force = p.force.data();
  Vec3* __restrict ncf = p.n_cross_fs.data();
  double* __restrict normal = p.normal_force.data();
  std::uint8_t* __restrict active = p.active.data();
  Vec3* __restrict gforce = a.g.force.data();
  Vec3* __restrict gtorque = a.torque.data();

  for (std::int64_t b = block_begin; b < block_end; ++b) {
    const std::int64_t k = 8 * b;
    const __m256i ii = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(pi_ + k));
    const __m256i jj = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(pj_ + k));
    const __m256i ii3 = _mm256_add_epi32(ii, _mm256_add_epi32(ii, ii));
    const __m256i jj3 = _mm256_add_epi32(jj, _mm256_add_epi32(jj, jj));
    const V3 d = sub(gather_vec3s(pos, jj3), gather_vec3s(pos, ii3));
    const __m512d ri = _mm512_i32gather_pd(ii, rad, 8), rj = _mm512_i32gather_pd(jj, rad, 8);
    const __m512d rsum = add(ri, rj);
    const __m512d dist2 = dot(d, d);
    const __mmask8 touch = _mm512_cmp_pd_mask(dist2, mul(rsum, rsum), _CMP_NGE_UQ);  // !(dist2 >= rsum^2)
    if (touch == 0) {
      // All eight apart: those that touched until now forget their history.
      std::uint64_t was_active;
      __builtin_memcpy(&was_active, active + k, 8);
      if (was_active != 0) {
        const V3 z{zero, zero, zero};
        store_vec3s(shear + k, z);
        store_vec3s(force + k, z);
        store_vec3s(ncf + k, z);
        _mm512_storeu_pd(normal + k, zero);
        __builtin_memset(active + k, 0, 8);
      }
      continue;
    }
    const __m512d dist = _mm512_sqrt_pd(dist2);
    V3 fs = load_vec3s(shear + k);
    const __m512d fs_old2 = dot(fs, fs);
    const __m512d fs_w = _mm512_mask_blend_pd(_mm512_cmp_pd_mask(fs_old2, tiny_force2, _CMP_GT_OQ), one, fs_old2);
    const __m512d dist_rsum = mul(dist, rsum);
    const __m512d q = _mm512_div_pd(one, mul(dist_rsum, fs_w));
    const __m512d q_w = mul(q, fs_w);
    const V3 n = mul(d, mul(q_w, rsum));
    const __m512d overlap = sub(rsum, dist);
    const __m512d kn = mul(mul(mul(modulus2, ri), rj), mul(q_w, dist));
    const __m512d ks = mul(ratio, kn);
    __m512d fn = mul(kn, overlap);

    const V3 vi = gather_vec3s(vel, ii3), vj = gather_vec3s(vel, jj3);
    const V3 wi = gather_vec3s(spin, ii3), wj = gather_vec3s(spin, jj3);
    const V3 vrel = sub(sub(vj, vi), cross(add(mul(wi, ri), mul(wj, rj)), n));
    const __m512d vn = dot(vrel, n);
    const V3 vt = sub(vrel, mul(n, vn));

    // Rotation into the current contact plane, the scalar kernel's two branches as masks.
    const __mmask8 has_shear = _mm512_cmp_pd_mask(fs_old2, zero, _CMP_GT_OQ);
    if (has_shear != 0) {
      const __m512d along = dot(fs, n);
      const V3 projected = sub(fs, mul(n, along));
      const __m512d c = mul(mul(along, along), mul(q, dist_rsum));
      const __m512d series = add(one, mul(c, add(s1, mul(c, add(s2, mul(c, s3))))));
      const __mmask8 small = _mm512_mask_cmp_pd_mask(has_shear, c, small_c, _CMP_LT_OQ);
      V3 rotated = mul(projected, series);
      const __mmask8 large = has_shear & static_cast<__mmask8>(~small);
      if (large != 0) {  // rare: the plane turned by more than 0.6 degrees in one step
        const __m512d fs_new2 = dot(projected, projected);
        const __mmask8 nonzero = _mm512_cmp_pd_mask(fs_new2, zero, _CMP_GT_OQ);
        const V3 rescaled = mul(projected, _mm512_sqrt_pd(_mm512_div_pd(fs_old2, fs_new2)));
        rotated = select(large, select(nonzero, rescaled, projected), rotated);
      }
      fs = select(has_shear, rotated, fs);
    }
    fs = sub(fs, mul(vt, mul(ks, dt)));  // eq. 4

    // Eq. 5.
    const __m512d fmax = mul(mu, _mm512_max_pd(zero, fn));
    const __m512d f2 = dot(fs, fs);
    const __mmask8 slide = _mm512_cmp_pd_mask(f2, mul(fmax, fmax), _CMP_GT_OQ);
    if (slide != 0) {
      const __mmask8 positive = _mm512_cmp_pd_mask(f2, zero, _CMP_GT_OQ);
      const __m512d scale = _mm512_maskz_div_pd(positive, fmax, _mm512_sqrt_pd(f2));
      fs = select(slide, mul(fs, scale), fs);
    }
    fn = _mm512_max_pd(zero, fn);  // an unbonded contact carries no tension

    const V3 f = keep(touch, add(mul(n, fn), fs));
    const V3 nxfs = keep(touch, cross(n, fs));
    store_vec3s(shear + k, keep(touch, fs));
    store_vec3s(force + k, f);
    store_vec3s(ncf + k, nxfs);
    _mm512_storeu_pd(normal + k, _mm512_maskz_mov_pd(touch, fn));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(active + k), _mm_maskz_set1_epi8(touch, 1));

    if (scatter) {
      for (unsigned m = touch; m != 0; m &= m - 1) {
        const std::int64_t l = k + __builtin_ctz(m);
        const std::uint32_t i = pi_[l], j = pj_[l];
        gforce[j] += force[l];
        gforce[i] -= force[l];
        gtorque[j] += ncf[l];
        gtorque[i] += ncf[l];
      }
    }
  }
}

}  // namespace vgl::engine::detail

#else  // not x86-64 with GCC or Clang: the scalar kernel runs everywhere

namespace vgl::engine::detail {
bool cpu_has_avx512() { return false; }
void linear_pair_blocks_avx512(const PairKernelArgs&, std::int64_t, std::int64_t, bool) {}
}  // namespace vgl::engine::detail

#endif
