// Milliseconds per frame of the off-screen renderer for every field and view, on a synthetic
// specimen (a jittered lattice filling a cylinder, contacts between touching neighbours, fields
// that vary over the specimen), and the process's peak memory. Results: docs/benchmarks.md.
//   render_cost [GRAINS ...] [--width W --height H] [--repeat R] [--out DIR]
// llvmpipe's rasteriser threads: LP_NUM_THREADS (0: all drawing on the calling thread, one core).
// cpu_ms is the process's CPU time per frame (all threads): the one-core cost.
#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "vgl/render/render.hpp"

namespace {

vgl::lab::Snapshot lattice(int grains, double d_scale) {
  vgl::lab::Snapshot s;
  s.test_name = "synthetic specimen, " + std::to_string(grains) + " grains";
  s.shape = "cylinder";
  const double R = 0.025, H = 0.1, porosity = 0.42;
  // Diameter such that `grains` fill the cylinder at that porosity.
  const double d = d_scale * std::cbrt(6 * (1 - porosity) * M_PI * R * R * H / (M_PI * grains));
  const double a = d * 1.02;  // lattice spacing: neighbours just touch
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-0.04 * d, 0.04 * d), size(0.85, 1.0);
  for (double z = a / 2; z < H - a / 2; z += a * 0.866)
    for (double y = -R + a / 2; y < R - a / 2; y += a)
      for (double x = -R + a / 2; x < R - a / 2; x += a) {
        const double xx = x + (static_cast<int>(z / (a * 0.866)) % 2) * a / 2;
        if (std::hypot(xx, y) > R - a / 2) continue;
        s.x.push_back(xx + jitter(rng));
        s.y.push_back(y + jitter(rng));
        s.z.push_back(z + jitter(rng));
        s.radius.push_back(0.5 * d * size(rng));
      }
  const std::size_t n = s.grains();
  for (auto* v : {&s.vx, &s.vy, &s.vz, &s.dx, &s.dy, &s.dz, &s.rotation_rate_rad_s, &s.pore_pressure_pa})
    v->resize(n);
  s.layer.resize(n);
  s.broken_bonds.resize(n);
  s.axial_strain = 0.08;
  s.confining_pressure_pa = 200e3;
  s.record.q_pa = 310e3;
  s.record.p_eff_pa = 260e3;
  s.record.pore_pressure_pa = 50e3;
  for (std::size_t k = 0; k < n; ++k) {
    // A shear band along x + z = H/2 + ...: grains above it slide, grains in it spin.
    const double band = (s.z[k] - H / 2 - 0.6 * s.x[k]) / (3 * d);
    const double slide = 0.5 * (1 + std::tanh(band));
    s.dx[k] = 0.004 * slide;
    s.dz[k] = -0.008 * s.z[k] / H;
    s.vx[k] = 0.02 * slide;
    s.rotation_rate_rad_s[k] = 5 * std::exp(-band * band);
    s.pore_pressure_pa[k] = 50e3 + 100e3 * std::exp(-(s.x[k] * s.x[k] + s.y[k] * s.y[k]) / (R * R));
    s.layer[k] = static_cast<std::uint8_t>(std::min(9.0, (s.z[k] - s.dz[k]) / H * 10));
    s.broken_bonds[k] = static_cast<std::uint16_t>(std::abs(band) < 1 ? 2 : 0);
  }
  // Contacts: lattice neighbours closer than the sum of radii plus 5%; force grows with depth.
  std::vector<std::vector<std::uint32_t>> cell;
  const int nc = static_cast<int>(std::ceil(2 * R / a)) + 1, nz = static_cast<int>(std::ceil(H / a)) + 1;
  cell.resize(static_cast<std::size_t>(nc * nc * nz));
  const auto key = [&](std::size_t k) {
    const int ix = static_cast<int>((s.x[k] + R) / a), iy = static_cast<int>((s.y[k] + R) / a),
              iz = static_cast<int>(s.z[k] / a);
    return (iz * nc + iy) * nc + ix;
  };
  for (std::size_t k = 0; k < n; ++k) cell[static_cast<std::size_t>(key(k))].push_back(static_cast<std::uint32_t>(k));
  std::lognormal_distribution<double> force(0.0, 0.6);
  for (std::size_t k = 0; k < n; ++k) {
    const int c = key(k);
    const int ix = c % nc, iy = (c / nc) % nc, iz = c / (nc * nc);
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int jx = ix + dx, jy = iy + dy, jz = iz + dz;
          if (jx < 0 || jy < 0 || jz < 0 || jx >= nc || jy >= nc || jz >= nz) continue;
          for (std::uint32_t j : cell[static_cast<std::size_t>((jz * nc + jy) * nc + jx)]) {
            if (j <= k) continue;
            const double dist = std::hypot(s.x[k] - s.x[j], s.y[k] - s.y[j], s.z[k] - s.z[j]);
            if (dist > 1.2 * (s.radius[k] + s.radius[j])) continue;
            s.contact_i.push_back(static_cast<std::uint32_t>(k));
            s.contact_j.push_back(j);
          }
        }
  }
  // Keep a coordination number of about 5.5 (2.75 contacts per grain), as a consolidated packing has.
  std::bernoulli_distribution keep(std::min(1.0, 2.75 * static_cast<double>(n) / static_cast<double>(s.contacts())));
  std::vector<std::uint32_t> ci, cj;
  for (std::size_t c = 0; c < s.contacts(); ++c)
    if (keep(rng)) {
      ci.push_back(s.contact_i[c]);
      cj.push_back(s.contact_j[c]);
      s.contact_normal_force_n.push_back(200e3 * d * d * force(rng));
      s.contact_shear_force_n.push_back(0);
    }
  s.contact_i = ci;
  s.contact_j = cj;
  s.bounds[0] = s.bounds[2] = -R;
  s.bounds[1] = s.bounds[3] = R;
  s.bounds[4] = 0;
  s.bounds[5] = H;
  return s;
}

// The lattice packs less densely than the porosity says: shrink the grains until the count is near.
vgl::lab::Snapshot synthetic(int grains) {
  double scale = 1;
  vgl::lab::Snapshot s = lattice(grains, scale);
  for (int k = 0; k < 4 && s.grains() < 0.98 * grains; ++k) {
    scale *= std::cbrt(static_cast<double>(s.grains()) / grains);
    s = lattice(grains, scale);
  }
  return s;
}

double lab_state_mb(const vgl::lab::Snapshot& s) { return vgl::lab::encode_snapshot(s).size() / 1e6; }

// CPU time of the whole process (every llvmpipe thread), ms.
double cpu_ms() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return 1e3 * (u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-3 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss / 1024.0;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace vgl::render;
  std::vector<int> sizes;
  int width = 1024, height = 768, repeat = 3;
  std::string out;
  for (int k = 1; k < argc; ++k) {
    const std::string a = argv[k];
    if (a == "--width" && k + 1 < argc) width = std::atoi(argv[++k]);
    else if (a == "--height" && k + 1 < argc) height = std::atoi(argv[++k]);
    else if (a == "--repeat" && k + 1 < argc) repeat = std::atoi(argv[++k]);
    else if (a == "--out" && k + 1 < argc) out = argv[++k];
    else sizes.push_back(std::atoi(a.c_str()));
  }
  if (sizes.empty()) sizes = {5000, 50000};
  std::printf("# %s, %dx%d, LP_NUM_THREADS=%s, best of %d\n", gl_version().c_str(), width, height,
              std::getenv("LP_NUM_THREADS") ? std::getenv("LP_NUM_THREADS") : "(default)", repeat);
  std::printf("%-8s %-14s %-12s %9s %9s %9s\n", "grains", "field", "view", "ms/frame", "cpu_ms", "rss_MB");
  for (int grains : sizes) {
    const double rss0 = peak_rss_mb();
    const vgl::lab::Snapshot s = synthetic(grains);
    std::printf("# %zu grains, %zu contacts: snapshot %.1f MB as state (encode_snapshot), peak RSS %.0f MB before drawing\n",
                s.grains(), s.contacts(), lab_state_mb(s), rss0);
    render(s, RenderOptions{});  // the first frame compiles the shaders
    for (const auto& f : fields())
      for (const auto& v : views()) {
        RenderOptions o;
        o.field = f.field;
        o.view = v.view;
        o.width = width;
        o.height = height;
        double best = 1e300, best_cpu = 1e300;
        Image img;
        for (int r = 0; r < repeat; ++r) {
          const auto t0 = std::chrono::steady_clock::now();
          const double c0 = cpu_ms();
          img = render(s, o);
          best_cpu = std::min(best_cpu, cpu_ms() - c0);
          best = std::min(best, std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
        }
        std::printf("%-8zu %-14s %-12s %9.1f %9.1f %9.0f\n", s.grains(), std::string(f.name).c_str(),
                    std::string(v.name).c_str(), best, best_cpu, peak_rss_mb());
        std::fflush(stdout);
        if (!out.empty())
          std::ofstream(out + "/" + std::to_string(grains) + "-" + std::string(f.name) + "-" + std::string(v.name) +
                        ".png")
              << encode_png(img);
      }
  }
}
