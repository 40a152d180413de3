// The common case of the pair stage (linear contact, Coulomb slip, with or without contact bonds;
// no rolling or viscous term) eight pairs at a time with AVX-512. Each lane does exactly the scalar kernel's
// operations in its order (scene.cpp, pair_forces), so both give the same bits; branches become
// masks. Each grain's x y z is read by one masked load and eight are transposed in registers
// (the arrays stay as they are for every other stage; on Zen 5 this beat three gathers by 11%
// on one thread, 22% on two); the pairs' Vec3 arrays are read and written whole and
// (de)interleaved in registers.
#include "kernels.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include "avx512_vec3.hpp"

namespace vgl::engine::detail {

bool cpu_has_avx512() {
  static const bool has = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
                          __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq");
  return has;
}

using namespace avx512;

namespace {

template <bool kBonds>
VGL_AVX512 std::uint64_t pair_blocks(const PairKernelArgs& a, std::int64_t block_begin, std::int64_t block_end,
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
  // Bonds (the scalar kernel's strengths: 0 beside a positive other strength never breaks).
  std::uint8_t* __restrict bond = kBonds ? p.bonded.data() : nullptr;
  const double bond_ss = law.bond_shear_strength_n > 0 ? law.bond_shear_strength_n : 1e300;
  const __m512d bond_sn = _mm512_set1_pd(law.bond_normal_strength_n > 0 ? law.bond_normal_strength_n : 1e300);
  const __m512d bond_ss2 = _mm512_set1_pd(bond_ss * bond_ss), sign = _mm512_set1_pd(-0.0);
  std::uint64_t broken = 0;

  for (std::int64_t b = block_begin; b < block_end; ++b) {
    const std::int64_t k = 8 * b;
    const __m256i ii = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(pi_ + k));
    const __m256i jj = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(pj_ + k));
    const V3 d = sub(load_vec3s_at(pos, pj_ + k), load_vec3s_at(pos, pi_ + k));
    const __m512d ri = _mm512_i32gather_pd(ii, rad, 8), rj = _mm512_i32gather_pd(jj, rad, 8);
    const __m512d rsum = add(ri, rj);
    const __m512d dist2 = dot(d, d);
    __mmask8 touch = _mm512_cmp_pd_mask(dist2, mul(rsum, rsum), _CMP_NGE_UQ);  // !(dist2 >= rsum^2)
    __mmask8 bonded = 0;
    if constexpr (kBonds) {
      bonded = static_cast<__mmask8>(_mm_cmpneq_epi8_mask(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(bond + k)),
                                                          _mm_setzero_si128()));
      touch |= bonded;  // a bond holds its pair apart or not: "touch" below means "carries a force"
    }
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

    const V3 vi = load_vec3s_at(vel, pi_ + k), vj = load_vec3s_at(vel, pj_ + k);
    const V3 wi = load_vec3s_at(spin, pi_ + k), wj = load_vec3s_at(spin, pj_ + k);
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

    if constexpr (kBonds) {
      if (bonded != 0) {
        // Tension at the normal strength: both forces vanish. Else shear at the shear strength:
        // the forces are kept where a contact admits them (compression), else they vanish.
        const __mmask8 tension = _mm512_mask_cmp_pd_mask(bonded, _mm512_xor_pd(fn, sign), bond_sn, _CMP_GE_OQ);
        const __mmask8 sheared =
            _mm512_mask_cmp_pd_mask(bonded & static_cast<__mmask8>(~tension), dot(fs, fs), bond_ss2, _CMP_GE_OQ);
        const __mmask8 broke = tension | sheared;
        if (broke != 0) {
          const __mmask8 drop = tension | _mm512_mask_cmp_pd_mask(sheared, fn, zero, _CMP_LE_OQ);
          fn = _mm512_mask_mov_pd(fn, drop, zero);
          fs = select(drop, V3{zero, zero, zero}, fs);
          _mm_mask_storeu_epi8(bond + k, broke, _mm_setzero_si128());
          broken += static_cast<std::uint64_t>(__builtin_popcount(broke));
          bonded &= static_cast<__mmask8>(~broke);
        }
      }
    }

    // Eq. 5, where no bond holds (a lane whose bond broke in tension has nothing to cap).
    const __mmask8 free = static_cast<__mmask8>(~bonded);
    const __m512d fmax = mul(mu, _mm512_max_pd(zero, fn));
    const __m512d f2 = dot(fs, fs);
    const __mmask8 slide = _mm512_mask_cmp_pd_mask(free, f2, mul(fmax, fmax), _CMP_GT_OQ);
    if (slide != 0) {
      const __mmask8 positive = _mm512_cmp_pd_mask(f2, zero, _CMP_GT_OQ);
      const __m512d scale = _mm512_maskz_div_pd(positive, fmax, _mm512_sqrt_pd(f2));
      fs = select(slide, mul(fs, scale), fs);
    }
    fn = _mm512_mask_max_pd(fn, free, zero, fn);  // an unbonded contact carries no tension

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
  return broken;
}

}  // namespace

VGL_AVX512 std::uint64_t linear_pair_blocks_avx512(const PairKernelArgs& a, std::int64_t block_begin,
                                                   std::int64_t block_end, bool scatter, bool bonds) {
  return bonds ? pair_blocks<true>(a, block_begin, block_end, scatter)
               : pair_blocks<false>(a, block_begin, block_end, scatter);
}

}  // namespace vgl::engine::detail

#else  // not x86-64 with GCC or Clang: the scalar kernel runs everywhere

namespace vgl::engine::detail {
bool cpu_has_avx512() { return false; }
std::uint64_t linear_pair_blocks_avx512(const PairKernelArgs&, std::int64_t, std::int64_t, bool, bool) { return 0; }
}  // namespace vgl::engine::detail

#endif
