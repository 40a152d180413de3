// Local damping and central-difference integration, eight grains at a time with AVX-512: the
// scalar loop's operations in its order (scene.cpp, integrate), so the same bits. The guards'
// sums (gravity power, largest displacement) are taken lane by lane in grain order, as there.
#include "kernels.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <algorithm>

#include "avx512_vec3.hpp"

namespace vgl::engine::detail {

using namespace avx512;

namespace {

// f - alpha |f| sign(v), sign(v) in {-1, 0, 1} (0 for a zero or NaN velocity), as damp().
VGL_AVX512 inline __m512d damp(__m512d f, __m512d v, __m512d alpha) {
  const __m512d zero = _mm512_setzero_pd();
  __m512d sign = _mm512_mask_blend_pd(_mm512_cmp_pd_mask(v, zero, _CMP_GT_OQ), zero, _mm512_set1_pd(1.0));
  sign = _mm512_mask_blend_pd(_mm512_cmp_pd_mask(v, zero, _CMP_LT_OQ), sign, _mm512_set1_pd(-1.0));
  return sub(f, mul(mul(alpha, _mm512_abs_pd(f)), sign));
}
VGL_AVX512 inline V3 damp(const V3& f, const V3& v, __m512d alpha) {
  return {damp(f.x, v.x, alpha), damp(f.y, v.y, alpha), damp(f.z, v.z, alpha)};
}
// Lanes where any component is NaN or infinite.
VGL_AVX512 inline __mmask8 non_finite(const V3& a) {
  constexpr int kNanOrInf = 0x01 | 0x08 | 0x10 | 0x80;  // quiet NaN, +inf, -inf, signalling NaN
  return _mm512_fpclass_pd_mask(a.x, kNanOrInf) | _mm512_fpclass_pd_mask(a.y, kNanOrInf) |
         _mm512_fpclass_pd_mask(a.z, kNanOrInf);
}

}  // namespace

VGL_AVX512 void integrate_blocks_avx512(Grains& g, const Vec3* position_at_build, double alpha_, double dt_,
                                        const Vec3& gravity, std::int64_t block_begin, std::int64_t block_end,
                                        IntegrateSums& sums) {
  const __m512d alpha = _mm512_set1_pd(alpha_), dt = _mm512_set1_pd(dt_);
  const __m512d gx = _mm512_set1_pd(gravity.x), gy = _mm512_set1_pd(gravity.y), gz = _mm512_set1_pd(gravity.z);
  Vec3* __restrict pos = g.position.data();
  Vec3* __restrict vel = g.velocity.data();
  Vec3* __restrict spin = g.angular_velocity.data();
  const Vec3* __restrict force = g.force.data();
  const Vec3* __restrict moment = g.moment.data();
  const double* __restrict inv_mass = g.inv_mass.data();
  const double* __restrict inv_inertia = g.inv_inertia.data();
  const double* __restrict mass = g.mass.data();
  const std::uint8_t* __restrict fixed = g.fixed.data();
  alignas(64) double power[8], d2[8];
  for (std::int64_t b = block_begin; b < block_end; ++b) {
    const std::int64_t a = 8 * b;
    const __mmask8 moving = static_cast<__mmask8>(
        _mm_cmpeq_epi8_mask(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(fixed + a)), _mm_setzero_si128()));
    const V3 v0 = load_vec3s(vel + a);
    const V3 v = add(v0, mul(damp(load_vec3s(force + a), v0, alpha), mul(_mm512_loadu_pd(inv_mass + a), dt)));
    const V3 w0 = load_vec3s(spin + a);
    const V3 w = add(w0, mul(damp(load_vec3s(moment + a), w0, alpha), mul(_mm512_loadu_pd(inv_inertia + a), dt)));
    const V3 p0 = load_vec3s(pos + a);
    const V3 p = select(moving, add(p0, mul(v, dt)), p0);
    store_vec3s(vel + a, keep(moving, v));  // a fixed grain does not move
    store_vec3s(spin + a, keep(moving, w));
    store_vec3s(pos + a, p);
    const V3 gv{gx, gy, gz};
    _mm512_store_pd(power, mul(_mm512_loadu_pd(mass + a), dot(gv, v)));
    const V3 from_build = sub(p, load_vec3s(position_at_build + a));
    _mm512_store_pd(d2, dot(from_build, from_build));
    sums.non_finite += __builtin_popcount(static_cast<unsigned>(moving & (non_finite(p) | non_finite(w))));
    for (int l = 0; l < 8; ++l) {
      if (!((moving >> l) & 1)) continue;
      sums.gravity_power += power[l];
      sums.max_displacement2 = std::max(sums.max_displacement2, d2[l]);
    }
  }
}

}  // namespace vgl::engine::detail

#else

namespace vgl::engine::detail {
void integrate_blocks_avx512(Grains&, const Vec3*, double, double, const Vec3&, std::int64_t, std::int64_t,
                             IntegrateSums&) {}
}  // namespace vgl::engine::detail

#endif
