// The AVX-512 integration (integrate_avx512.cpp) four grains at a time with AVX2: the scalar
// loop's operations in its order (scene.cpp, integrate), so the same bits. Blocks stay eight
// grains (the callers' unit), each done as two halves; the guards' sums go lane by lane in grain
// order.
#include "kernels.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <algorithm>
#include <cstring>

#include "avx2_vec3.hpp"

namespace vgl::engine::detail {

using namespace avx2;

namespace {

// f - alpha |f| sign(v), sign(v) in {-1, 0, 1} (0 for a zero or NaN velocity), as damp().
VGL_AVX2 inline __m256d damp(__m256d f, __m256d v, __m256d alpha) {
  const __m256d zero = _mm256_setzero_pd();
  __m256d sign = blend(cmp_gt(v, zero), _mm256_set1_pd(1.0), zero);
  sign = blend(cmp_lt(v, zero), _mm256_set1_pd(-1.0), sign);
  const __m256d abs_f = _mm256_andnot_pd(_mm256_set1_pd(-0.0), f);
  return sub(f, mul(mul(alpha, abs_f), sign));
}
VGL_AVX2 inline V3 damp(const V3& f, const V3& v, __m256d alpha) {
  return {damp(f.x, v.x, alpha), damp(f.y, v.y, alpha), damp(f.z, v.z, alpha)};
}
// Lanes where any component is NaN or infinite: there x - x is NaN.
VGL_AVX2 inline __m256d non_finite(const V3& a) {
  const __m256d s = add(add(sub(a.x, a.x), sub(a.y, a.y)), sub(a.z, a.z));
  return _mm256_cmp_pd(s, s, _CMP_UNORD_Q);
}

}  // namespace

VGL_AVX2 void integrate_blocks_avx2(Grains& g, const Vec3* position_at_build, double alpha_, double dt_,
                                    const Vec3& gravity, std::int64_t block_begin, std::int64_t block_end,
                                    IntegrateSums& sums) {
  const __m256d alpha = _mm256_set1_pd(alpha_), dt = _mm256_set1_pd(dt_);
  const __m256d gx = _mm256_set1_pd(gravity.x), gy = _mm256_set1_pd(gravity.y), gz = _mm256_set1_pd(gravity.z);
  Vec3* __restrict pos = g.position.data();
  Vec3* __restrict vel = g.velocity.data();
  Vec3* __restrict spin = g.angular_velocity.data();
  const Vec3* __restrict force = g.force.data();
  const Vec3* __restrict moment = g.moment.data();
  const double* __restrict inv_mass = g.inv_mass.data();
  const double* __restrict inv_inertia = g.inv_inertia.data();
  const double* __restrict mass = g.mass.data();
  const std::uint8_t* __restrict fixed = g.fixed.data();
  alignas(32) double power[4], d2[4];
  for (std::int64_t a = 8 * block_begin; a < 8 * block_end; a += 4) {
    std::uint32_t fixed4;
    std::memcpy(&fixed4, fixed + a, 4);
    const __m256i fixed_lanes = _mm256_cvtepu8_epi64(_mm_cvtsi32_si128(static_cast<int>(fixed4)));
    const __m256d moving = _mm256_castsi256_pd(_mm256_cmpeq_epi64(fixed_lanes, _mm256_setzero_si256()));
    const V3 v0 = load_vec3s(vel + a);
    const V3 v = add(v0, mul(damp(load_vec3s(force + a), v0, alpha), mul(_mm256_loadu_pd(inv_mass + a), dt)));
    const V3 w0 = load_vec3s(spin + a);
    const V3 w = add(w0, mul(damp(load_vec3s(moment + a), w0, alpha), mul(_mm256_loadu_pd(inv_inertia + a), dt)));
    const V3 p0 = load_vec3s(pos + a);
    const V3 p = select(moving, add(p0, mul(v, dt)), p0);
    store_vec3s(vel + a, keep(moving, v));  // a fixed grain does not move
    store_vec3s(spin + a, keep(moving, w));
    store_vec3s(pos + a, p);
    const V3 gv{gx, gy, gz};
    _mm256_store_pd(power, mul(_mm256_loadu_pd(mass + a), dot(gv, v)));
    const V3 from_build = sub(p, load_vec3s(position_at_build + a));
    _mm256_store_pd(d2, dot(from_build, from_build));
    const int move = bits(moving);
    sums.non_finite += __builtin_popcount(static_cast<unsigned>(move & bits(_mm256_or_pd(non_finite(p), non_finite(w)))));
    for (int l = 0; l < 4; ++l) {
      if (!((move >> l) & 1)) continue;
      sums.gravity_power += power[l];
      sums.max_displacement2 = std::max(sums.max_displacement2, d2[l]);
    }
  }
}

}  // namespace vgl::engine::detail

#else

namespace vgl::engine::detail {
void integrate_blocks_avx2(Grains&, const Vec3*, double, double, const Vec3&, std::int64_t, std::int64_t,
                           IntegrateSums&) {}
}  // namespace vgl::engine::detail

#endif
