#include "vgl/lab/triaxial_cell.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <stdexcept>

#include "vgl/engine/packing.hpp"
#include "vgl/lab/run.hpp"

namespace vgl::lab {

using engine::Vec3;

namespace {

constexpr double kPlacementSolidFraction = 0.22;  // random placement is easy below ~0.3

// Radii by number: uniform in [r_min, r_max], or sampled so that the mass follows the gradation.
std::vector<double> draw_radii(const SpecimenSpec& s, std::mt19937_64& rng) {
  std::vector<double> radii(static_cast<std::size_t>(s.particles));
  if (s.gradation.empty()) {
    std::uniform_real_distribution<double> u(s.radius_min_m, s.radius_max_m);
    for (auto& r : radii) r = u(rng);
    return radii;
  }
  // Segment k between sizes d_k and d_k+1 holds a mass fraction; by number it weighs mass / d^3.
  std::vector<double> weight;
  for (std::size_t k = 0; k + 1 < s.gradation.size(); ++k) {
    const double d = 0.5 * (s.gradation[k].first + s.gradation[k + 1].first) * s.gradation_scale;
    const double mass = (s.gradation[k + 1].second - s.gradation[k].second) / 100.0;
    weight.push_back(mass / (d * d * d));
  }
  std::discrete_distribution<std::size_t> pick(weight.begin(), weight.end());
  std::uniform_real_distribution<double> u(0, 1);
  for (auto& r : radii) {
    const std::size_t k = pick(rng);
    const double d0 = s.gradation[k].first * s.gradation_scale, d1 = s.gradation[k + 1].first * s.gradation_scale;
    r = 0.5 * (d0 + (d1 - d0) * u(rng));
  }
  return radii;
}

double sphere_volume(double r) { return 4.0 / 3.0 * std::numbers::pi * r * r * r; }

}  // namespace

TriaxialCell::TriaxialCell(const TestRequest& request)
    : request_(request), cylinder_(request.specimen.shape == SpecimenShape::cylinder) {
  const auto& sp = request.specimen;
  const auto& mat = request.material;
  const double H = sp.height_m;
  if (cylinder_) {
    const double R = 0.5 * sp.diameter_m;
    scene.walls = {engine::make_plane({0, 0, 0}, {0, 0, 1}), engine::make_plane({0, 0, H}, {0, 0, -1}),
                   engine::make_cylinder(0, 0, R)};
    lateral_ = {2};
  } else {
    const double h = 0.5 * sp.width_m;
    scene.walls = {engine::make_plane({0, 0, 0}, {0, 0, 1}),  engine::make_plane({0, 0, H}, {0, 0, -1}),
                   engine::make_plane({-h, 0, 0}, {1, 0, 0}), engine::make_plane({h, 0, 0}, {-1, 0, 0}),
                   engine::make_plane({0, -h, 0}, {0, 1, 0}), engine::make_plane({0, h, 0}, {0, -1, 0})};
    lateral_ = {2, 3, 4, 5};
  }
  auto& law = scene.law;
  law.stiffness =
      mat.per_particle_stiffness ? engine::StiffnessMode::per_particle : engine::StiffnessMode::contact_modulus;
  law.contact_modulus_pa = mat.contact_modulus_pa;
  law.stiffness_ratio = mat.stiffness_ratio;
  law.friction = mat.friction;  // preparation sets its own
  law.rolling_friction = mat.rolling_friction;
  law.viscous_damping = mat.viscous_damping;
  law.bond_normal_strength_n = mat.bond_normal_strength_n;
  law.bond_shear_strength_n = mat.bond_shear_strength_n;
  scene.settings.local_damping = mat.local_damping;
  scene.settings.time_step_safety = request.numerics.time_step_safety;
  scene.settings.skin_fraction = request.numerics.skin_fraction;
  scene.settings.gravity = {0, 0, 0};  // a triaxial cell's stresses dwarf the grains' weight
}

// Shearing's density scaling: preparation and consolidation keep the real masses, so the specimen
// (and the specimen cache) does not depend on it (the scaled preparation made another packing:
// docs/benchmarks.md, "Density scaling in shearing").
void TriaxialCell::set_mass_scaling(double scaling) {
  if (scaling == mass_scaling_) return;
  mass_scaling_ = scaling;
  auto& g = scene.grains;
  for (std::size_t k = 0; k < g.size(); ++k) g.update_mass(k, request_.material.density_kg_m3, mass_scaling_);
  scene.initialise();  // the time step follows the masses; the contact history is carried over
}

double TriaxialCell::height_m() const { return scene.walls[top()].point.z - scene.walls[bottom()].point.z; }
double TriaxialCell::radius_m() const { return scene.walls[2].radius; }
double TriaxialCell::width_x_m() const { return scene.walls[3].point.x - scene.walls[2].point.x; }
double TriaxialCell::width_y_m() const { return scene.walls[5].point.y - scene.walls[4].point.y; }

double TriaxialCell::volume_m3() const {
  const double area = cylinder_ ? std::numbers::pi * radius_m() * radius_m() : width_x_m() * width_y_m();
  return area * height_m();
}

double TriaxialCell::wall_area_m2(std::size_t w) const {
  const double H = height_m();
  if (w == bottom() || w == top())
    return cylinder_ ? std::numbers::pi * radius_m() * radius_m() : width_x_m() * width_y_m();
  if (cylinder_) return 2 * std::numbers::pi * radius_m() * H;
  return (w == 2 || w == 3 ? width_y_m() : width_x_m()) * H;
}

double TriaxialCell::wall_stress_pa(std::size_t w) const { return scene.walls[w].normal_force / wall_area_m2(w); }

double TriaxialCell::total_stress_pa(std::size_t w) const {
  return wall_stress_pa(w) + (pore_pressure ? pore_pressure(w) : 0.0);
}

double TriaxialCell::total_axial_stress_pa() const {
  return 0.5 * (total_stress_pa(bottom()) + total_stress_pa(top()));
}

double TriaxialCell::total_lateral_stress_pa() const {
  double s = 0;
  for (std::size_t w : lateral_) s += total_stress_pa(w);
  return s / static_cast<double>(lateral_.size());
}

engine::FluidDomain TriaxialCell::fluid_domain() const {
  engine::FluidDomain d;
  d.cylinder = cylinder_;
  d.z0 = scene.walls[bottom()].point.z;
  d.z1 = scene.walls[top()].point.z;
  if (cylinder_) {
    d.radius = radius_m();
  } else {
    d.x0 = scene.walls[2].point.x;
    d.x1 = scene.walls[3].point.x;
    d.y0 = scene.walls[4].point.y;
    d.y1 = scene.walls[5].point.y;
  }
  return d;
}

double TriaxialCell::axial_stress_pa() const { return 0.5 * (wall_stress_pa(bottom()) + wall_stress_pa(top())); }

double TriaxialCell::lateral_stress_pa() const {
  double s = 0;
  for (std::size_t w : lateral_) s += wall_stress_pa(w);
  return s / static_cast<double>(lateral_.size());
}

// PFC-style servo: closes a fraction of the force error per step, G = alpha A / (k dt). With a
// sealed pore fluid, k includes the fluid's answer to the volume swept by all moving walls.
// learn_rate: an integral term learns the speed the wall must keep (the lateral wall in shearing,
// where the specimen dilates or contracts steadily: the proportional term alone lags by an error
// that grows with the strain per step, 9.8% of sigma_3 with no friction at fast's eigenvalue step,
// 2.6% with it; tests/test_hard_cases.cpp).
double TriaxialCell::servo_speed(std::size_t w, double target_pa, double moving_area, double max_speed,
                                 bool learn_rate) {
  constexpr double kRelaxation = 0.3;
  // With a pore fluid the wall must keep moving while the fluid drains: the proportional servo
  // alone would lag by the whole load, so an integral term learns the drainage rate. The lateral
  // wall learns faster (0.02 let sigma_3 dip 1.1% as drained shearing began at k = 1e-10; 0.05
  // holds it within 0.3%); a drained platen under a load step is unstable at 0.05.
  // The pressure behind the wall answers only at the next fluid step, so for a fluid step's m
  // DEM steps the integral sums the same error: its gain over a fluid step is m times its
  // gain per step, and past about 2 the loop swings (interval 50 at 0.05: sigma_3 from -16 to
  // 154 kPa). Held at kIntegralPerFluidStep per fluid step (no change up to interval 10).
  constexpr double kIntegralPerFluidStep = 0.5;
  const bool platen = w == bottom() || w == top();
  const double area = wall_area_m2(w);
  // Where cells cavitated, their water no longer answers the wall: with the full stiffness the
  // servo moved the wall too slowly for the dilating skeleton (sigma_3 at 62-66 kPa against 50 in
  // dense specimens as they cavitated, at all of seeds 1-8: tests/test_fluid.cpp).
  const double fluid = (platen ? platen_fluid_volume_stiffness : fluid_volume_stiffness) * liquid_cell_fraction;
  double kIntegral = platen ? 0.02 : 0.05;
  if (fluid > 0) kIntegral = std::min(kIntegral, kIntegralPerFluidStep / std::max(fluid_coupling_interval, 1));
  const double k = scene.walls[w].stiffness_sum + fluid * area * moving_area;
  const double error_pa = total_stress_pa(w) - target_pa;  // > 0: too much stress, open up
  double speed = k > 0 ? kRelaxation * error_pa * area / (k * scene.dt) : (error_pa > 0 ? max_speed : -max_speed);
  if (learn_rate || fluid > 0) {
    if (integral_.size() != scene.walls.size()) integral_.assign(scene.walls.size(), 0.0);
    integral_[w] = std::clamp(integral_[w] + kIntegral * speed, -max_speed, max_speed);
    speed += integral_[w];
  }
  return std::clamp(speed, -max_speed, max_speed);
}

void TriaxialCell::servo_axial(double target_pa, double max_speed) {
  const double moving = 2 * wall_area_m2(bottom());
  for (std::size_t w : {bottom(), top()}) scene.walls[w].velocity = -servo_speed(w, target_pa, moving, max_speed);
}

void TriaxialCell::servo_lateral(double target_pa, double max_speed) {
  double moving = 0;
  for (std::size_t w : lateral_) moving += wall_area_m2(w);
  for (std::size_t w : lateral_) {
    const double s = servo_speed(w, target_pa, moving, max_speed, true);
    scene.walls[w].velocity = cylinder_ ? s : -s;  // the cylinder's velocity opens it
  }
}

void TriaxialCell::servo_isotropic(double target_pa, double max_speed) {
  double moving = 0;
  for (std::size_t w = 0; w < scene.walls.size(); ++w) moving += wall_area_m2(w);
  for (std::size_t w = 0; w < scene.walls.size(); ++w) {
    const double s = servo_speed(w, target_pa, moving, max_speed);
    scene.walls[w].velocity = (cylinder_ && w == 2) ? s : -s;
  }
}

void TriaxialCell::move_platens(double closing_speed) {
  scene.walls[bottom()].velocity = 0.5 * closing_speed;
  scene.walls[top()].velocity = 0.5 * closing_speed;
}

void TriaxialCell::hold_volume(double volume) {
  const double dt = scene.dt;
  const double h_next = height_m() - (scene.walls[bottom()].velocity + scene.walls[top()].velocity) * dt;
  if (cylinder_) {
    const double r_target = std::sqrt(volume / (std::numbers::pi * h_next));
    scene.walls[2].velocity = (r_target - radius_m()) / dt;
  } else {
    // Keep the cross-section's aspect, scale both widths.
    const double ratio = std::sqrt(volume / (h_next * width_x_m() * width_y_m()));
    const double dx = (width_x_m() * ratio - width_x_m()) / dt, dy = (width_y_m() * ratio - width_y_m()) / dt;
    scene.walls[2].velocity = scene.walls[3].velocity = -0.5 * dx;
    scene.walls[4].velocity = scene.walls[5].velocity = -0.5 * dy;
  }
}

void TriaxialCell::stop_walls() {
  for (auto& w : scene.walls) w.velocity = 0;
}

// Grains drawn and placed without overlap at a low solid fraction in the cell; returns the
// factor from the placed radii to the grains' own (those that fill the cell at the porosity).
double TriaxialCell::place_grains() {
  const auto& sp = request_.specimen;
  const double density = request_.material.density_kg_m3;
  std::mt19937_64 rng(sp.seed);
  std::vector<double> radii = draw_radii(sp, rng);
  double vs = 0;
  for (double r : radii) vs += sphere_volume(r);
  const double V = volume_m3();
  // The radii keep their distribution's shape and are scaled so that the grains fill the cell
  // to the sizing porosity: first placed at a small solid fraction, then expanded.
  radius_scale_ = std::cbrt((1 - sp.porosity) * V / vs);
  const double place_scale = std::cbrt(kPlacementSolidFraction * V / vs);
  for (auto& r : radii) r *= place_scale;
  engine::PlacementRegion region;
  if (cylinder_) {
    region = {true, {-radius_m(), -radius_m(), 0}, {radius_m(), radius_m(), height_m()}, radius_m()};
  } else {
    region = {
        false, {-0.5 * width_x_m(), -0.5 * width_y_m(), 0}, {0.5 * width_x_m(), 0.5 * width_y_m(), height_m()}, 0};
  }
  std::vector<Vec3> positions = engine::place_without_overlap(radii, region, sp.seed ^ 0x9e3779b97f4a7c15ull);
  {
    // Grains are numbered along a space-filling curve so that neighbours share cache lines.
    const auto order = engine::spatial_order(positions);
    std::vector<Vec3> p(order.size());
    std::vector<double> r(order.size());
    for (std::size_t k = 0; k < order.size(); ++k) {
      p[k] = positions[order[k]];
      r[k] = radii[order[k]];
    }
    positions.swap(p);
    radii.swap(r);
  }
  auto& g = scene.grains;
  g = {};
  g.reserve(radii.size());
  double dsum = 0;
  for (std::size_t k = 0; k < radii.size(); ++k) {
    g.add(positions[k], radii[k], density);
    g.update_mass(k, density, mass_scaling_);
    dsum += 2 * radii[k] * radius_scale_ / place_scale;
  }
  mean_diameter_ = dsum / static_cast<double>(radii.size());
  if (request_.material.per_particle_stiffness) {
    g.kn.assign(g.size(), request_.material.kn_n_per_m);
    g.ks.assign(g.size(), request_.material.ks_n_per_m);
  }
  placed_radius_ = radii;
  scene.initialise();
  return radius_scale_ / place_scale;
}

// The grains' own radii (the placed ones times the growth), masses to match.
void TriaxialCell::set_own_radii(double growth) {
  auto& g = scene.grains;
  for (std::size_t k = 0; k < g.size(); ++k) {
    g.radius[k] = placed_radius_[k] * growth;
    g.update_mass(k, request_.material.density_kg_m3, mass_scaling_);
  }
  solid_volume_ = g.volume();
}

double TriaxialCell::prepare_to_porosity(double friction, const std::function<void(double)>& progress,
                                         const std::function<bool()>& cancelled) {
  scene.law.friction = friction;
  const double density = request_.material.density_kg_m3;
  const double full = place_grains();
  // Expansion: a geometric growth over a fixed number of steps, then relaxation.
  constexpr int kExpansionSteps = 4000;
  const double growth = std::pow(full, 1.0 / kExpansionSteps);
  for (int k = 0; k < kExpansionSteps; ++k) {
    scene.scale_radii(growth, density, mass_scaling_);
    scene.step();
    if (k % 200 == 0) {
      progress(0.8 * k / kExpansionSteps);
      if (cancelled()) throw TestCancelled();
    }
  }
  set_own_radii(full);  // exact (the product of the growth factors drifts by rounding)
  scene.initialise();
  constexpr int kRelaxSteps = 20000;
  for (int k = 0; k < kRelaxSteps; ++k) {
    scene.step();
    if (k % 200 == 0) {
      progress(0.8 + 0.2 * k / kRelaxSteps);
      if (cancelled()) throw TestCancelled();
      if (k > 1000 && scene.unbalanced_force_ratio() < 1e-2) break;
    }
  }
  return porosity();
}

double TriaxialCell::prepare_jammed(double friction, double jam_stress_pa, const std::function<void(double)>& progress,
                                    const std::function<bool()>& cancelled) {
  scene.law.friction = friction;
  const double density = request_.material.density_kg_m3;
  const double full = place_grains();
  const double solid0 = scene.grains.volume(), volume = volume_m3();
  // Growth: fast while the grains are far apart (no packing of spheres jams below a solid
  // fraction of about 0.5), then slow enough to be quasi-static until the grains press on the
  // walls with the jamming stress; a packing that never jams below kMaxSolidFraction has gone wrong.
  constexpr double kFastGrowth = 3e-4, kSlowGrowth = 4e-5;  // radius strain per step
  constexpr double kFreeSolidFraction = 0.45, kMaxSolidFraction = 0.74;
  const double free_growth = std::cbrt(kFreeSolidFraction * volume / solid0);
  const double max_growth = std::cbrt(kMaxSolidFraction * volume / solid0);
  const double typical_growth = std::cbrt(0.62 * volume / solid0);  // for progress only
  double growth = 1;
  for (std::uint64_t k = 0;; ++k) {
    const double mean_stress = (axial_stress_pa() + 2 * lateral_stress_pa()) / 3;
    if (mean_stress >= jam_stress_pa && growth > free_growth) break;
    if (growth > max_growth)
      throw engine::SimulationFailure("the grains did not jam below a solid fraction of " +
                                      std::to_string(kMaxSolidFraction) + " (mean wall stress " +
                                      std::to_string(mean_stress) + " Pa)");
    const double factor = 1 + (growth < free_growth ? kFastGrowth : kSlowGrowth);
    scene.scale_radii(factor, density, mass_scaling_);
    growth *= factor;
    scene.step();
    if (k % 200 == 0) {
      progress(std::min(1.0, std::log(growth) / std::log(typical_growth)));
      if (cancelled()) throw TestCancelled();
    }
  }
  // The jammed assembly, scaled as a whole to the grains' own sizes: with the contact modulus
  // the stresses and overlap ratios do not change (per-particle stiffness: the stresses scale
  // by 1 / f, and consolidation follows anyway).
  const double f = full / growth;
  auto& g = scene.grains;
  for (auto& p : g.position) p = p * f;
  for (auto& w : scene.walls) {
    w.point = w.point * f;
    w.radius *= f;
    w.axis_x *= f;
    w.axis_y *= f;
  }
  const double force_scale = request_.material.per_particle_stiffness ? f : f * f;
  for (auto& fs : scene.pairs.shear_force) fs = fs * force_scale;
  for (auto& m : scene.pairs.rolling_moment) m = m * (force_scale * f);
  set_own_radii(full);
  scene.initialise();
  return porosity();
}

SpecimenState TriaxialCell::capture() const {
  SpecimenState s;
  const auto& g = scene.grains;
  s.position = g.position;
  s.velocity = g.velocity;
  s.angular_velocity = g.angular_velocity;
  s.radius = g.radius;
  s.kn = g.kn;
  s.ks = g.ks;
  s.walls = scene.walls;
  const auto& p = scene.pairs;
  s.pair_i = p.i;
  s.pair_j = p.j;
  s.shear_force = p.shear_force;
  s.rolling_moment = p.rolling_moment;
  s.active = p.active;
  s.time_s = scene.time;
  s.solid_volume_m3 = solid_volume_;
  s.mean_diameter_m = mean_diameter_;
  s.radius_scale = radius_scale_;
  s.preparation_friction = scene.law.friction;
  s.porosity = porosity();
  return s;
}

void TriaxialCell::restore(const SpecimenState& s) {
  auto& g = scene.grains;
  g = {};
  g.reserve(s.radius.size());
  const double density = request_.material.density_kg_m3;
  for (std::size_t k = 0; k < s.radius.size(); ++k) {
    g.add(s.position[k], s.radius[k], density);
    g.update_mass(k, density, mass_scaling_);
    g.velocity[k] = s.velocity[k];
    g.angular_velocity[k] = s.angular_velocity[k];
  }
  g.kn = s.kn;
  g.ks = s.ks;
  scene.walls = s.walls;
  // The contact history, as the last list held it; the first build carries it over by pair key.
  engine::PairList p;
  p.i = s.pair_i;
  p.j = s.pair_j;
  p.row_start.assign(g.size() + 1, 0);
  for (std::uint32_t i : p.i) ++p.row_start[i + 1];
  for (std::size_t k = 0; k < g.size(); ++k) p.row_start[k + 1] += p.row_start[k];
  p.shear_force = s.shear_force;
  p.rolling_moment = s.rolling_moment;
  p.active = s.active;
  scene.pairs = std::move(p);
  scene.time = s.time_s;
  solid_volume_ = s.solid_volume_m3;
  mean_diameter_ = s.mean_diameter_m;
  radius_scale_ = s.radius_scale;
  integral_.clear();
  scene.initialise();
  stop_walls();
  scene.step();  // one step at rest: the forces of its own contacts, which the first record reads
}

}  // namespace vgl::lab
