// The AVX-512 pair kernel (pair_kernel_avx512.cpp) four pairs at a time with AVX2, for CPUs
// without AVX-512: the same operations in the same order lane by lane, so the scalar kernel's
// bits; masks are registers of all-ones lanes. Blocks stay eight pairs (the callers' unit), each
// done as two halves in pair order.
#include "kernels.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <cstring>

#include "avx2_vec3.hpp"

namespace vgl::engine::detail {

bool cpu_has_avx2() {
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
}

using namespace avx2;

namespace {

// Four bytes of 0 or 1 from a four-lane mask's bits (the pairs' `active` flags).
constexpr std::uint32_t kActiveBytes[16] = {
    0x00000000, 0x00000001, 0x00000100, 0x00000101, 0x00010000, 0x00010001, 0x00010100, 0x00010101,
    0x01000000, 0x01000001, 0x01000100, 0x01000101, 0x01010000, 0x01010001, 0x01010100, 0x01010101};

template <bool kBonds>
VGL_AVX2 std::uint64_t pair_blocks(const PairKernelArgs& a, std::int64_t block_begin, std::int64_t block_end,
                                   bool scatter) {
  const ContactLaw& law = a.law;
  PairList& p = a.p;
  const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0);
  const __m256d mu = _mm256_set1_pd(law.friction), dt = _mm256_set1_pd(a.dt);
  const __m256d modulus2 = _mm256_set1_pd(2.0 * law.contact_modulus_pa), ratio = _mm256_set1_pd(law.stiffness_ratio);
  const __m256d tiny_force2 = _mm256_set1_pd(1e-200), small_c = _mm256_set1_pd(1e-4);
  const __m256d s1 = _mm256_set1_pd(0.5), s2 = _mm256_set1_pd(0.375), s3 = _mm256_set1_pd(0.3125);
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
  const __m256d bond_sn = _mm256_set1_pd(law.bond_normal_strength_n > 0 ? law.bond_normal_strength_n : 1e300);
  const __m256d bond_ss2 = _mm256_set1_pd(bond_ss * bond_ss), sign = _mm256_set1_pd(-0.0);
  std::uint64_t broken = 0;

  for (std::int64_t k = 8 * block_begin; k < 8 * block_end; k += 4) {
    const V3 d = sub(load_vec3s_at(pos, pj_ + k), load_vec3s_at(pos, pi_ + k));
    const __m128i ii = _mm_loadu_si128(reinterpret_cast<const __m128i*>(pi_ + k));
    const __m128i jj = _mm_loadu_si128(reinterpret_cast<const __m128i*>(pj_ + k));
    const __m256d ri = _mm256_i32gather_pd(rad, ii, 8), rj = _mm256_i32gather_pd(rad, jj, 8);
    const __m256d rsum = add(ri, rj);
    const __m256d dist2 = dot(d, d);
    __m256d touch = _mm256_cmp_pd(dist2, mul(rsum, rsum), _CMP_NGE_UQ);  // !(dist2 >= rsum^2)
    __m256d bonded = zero;
    if constexpr (kBonds) {
      std::uint32_t bytes;
      std::memcpy(&bytes, bond + k, 4);
      if (bytes != 0) {
        // Each byte to a lane of all ones where it is not 0.
        const __m256i wide = _mm256_cvtepu8_epi64(_mm_cvtsi32_si128(static_cast<int>(bytes)));
        bonded = _mm256_castsi256_pd(
            _mm256_xor_si256(_mm256_cmpeq_epi64(wide, _mm256_setzero_si256()), _mm256_set1_epi64x(-1)));
        touch = _mm256_or_pd(touch, bonded);  // a bond holds its pair apart or not: "touch" means "carries a force"
      }
    }
    if (bits(touch) == 0) {
      // All four apart: those that touched until now forget their history.
      std::uint32_t was_active;
      std::memcpy(&was_active, active + k, 4);
      if (was_active != 0) {
        const V3 z{zero, zero, zero};
        store_vec3s(shear + k, z);
        store_vec3s(force + k, z);
        store_vec3s(ncf + k, z);
        _mm256_storeu_pd(normal + k, zero);
        std::memset(active + k, 0, 4);
      }
      continue;
    }
    const __m256d dist = _mm256_sqrt_pd(dist2);
    V3 fs = load_vec3s(shear + k);
    const __m256d fs_old2 = dot(fs, fs);
    const __m256d fs_w = blend(cmp_gt(fs_old2, tiny_force2), fs_old2, one);
    const __m256d dist_rsum = mul(dist, rsum);
    const __m256d q = _mm256_div_pd(one, mul(dist_rsum, fs_w));
    const __m256d q_w = mul(q, fs_w);
    const V3 n = mul(d, mul(q_w, rsum));
    const __m256d overlap = sub(rsum, dist);
    const __m256d kn = mul(mul(mul(modulus2, ri), rj), mul(q_w, dist));
    const __m256d ks = mul(ratio, kn);
    __m256d fn = mul(kn, overlap);

    const V3 vi = load_vec3s_at(vel, pi_ + k), vj = load_vec3s_at(vel, pj_ + k);
    const V3 wi = load_vec3s_at(spin, pi_ + k), wj = load_vec3s_at(spin, pj_ + k);
    const V3 vrel = sub(sub(vj, vi), cross(add(mul(wi, ri), mul(wj, rj)), n));
    const __m256d vn = dot(vrel, n);
    const V3 vt = sub(vrel, mul(n, vn));

    // Rotation into the current contact plane, the scalar kernel's two branches as masks.
    const __m256d has_shear = cmp_gt(fs_old2, zero);
    if (bits(has_shear) != 0) {
      const __m256d along = dot(fs, n);
      const V3 projected = sub(fs, mul(n, along));
      const __m256d c = mul(mul(along, along), mul(q, dist_rsum));
      const __m256d series = add(one, mul(c, add(s1, mul(c, add(s2, mul(c, s3))))));
      V3 rotated = mul(projected, series);
      const __m256d large = _mm256_andnot_pd(cmp_lt(c, small_c), has_shear);
      if (bits(large) != 0) {  // rare: the plane turned by more than 0.6 degrees in one step
        const __m256d fs_new2 = dot(projected, projected);
        const __m256d nonzero = cmp_gt(fs_new2, zero);
        const V3 rescaled = mul(projected, _mm256_sqrt_pd(_mm256_div_pd(fs_old2, fs_new2)));
        rotated = select(large, select(nonzero, rescaled, projected), rotated);
      }
      fs = select(has_shear, rotated, fs);
    }
    fs = sub(fs, mul(vt, mul(ks, dt)));  // eq. 4

    if constexpr (kBonds) {
      if (bits(bonded) != 0) {
        // Tension at the normal strength: both forces vanish. Else shear at the shear strength:
        // the forces are kept where a contact admits them (compression), else they vanish.
        const __m256d tension = _mm256_and_pd(bonded, _mm256_cmp_pd(_mm256_xor_pd(fn, sign), bond_sn, _CMP_GE_OQ));
        const __m256d sheared =
            _mm256_andnot_pd(tension, _mm256_and_pd(bonded, _mm256_cmp_pd(dot(fs, fs), bond_ss2, _CMP_GE_OQ)));
        const __m256d broke = _mm256_or_pd(tension, sheared);
        const int broke_bits = bits(broke);
        if (broke_bits != 0) {
          const __m256d drop = _mm256_or_pd(tension, _mm256_and_pd(sheared, _mm256_cmp_pd(fn, zero, _CMP_LE_OQ)));
          fn = blend(drop, zero, fn);
          fs = select(drop, V3{zero, zero, zero}, fs);
          for (int l = 0; l < 4; ++l)
            if (broke_bits & (1 << l)) bond[k + l] = 0;
          broken += static_cast<std::uint64_t>(__builtin_popcount(static_cast<unsigned>(broke_bits)));
          bonded = _mm256_andnot_pd(broke, bonded);
        }
      }
    }

    // Eq. 5, where no bond holds (a lane whose bond broke in tension has nothing to cap).
    const __m256d fmax = mul(mu, _mm256_max_pd(zero, fn));
    const __m256d f2 = dot(fs, fs);
    const __m256d slide = _mm256_andnot_pd(bonded, cmp_gt(f2, mul(fmax, fmax)));
    if (bits(slide) != 0) {
      const __m256d scale = keep(cmp_gt(f2, zero), _mm256_div_pd(fmax, _mm256_sqrt_pd(f2)));
      fs = select(slide, mul(fs, scale), fs);
    }
    fn = blend(bonded, fn, _mm256_max_pd(zero, fn));  // an unbonded contact carries no tension

    const V3 f = keep(touch, add(mul(n, fn), fs));
    const V3 nxfs = keep(touch, cross(n, fs));
    store_vec3s(shear + k, keep(touch, fs));
    store_vec3s(force + k, f);
    store_vec3s(ncf + k, nxfs);
    _mm256_storeu_pd(normal + k, keep(touch, fn));
    const int touching = bits(touch);
    std::memcpy(active + k, &kActiveBytes[touching], 4);

    if (scatter) {
      for (unsigned m = static_cast<unsigned>(touching); m != 0; m &= m - 1) {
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

VGL_AVX2 std::uint64_t linear_pair_blocks_avx2(const PairKernelArgs& a, std::int64_t block_begin, std::int64_t block_end,
                                               bool scatter, bool bonds) {
  return bonds ? pair_blocks<true>(a, block_begin, block_end, scatter)
               : pair_blocks<false>(a, block_begin, block_end, scatter);
}

}  // namespace vgl::engine::detail

#else  // not x86-64 with GCC or Clang: the scalar kernel runs everywhere

namespace vgl::engine::detail {
bool cpu_has_avx2() { return false; }
std::uint64_t linear_pair_blocks_avx2(const PairKernelArgs&, std::int64_t, std::int64_t, bool, bool) { return 0; }
}  // namespace vgl::engine::detail

#endif
