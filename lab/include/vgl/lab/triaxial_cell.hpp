#pragma once
// The triaxial cell around a DEM specimen: two platens and a lateral wall (a cylinder, or four
// planes of a cuboid), the measurements a lab reads off it, and the controls that move it.
#include <functional>
#include <vector>

#include "vgl/engine/pore_fluid.hpp"
#include "vgl/engine/scene.hpp"
#include "vgl/lab/request.hpp"
#include "vgl/lab/specimen.hpp"

namespace vgl::lab {

class TriaxialCell {
 public:
  explicit TriaxialCell(const TestRequest& request);

  engine::Scene scene;
  bool cylinder() const { return cylinder_; }

  // Geometry from the wall positions.
  double height_m() const;
  double radius_m() const;   // cylinder
  double width_x_m() const;  // cuboid
  double width_y_m() const;
  double volume_m3() const;
  double solid_volume_m3() const { return solid_volume_; }
  double porosity() const { return 1.0 - solid_volume_ / volume_m3(); }
  double mean_diameter_m() const { return mean_diameter_; }

  // Stresses the grains put on the walls (effective), compression positive.
  double axial_stress_pa() const;    // mean of the two platens
  double lateral_stress_pa() const;  // cylinder, or mean of the four sides
  double wall_stress_pa(std::size_t wall) const;
  // Total stress on a wall: grains plus the pore pressure acting on it (the servos control this).
  double total_stress_pa(std::size_t wall) const;
  double total_axial_stress_pa() const;    // mean of the two platens
  double total_lateral_stress_pa() const;  // cylinder, or mean of the four sides
  double wall_area_m2(std::size_t wall) const;
  engine::FluidDomain fluid_domain() const;

  // The pore fluid's part in the wall stresses: pressure on each wall (absolute, incl. the back
  // pressure), and dP/dV of the water behind the walls for the servo gain (0: drained or no fluid):
  // the lateral wall's, and the platens' (0 where the platens drain: nothing but the grains answers them).
  std::function<double(std::size_t wall)> pore_pressure;
  double fluid_volume_stiffness = 0;
  double platen_fluid_volume_stiffness = 0;
  // The share of the fluid's cells still full of liquid: a cavitated cell's pressure stays at the
  // vapour pressure whatever the wall does, so the water behind the walls is that much less stiff.
  double liquid_cell_fraction = 1;
  // DEM steps per fluid step where a fluid stands behind the walls: the servos' integral terms
  // learn over a fluid step's worth of steps, not more (servo_speed).
  int fluid_coupling_interval = 1;

  // Wall controls for the next step (set velocities).
  void servo_axial(double target_pa, double max_speed_m_s);
  void servo_lateral(double target_pa, double max_speed_m_s);
  void servo_isotropic(double target_pa, double max_speed_m_s);  // every wall to the same stress
  void move_platens(double closing_speed_m_s);                   // both platens, total closing speed
  void hold_volume(double volume_m3);                            // lateral wall keeps this volume after the step
  void stop_walls();

  std::size_t bottom() const { return 0; }
  std::size_t top() const { return 1; }
  const std::vector<std::size_t>& lateral() const { return lateral_; }

  double radius_scale() const { return radius_scale_; }
  double mass_scaling() const { return mass_scaling_; }
  // Every grain's mass times scaling (1 until shearing: the lab applies numerics.density_scaling there).
  void set_mass_scaling(double scaling);

  // Preparation by radius expansion with a preparation friction; each returns the porosity.
  // To the sizing porosity in the request's cell (then relaxed): the expert's fixed friction.
  double prepare_to_porosity(double friction, const std::function<void(double)>& progress,
                             const std::function<bool()>& cancelled);
  // The same with the request's preparation friction (0.1 where it gives none).
  double prepare(const std::function<void(double)>& progress, const std::function<bool()>& cancelled) {
    return prepare_to_porosity(request_.specimen.preparation_friction.value_or(0.1), progress, cancelled);
  }
  // Until the grains jam (the mean wall stress reaches jam_stress_pa), then the whole assembly
  // scaled to the grains' own sizes: the packing's density is set by the friction alone.
  double prepare_jammed(double friction, double jam_stress_pa, const std::function<void(double)>& progress,
                        const std::function<bool()>& cancelled);

  // The specimen as a value, and back (the first neighbour build carries the contact history).
  SpecimenState capture() const;
  void restore(const SpecimenState& state);

 private:
  double place_grains();
  void set_own_radii(double growth);
  double servo_speed(std::size_t wall, double target_pa, double moving_area, double max_speed, bool learn_rate = false);
  std::vector<double> integral_;  // per wall, the servo's integral term (pore fluid only)
  const TestRequest& request_;
  bool cylinder_;
  std::vector<std::size_t> lateral_;
  double solid_volume_ = 0;
  double mean_diameter_ = 0;
  double radius_scale_ = 1;
  double mass_scaling_ = 1;
  std::vector<double> placed_radius_;  // as placed, before growth
};

}  // namespace vgl::lab
