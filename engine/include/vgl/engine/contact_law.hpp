#pragma once
// The linear contact (seed eqs 3-5) with Coulomb slip, the contact bond and optional rolling
// resistance and viscous damping. Parameters are resolved once at setup; the pair kernel is
// instantiated per feature set so the inner loop carries no disabled feature.
#include <algorithm>

namespace vgl::engine {

enum class StiffnessMode {
  contact_modulus,  // K^n = 2 E_c r1 r2 / (r1 + r2), k^s = ratio K^n (YADE FrictMat)
  per_particle,     // K^n = k1 k2 / (k1 + k2) from each grain's kn, same for ks (PFC linear)
};

struct ContactLaw {
  StiffnessMode stiffness = StiffnessMode::contact_modulus;
  double contact_modulus_pa = 5e7;
  double stiffness_ratio = 0.5;
  double wall_kn_n_per_m = 0;   // per_particle mode: wall stiffness (0: the grain's own kn)
  double friction = 0.5;        // mu, grain-grain
  double rolling_friction = 0;  // mu_r; 0 disables the rolling stage
  double viscous_damping = 0;   // normal, fraction of critical; 0 disables
  double bond_normal_strength_n = 0;
  double bond_shear_strength_n = 0;

  bool rolling() const { return rolling_friction > 0; }
  bool viscous() const { return viscous_damping > 0; }
};

struct PairStiffness {
  double kn, ks;
};

inline PairStiffness modulus_stiffness(const ContactLaw& law, double r1, double r2) {
  const double kn = 2.0 * law.contact_modulus_pa * r1 * r2 / (r1 + r2);
  return {kn, law.stiffness_ratio * kn};
}

inline PairStiffness series_stiffness(double kn1, double kn2, double ks1, double ks2) {
  return {kn1 * kn2 / (kn1 + kn2), ks1 * ks2 / (ks1 + ks2)};
}

}  // namespace vgl::engine
