// The off-screen renderer: an OSMesa core-profile context, sphere impostors, force-chain
// ribbons and wall meshes, then the colour bar and caption drawn on the read-back image.
#include "vgl/render/render.hpp"

#define GL_GLEXT_PROTOTYPES 1
#include <GL/osmesa.h>
#include <GL/gl.h>
#include <GL/glext.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <numbers>
#include <sstream>

#include "text.hpp"

namespace vgl::render {

namespace {

constexpr std::array<FieldInfo, 7> kFields{{
    {Field::pore_pressure, "pore_pressure", "pore pressure", "kPa"},
    {Field::displacement, "displacement", "displacement since shearing began", "mm"},
    {Field::rotation, "rotation", "rotation rate", "rad/s"},
    {Field::speed, "speed", "speed", "mm/s"},
    {Field::layers, "layers", "layers painted when shearing began", ""},
    {Field::broken_bonds, "broken_bonds", "broken bonds per grain", ""},
    {Field::force_chains, "force_chains", "contact normal force", "N"},
}};
constexpr std::array<ViewInfo, 3> kViews{{
    {View::perspective, "perspective", "3/4 view, near half cut away"},
    {View::section, "section", "vertical section through the axis"},
    {View::top, "top", "from the top, cut at mid-height"},
}};

// ---- small linear algebra (column-major 4x4, as OpenGL takes it) -----------------------

struct V3 {
  double x = 0, y = 0, z = 0;
};
V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
V3 operator-(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
V3 operator*(V3 a, double s) { return {a.x * s, a.y * s, a.z * s}; }
double dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
V3 cross(V3 a, V3 b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
V3 unit(V3 a) { return a * (1.0 / std::sqrt(dot(a, a))); }

using Mat4 = std::array<float, 16>;

Mat4 look_at(V3 eye, V3 target, V3 up) {
  const V3 f = unit(target - eye), s = unit(cross(f, up)), u = cross(s, f);
  Mat4 m{};
  m[0] = static_cast<float>(s.x), m[4] = static_cast<float>(s.y), m[8] = static_cast<float>(s.z);
  m[1] = static_cast<float>(u.x), m[5] = static_cast<float>(u.y), m[9] = static_cast<float>(u.z);
  m[2] = static_cast<float>(-f.x), m[6] = static_cast<float>(-f.y), m[10] = static_cast<float>(-f.z);
  m[12] = static_cast<float>(-dot(s, eye));
  m[13] = static_cast<float>(-dot(u, eye));
  m[14] = static_cast<float>(dot(f, eye));
  m[15] = 1;
  return m;
}

Mat4 perspective(double fovy, double aspect, double near, double far) {
  const double f = 1 / std::tan(fovy / 2);
  Mat4 m{};
  m[0] = static_cast<float>(f / aspect);
  m[5] = static_cast<float>(f);
  m[10] = static_cast<float>((far + near) / (near - far));
  m[11] = -1;
  m[14] = static_cast<float>(2 * far * near / (near - far));
  return m;
}

Mat4 orthographic(double half_w, double half_h, double near, double far) {
  Mat4 m{};
  m[0] = static_cast<float>(1 / half_w);
  m[5] = static_cast<float>(1 / half_h);
  m[10] = static_cast<float>(-2 / (far - near));
  m[14] = static_cast<float>(-(far + near) / (far - near));
  m[15] = 1;
  return m;
}

// ---- colours ------------------------------------------------------------------------------

struct Stop {
  double t;
  double r, g, b;
};

Rgb ramp(std::initializer_list<Stop> stops, double t) {
  t = std::clamp(std::isfinite(t) ? t : 0.0, 0.0, 1.0);
  const Stop* prev = stops.begin();
  for (const Stop* s = stops.begin(); s != stops.end(); ++s) {
    if (t <= s->t) {
      const double w = s->t > prev->t ? (t - prev->t) / (s->t - prev->t) : 0;
      const auto mix = [w](double a, double b) { return static_cast<std::uint8_t>(std::lround(a + w * (b - a))); };
      return {mix(prev->r, s->r), mix(prev->g, s->g), mix(prev->b, s->b)};
    }
    prev = s;
  }
  return {static_cast<std::uint8_t>(prev->r), static_cast<std::uint8_t>(prev->g), static_cast<std::uint8_t>(prev->b)};
}

// ---- the OpenGL side ----------------------------------------------------------------------

const char* kSphereVs = R"(#version 330 core
layout(location = 0) in vec2 corner;
layout(location = 1) in vec4 sphere;
layout(location = 2) in vec3 colour;
uniform mat4 view;
uniform mat4 proj;
out vec3 v_pos;
flat out vec3 v_centre;
flat out float v_radius;
flat out vec3 v_colour;
void main() {
  vec3 c = (view * vec4(sphere.xyz, 1.0)).xyz;
  float r = sphere.w;
  // A quad in front of the sphere, large enough to hold its silhouette off the axis too.
  vec3 p = c + vec3(corner * r * 1.25, r);
  v_pos = p;
  v_centre = c;
  v_radius = r;
  v_colour = colour;
  gl_Position = proj * vec4(p, 1.0);
}
)";

const char* kSphereFs = R"(#version 330 core
in vec3 v_pos;
flat in vec3 v_centre;
flat in float v_radius;
flat in vec3 v_colour;
uniform mat4 proj;
uniform bool ortho;
uniform vec3 light;
out vec4 frag;
void main() {
  vec3 ro = ortho ? vec3(v_pos.xy, 0.0) : vec3(0.0);
  vec3 rd = ortho ? vec3(0.0, 0.0, -1.0) : normalize(v_pos);
  vec3 oc = ro - v_centre;
  float b = dot(oc, rd);
  float h = b * b - (dot(oc, oc) - v_radius * v_radius);
  if (h < 0.0) discard;
  vec3 hit = ro + (-b - sqrt(h)) * rd;
  vec3 n = (hit - v_centre) / v_radius;
  float diffuse = max(dot(n, light), 0.0);
  float spec = pow(max(dot(reflect(-light, n), -rd), 0.0), 40.0);
  frag = vec4(v_colour * (0.3 + 0.7 * diffuse) + vec3(0.22 * spec), 1.0);
  vec4 clip = proj * vec4(hit, 1.0);
  gl_FragDepth = 0.5 * clip.z / clip.w + 0.5;
}
)";

const char* kChainVs = R"(#version 330 core
layout(location = 0) in vec2 corner;
layout(location = 1) in vec4 a_width;
layout(location = 2) in vec3 b;
layout(location = 3) in vec3 colour;
uniform mat4 view;
uniform mat4 proj;
uniform bool ortho;
out float v_across;
flat out vec3 v_colour;
void main() {
  vec3 A = (view * vec4(a_width.xyz, 1.0)).xyz;
  vec3 B = (view * vec4(b, 1.0)).xyz;
  vec3 P = mix(A, B, corner.x);
  vec3 to_eye = ortho ? vec3(0.0, 0.0, 1.0) : normalize(-P);
  vec3 side = cross(B - A, to_eye);
  float l = length(side);
  side = l > 1e-12 ? side / l : vec3(1.0, 0.0, 0.0);
  float w = a_width.w;
  P += side * (corner.y * 0.5 * w) + to_eye * (0.5 * w);
  v_across = corner.y;
  v_colour = colour;
  gl_Position = proj * vec4(P, 1.0);
}
)";

const char* kChainFs = R"(#version 330 core
in float v_across;
flat in vec3 v_colour;
out vec4 frag;
void main() {
  float s = sqrt(max(1.0 - v_across * v_across, 0.0));  // a cylinder's brightness across it
  frag = vec4(v_colour * (0.35 + 0.65 * s) + vec3(0.15 * pow(s, 12.0)), 1.0);
}
)";

const char* kMeshVs = R"(#version 330 core
layout(location = 0) in vec3 pos;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec3 colour;
uniform mat4 view;
uniform mat4 proj;
out vec3 v_normal;
out vec3 v_colour;
void main() {
  v_normal = mat3(view) * normal;
  v_colour = colour;
  gl_Position = proj * view * vec4(pos, 1.0);
}
)";

const char* kMeshFs = R"(#version 330 core
in vec3 v_normal;
in vec3 v_colour;
uniform vec3 light;
out vec4 frag;
void main() {
  float d = abs(dot(normalize(v_normal), light));
  frag = vec4(v_colour * (0.55 + 0.45 * d), 1.0);
}
)";

GLuint compile(GLenum kind, const char* source) {
  const GLuint s = glCreateShader(kind);
  glShaderSource(s, 1, &source, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[2048];
    glGetShaderInfoLog(s, sizeof log, nullptr, log);
    throw RenderError(std::string("renderer: a shader does not compile: ") + log);
  }
  return s;
}

GLuint program(const char* vs, const char* fs) {
  const GLuint p = glCreateProgram();
  const GLuint v = compile(GL_VERTEX_SHADER, vs), f = compile(GL_FRAGMENT_SHADER, fs);
  glAttachShader(p, v);
  glAttachShader(p, f);
  glLinkProgram(p);
  glDeleteShader(v);
  glDeleteShader(f);
  GLint ok = 0;
  glGetProgramiv(p, GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[2048];
    glGetProgramInfoLog(p, sizeof log, nullptr, log);
    throw RenderError(std::string("renderer: shaders do not link: ") + log);
  }
  return p;
}

// One OSMesa context for the process, made current by whichever thread draws (under the mutex).
class Gl {
 public:
  static Gl& get() {
    static Gl gl;
    return gl;
  }
  std::mutex mutex;

  // Binds the context to a w x h RGBA buffer; creates the programs on first use.
  void bind(int w, int h) {
    if (buffer_.size() != static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 4)
      buffer_.assign(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 4, 0);
    if (!OSMesaMakeCurrent(ctx_, buffer_.data(), GL_UNSIGNED_BYTE, w, h))
      throw RenderError("renderer: OSMesaMakeCurrent failed for a " + std::to_string(w) + "x" + std::to_string(h) +
                        " image");
    if (!sphere_) {
      const char* v = reinterpret_cast<const char*>(glGetString(GL_VERSION));
      version_ = std::string(v ? v : "?") + " " + reinterpret_cast<const char*>(glGetString(GL_RENDERER));
      int major = 0, minor = 0;
      if (!v || std::sscanf(v, "%d.%d", &major, &minor) != 2 || major * 10 + minor < 33)
        throw RenderError("renderer: OSMesa gave OpenGL " + std::string(v ? v : "(none)") + ", it needs 3.3 core");
      sphere_ = program(kSphereVs, kSphereFs);
      chain_ = program(kChainVs, kChainFs);
      mesh_ = program(kMeshVs, kMeshFs);
      glGenVertexArrays(1, &vao_);
      glGenBuffers(3, vbo_);
    }
  }
  // Unbinds the context from this thread, so that another thread may bind it next.
  void release() { OSMesaMakeCurrent(nullptr, nullptr, 0, 0, 0); }
  const std::vector<std::uint8_t>& buffer() const { return buffer_; }
  const std::string& version() const { return version_; }
  GLuint sphere_ = 0, chain_ = 0, mesh_ = 0, vao_ = 0, vbo_[3] = {0, 0, 0};

 private:
  Gl() {
    const int attribs[] = {OSMESA_FORMAT,
                           OSMESA_RGBA,
                           OSMESA_DEPTH_BITS,
                           24,
                           OSMESA_STENCIL_BITS,
                           0,
                           OSMESA_ACCUM_BITS,
                           0,
                           OSMESA_PROFILE,
                           OSMESA_CORE_PROFILE,
                           OSMESA_CONTEXT_MAJOR_VERSION,
                           3,
                           OSMESA_CONTEXT_MINOR_VERSION,
                           3,
                           0};
    ctx_ = OSMesaCreateContextAttribs(attribs, nullptr);
    if (!ctx_)
      throw RenderError(
          "renderer: OSMesa could not create an OpenGL 3.3 core context (is Mesa's libosmesa6 with llvmpipe "
          "installed?)");
  }
  OSMesaContext ctx_ = nullptr;
  std::vector<std::uint8_t> buffer_;
  std::string version_;
};

void set_matrix(GLuint prog, const char* name, const Mat4& m) {
  glUniformMatrix4fv(glGetUniformLocation(prog, name), 1, GL_FALSE, m.data());
}

// Instanced draw: a unit quad (4 corners) per instance, per-instance attributes from `data`.
void draw_instanced(Gl& gl, const std::vector<float>& corners, const std::vector<float>& data,
                    std::initializer_list<int> sizes, std::size_t count) {
  if (count == 0) return;
  glBindVertexArray(gl.vao_);
  glBindBuffer(GL_ARRAY_BUFFER, gl.vbo_[0]);
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(corners.size() * sizeof(float)), corners.data(),
               GL_STREAM_DRAW);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, 0, nullptr);
  glVertexAttribDivisor(0, 0);
  glBindBuffer(GL_ARRAY_BUFFER, gl.vbo_[1]);
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(data.size() * sizeof(float)), data.data(), GL_STREAM_DRAW);
  int stride = 0;
  for (int s : sizes) stride += s;
  int offset = 0, loc = 1;
  for (int s : sizes) {
    glEnableVertexAttribArray(static_cast<GLuint>(loc));
    glVertexAttribPointer(static_cast<GLuint>(loc), s, GL_FLOAT, GL_FALSE, stride * static_cast<int>(sizeof(float)),
                          reinterpret_cast<const void*>(static_cast<std::uintptr_t>(offset * sizeof(float))));
    glVertexAttribDivisor(static_cast<GLuint>(loc), 1);
    offset += s;
    ++loc;
  }
  glDrawArraysInstanced(GL_TRIANGLE_STRIP, 0, 4, static_cast<GLsizei>(count));
  for (int k = 0; k < loc; ++k) {
    glVertexAttribDivisor(static_cast<GLuint>(k), 0);
    glDisableVertexAttribArray(static_cast<GLuint>(k));
  }
}

// Triangles with position, normal and colour per vertex (9 floats).
struct Mesh {
  std::vector<float> v;
  void vertex(V3 p, V3 n, Rgb c) {
    for (double x : {p.x, p.y, p.z, n.x, n.y, n.z}) v.push_back(static_cast<float>(x));
    for (std::uint8_t x : {c.r, c.g, c.b}) v.push_back(static_cast<float>(x) / 255.0f);
  }
  void quad(V3 a, V3 b, V3 c, V3 d, V3 n, Rgb col) {
    for (V3 p : {a, b, c, a, c, d}) vertex(p, n, col);
  }
};

void draw_mesh(Gl& gl, const Mesh& mesh) {
  if (mesh.v.empty()) return;
  glBindVertexArray(gl.vao_);
  glBindBuffer(GL_ARRAY_BUFFER, gl.vbo_[2]);
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(mesh.v.size() * sizeof(float)), mesh.v.data(),
               GL_STREAM_DRAW);
  for (GLuint k = 0; k < 3; ++k) {
    glEnableVertexAttribArray(k);
    glVertexAttribPointer(k, 3, GL_FLOAT, GL_FALSE, 9 * sizeof(float),
                          reinterpret_cast<const void*>(static_cast<std::uintptr_t>(3 * k * sizeof(float))));
  }
  glDrawArrays(GL_TRIANGLES, 0, static_cast<GLsizei>(mesh.v.size() / 9));
  for (GLuint k = 0; k < 3; ++k) glDisableVertexAttribArray(k);
}

// ---- the scene: what is drawn, where the camera is ------------------------------------------

constexpr Rgb kPlaten{150, 155, 165};
constexpr Rgb kMembrane{222, 224, 228};
constexpr Rgb kGhost{205, 205, 205};
constexpr double kFovY = 28 * std::numbers::pi / 180;

struct Frame {
  V3 centre;           // of the specimen
  double half_xy = 0;  // largest half-width of the cell
  double half_z = 0;   // half height
  double mean_d = 0;   // mean grain diameter
  V3 cut_normal{1, 0, 0};  // perspective: grains beyond this side of the axis are cut away
};

struct Camera {
  Mat4 view, proj;
  bool ortho = false;
  V3 eye_dir;  // unit, from the specimen towards the eye
};

Camera camera_for(View v, const Frame& f, double aspect) {
  Camera c;
  const double platen = 0.05 * f.half_z;
  if (v == View::perspective) {
    // Azimuth 40 degrees off the cut plane's normal, 20 degrees above the horizon.
    const double az = -40 * std::numbers::pi / 180, el = 20 * std::numbers::pi / 180;
    c.eye_dir = {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
    const double rho = std::sqrt(f.half_xy * f.half_xy + (f.half_z + platen) * (f.half_z + platen));
    // Distance: the cell's corners (platens included) fill 94% of the viewport's tighter side.
    double dist = rho / std::sin(kFovY / 2);
    for (int iter = 0; iter < 4; ++iter) {
      c.view = look_at(f.centre + c.eye_dir * dist, f.centre, {0, 0, 1});
      c.proj = perspective(kFovY, aspect, std::max(dist - 2 * rho, 0.05 * dist), dist + 2 * rho);
      double extent = 0;
      for (int k = 0; k < 8; ++k) {
        const double a = 2 * std::numbers::pi * k / 8;
        for (double zs : {-1.0, 1.0}) {
          const V3 p = f.centre + V3{1.06 * f.half_xy * std::cos(a), 1.06 * f.half_xy * std::sin(a), zs * (f.half_z + platen)};
          const Mat4& v = c.view;
          const double vx = v[0] * p.x + v[4] * p.y + v[8] * p.z + v[12];
          const double vy = v[1] * p.x + v[5] * p.y + v[9] * p.z + v[13];
          const double vz = v[2] * p.x + v[6] * p.y + v[10] * p.z + v[14];
          const double t = std::tan(kFovY / 2);
          extent = std::max({extent, std::abs(vx / (-vz * t * aspect)), std::abs(vy / (-vz * t))});
        }
      }
      dist *= extent / 0.94;
    }
    c.view = look_at(f.centre + c.eye_dir * dist, f.centre, {0, 0, 1});
    c.proj = perspective(kFovY, aspect, std::max(dist - 2 * rho, 0.05 * dist), dist + 2 * rho);
    return c;
  }
  c.ortho = true;
  double hw = 0, hh = 0;
  V3 up;
  if (v == View::section) {
    c.eye_dir = {0, -1, 0};
    up = {0, 0, 1};
    hw = 1.12 * f.half_xy;
    hh = 1.06 * (f.half_z + platen);
  } else {
    c.eye_dir = {0, 0, 1};
    up = {0, 1, 0};
    hw = hh = 1.1 * f.half_xy;
  }
  if (hw / hh < aspect)
    hw = hh * aspect;
  else
    hh = hw / aspect;
  const double span = 4 * std::max(f.half_xy, f.half_z);
  c.view = look_at(f.centre + c.eye_dir * span, f.centre, up);
  c.proj = orthographic(hw, hh, 0.25 * span, 2 * span);
  return c;
}

// Whether a point stays in the picture: the cut of each view.
struct Cut {
  View view;
  Frame f;
  bool keeps(V3 p, double slab) const {
    const V3 d = p - f.centre;
    switch (view) {
      case View::perspective:
        return dot(d, f.cut_normal) <= 0;
      case View::section:
        return std::abs(d.y) <= slab;
      case View::top:
        return d.z <= 0 && d.z >= -slab;
    }
    return true;
  }
};

void wall_mesh(Mesh& mesh, const lab::Snapshot& s, const Frame& f, View view, V3 eye_dir) {
  const double z0 = s.bounds[4], z1 = s.bounds[5], t = 0.05 * f.half_z;
  const bool cylinder = s.shape == "cylinder";
  const int seg = 96;
  const double R = cylinder ? s.bounds[1] : 0;
  // Platens (not the top one in the view from the top: that view looks at a cut below it).
  for (int side = 0; side < 2; ++side) {
    if (view == View::top && side == 1) continue;
    const double za = side == 0 ? z0 - t : z1, zb = side == 0 ? z0 : z1 + t;
    if (cylinder) {
      const double Rp = 1.06 * R;
      for (int k = 0; k < seg; ++k) {
        const double a0 = 2 * std::numbers::pi * k / seg, a1 = 2 * std::numbers::pi * (k + 1) / seg;
        const V3 p0{Rp * std::cos(a0), Rp * std::sin(a0), 0}, p1{Rp * std::cos(a1), Rp * std::sin(a1), 0};
        const V3 n{std::cos(0.5 * (a0 + a1)), std::sin(0.5 * (a0 + a1)), 0};
        mesh.quad(p0 + V3{0, 0, za}, p1 + V3{0, 0, za}, p1 + V3{0, 0, zb}, p0 + V3{0, 0, zb}, n, kPlaten);
        for (double z : {za, zb}) {
          const V3 c{0, 0, z};
          mesh.vertex(c, {0, 0, 1}, kPlaten);
          mesh.vertex(p0 + c, {0, 0, 1}, kPlaten);
          mesh.vertex(p1 + c, {0, 0, 1}, kPlaten);
        }
      }
    } else {
      const double x0 = s.bounds[0] - 0.06 * f.half_xy, x1 = s.bounds[1] + 0.06 * f.half_xy;
      const double y0 = s.bounds[2] - 0.06 * f.half_xy, y1 = s.bounds[3] + 0.06 * f.half_xy;
      for (double z : {za, zb}) mesh.quad({x0, y0, z}, {x1, y0, z}, {x1, y1, z}, {x0, y1, z}, {0, 0, 1}, kPlaten);
      mesh.quad({x0, y0, za}, {x1, y0, za}, {x1, y0, zb}, {x0, y0, zb}, {0, -1, 0}, kPlaten);
      mesh.quad({x0, y1, za}, {x1, y1, za}, {x1, y1, zb}, {x0, y1, zb}, {0, 1, 0}, kPlaten);
      mesh.quad({x0, y0, za}, {x0, y1, za}, {x0, y1, zb}, {x0, y0, zb}, {-1, 0, 0}, kPlaten);
      mesh.quad({x1, y0, za}, {x1, y1, za}, {x1, y1, zb}, {x1, y0, zb}, {1, 0, 0}, kPlaten);
    }
  }
  // The lateral wall: its far side, seen from inside, behind the grains; from the top, its rim.
  if (view == View::top) {
    const double z = f.centre.z, w = 0.025 * f.half_xy;
    if (cylinder) {
      for (int k = 0; k < seg; ++k) {
        const double a0 = 2 * std::numbers::pi * k / seg, a1 = 2 * std::numbers::pi * (k + 1) / seg;
        const V3 u0{std::cos(a0), std::sin(a0), 0}, u1{std::cos(a1), std::sin(a1), 0};
        mesh.quad(u0 * R + V3{0, 0, z}, u1 * R + V3{0, 0, z}, u1 * (R + w) + V3{0, 0, z}, u0 * (R + w) + V3{0, 0, z},
                  {0, 0, 1}, kPlaten);
      }
    } else {
      const double x0 = s.bounds[0], x1 = s.bounds[1], y0 = s.bounds[2], y1 = s.bounds[3];
      mesh.quad({x0 - w, y0 - w, z}, {x1 + w, y0 - w, z}, {x1 + w, y0, z}, {x0 - w, y0, z}, {0, 0, 1}, kPlaten);
      mesh.quad({x0 - w, y1, z}, {x1 + w, y1, z}, {x1 + w, y1 + w, z}, {x0 - w, y1 + w, z}, {0, 0, 1}, kPlaten);
      mesh.quad({x0 - w, y0, z}, {x0, y0, z}, {x0, y1, z}, {x0 - w, y1, z}, {0, 0, 1}, kPlaten);
      mesh.quad({x1, y0, z}, {x1 + w, y0, z}, {x1 + w, y1, z}, {x1, y1, z}, {0, 0, 1}, kPlaten);
    }
    return;
  }
  if (cylinder) {
    for (int k = 0; k < seg; ++k) {
      const double a0 = 2 * std::numbers::pi * k / seg, a1 = 2 * std::numbers::pi * (k + 1) / seg;
      const V3 n{std::cos(0.5 * (a0 + a1)), std::sin(0.5 * (a0 + a1)), 0};
      if (dot(n, eye_dir) > 0) continue;  // the near side is cut away
      const V3 p0{R * std::cos(a0), R * std::sin(a0), 0}, p1{R * std::cos(a1), R * std::sin(a1), 0};
      mesh.quad(p0 + V3{0, 0, z0}, p1 + V3{0, 0, z0}, p1 + V3{0, 0, z1}, p0 + V3{0, 0, z1}, n * -1, kMembrane);
    }
  } else {
    const double x0 = s.bounds[0], x1 = s.bounds[1], y0 = s.bounds[2], y1 = s.bounds[3];
    const struct {
      V3 n, a, b, c, d;
    } faces[] = {{{0, -1, 0}, {x0, y0, z0}, {x1, y0, z0}, {x1, y0, z1}, {x0, y0, z1}},
                 {{0, 1, 0}, {x0, y1, z0}, {x1, y1, z0}, {x1, y1, z1}, {x0, y1, z1}},
                 {{-1, 0, 0}, {x0, y0, z0}, {x0, y1, z0}, {x0, y1, z1}, {x0, y0, z1}},
                 {{1, 0, 0}, {x1, y0, z0}, {x1, y1, z0}, {x1, y1, z1}, {x1, y0, z1}}};
    for (const auto& q : faces)
      if (dot(q.n, eye_dir) < 0) mesh.quad(q.a, q.b, q.c, q.d, q.n * -1, kMembrane);
  }
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const auto k = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// A field's value per grain and the range of its colour bar (in display units).
struct Scale {
  std::vector<double> value;  // display units
  double lo = 0, hi = 1;
};

Scale grain_scale(const lab::Snapshot& s, Field field, const Frame& f) {
  Scale sc;
  const std::size_t n = s.grains();
  sc.value.assign(n, 0.0);
  switch (field) {
    case Field::pore_pressure: {
      for (std::size_t k = 0; k < n; ++k)
        sc.value[k] = 1e-3 * (s.pore_pressure_pa.empty() ? s.record.pore_pressure_pa : s.pore_pressure_pa[k]);
      // From the back pressure to the confining pressure: u at sigma_3 is liquefaction.
      sc.lo = 1e-3 * s.back_pressure_pa;
      sc.hi = std::max(1e-3 * s.confining_pressure_pa, sc.lo + 1e-3);
      break;
    }
    case Field::displacement: {
      for (std::size_t k = 0; k < n; ++k)
        sc.value[k] = 1e3 * std::sqrt(s.dx[k] * s.dx[k] + s.dy[k] * s.dy[k] + s.dz[k] * s.dz[k]);
      // Each platen has moved half the axial shortening; a grain at a platen moved that far.
      const double h0 = (s.bounds[5] - s.bounds[4]) / std::max(1e-9, 1 - s.axial_strain);
      sc.hi = 1e3 * std::max(0.5 * s.axial_strain * h0, 0.05 * f.mean_d);
      break;
    }
    case Field::rotation:
      sc.value = s.rotation_rate_rad_s;
      sc.hi = std::max(percentile(sc.value, 0.98), 1e-9);
      break;
    case Field::speed:
      for (std::size_t k = 0; k < n; ++k) sc.value[k] = 1e3 * s.speed(k);
      sc.hi = std::max(percentile(sc.value, 0.98), 1e-9);
      break;
    case Field::layers:
      for (std::size_t k = 0; k < n; ++k) sc.value[k] = s.layer[k];
      sc.hi = lab::kLayerCount - 1;
      break;
    case Field::broken_bonds: {
      double mx = 1;
      for (std::size_t k = 0; k < n; ++k) mx = std::max(mx, sc.value[k] = s.broken_bonds[k]);
      sc.hi = mx;
      break;
    }
    case Field::force_chains:
      break;
  }
  return sc;
}

void push_rgb(std::vector<float>& out, Rgb c) {
  out.push_back(c.r / 255.0f);
  out.push_back(c.g / 255.0f);
  out.push_back(c.b / 255.0f);
}

std::string number(double v) {
  char buf[32];
  const double a = std::abs(v);
  if (a != 0 && (a < 0.01 || a >= 1e5))
    std::snprintf(buf, sizeof buf, "%.2g", v);
  else if (a >= 100)
    std::snprintf(buf, sizeof buf, "%.0f", v);
  else
    std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

// The colour bar and caption, drawn on the image.
void annotate(Image& img, const lab::Snapshot& s, const RenderOptions& o, const Scale& sc, int bar_x) {
  Text& text = Text::get();
  const int H = img.height, W = img.width;
  const int px = std::clamp(static_cast<int>(std::lround(H * 0.03)), 8, 40);
  const Rgb ink{40, 40, 46}, grey{95, 95, 105};
  // Caption: test name; axial strain, q, p', u.
  const int margin = std::max(4, px / 2);
  int y = margin + px;
  text.draw(img, s.test_name.empty() ? "vgl test" : s.test_name, margin, y, static_cast<int>(px * 1.2), ink);
  y += static_cast<int>(px * 1.5);
  char line[256];
  std::snprintf(line, sizeof line, "axial strain %.2f %%    q %s kPa    p' %s kPa    u %s kPa", 100 * s.axial_strain,
                number(1e-3 * s.record.q_pa).c_str(), number(1e-3 * s.record.p_eff_pa).c_str(),
                number(1e-3 * s.record.pore_pressure_pa).c_str());
  text.draw(img, line, margin, y, px, grey);
  text.draw(img, std::string(info(o.view).label), margin, H - margin, std::max(8, px * 4 / 5), grey);
  // Colour bar: the field's name and units above it, its range beside it.
  const FieldInfo& fi = info(o.field);
  const int bw = std::max(8, W / 48), top = static_cast<int>(H * 0.28), bottom = static_cast<int>(H * 0.85);
  const int bx = bar_x;
  const std::string title = std::string(fi.label);
  // The title wraps onto two lines where it is wider than the space right of the bar's left edge.
  const int room = W - bx - margin;
  const int tpx = std::max(8, px * 9 / 10);
  // Words wrap onto more lines where the title is wider than the room right of the bar's edge.
  std::vector<std::string> title_lines;
  {
    std::string line, word;
    std::stringstream words(title);
    while (words >> word) {
      const std::string wider = line.empty() ? word : line + " " + word;
      if (!line.empty() && text.width(wider, tpx) > room) {
        title_lines.push_back(line);
        line = word;
      } else {
        line = wider;
      }
    }
    if (!line.empty()) title_lines.push_back(line);
  }
  int ty = top - static_cast<int>(tpx * 0.8) - (static_cast<int>(title_lines.size()) - 1) * tpx * 5 / 4;
  if (!fi.units.empty()) ty -= tpx * 5 / 4;
  for (const auto& l : title_lines) {
    text.draw(img, l, bx, ty, tpx, ink);
    ty += tpx * 5 / 4;
  }
  if (!fi.units.empty()) {
    std::string units = "(";
    units.append(fi.units).append(")");
    text.draw(img, units, bx, ty, tpx, grey);
  }
  const bool discrete = o.field == Field::layers;
  for (int yy = top; yy < bottom; ++yy) {
    double t = 1.0 - static_cast<double>(yy - top) / std::max(1, bottom - top - 1);
    if (discrete) t = std::floor(t * (lab::kLayerCount - 1e-9)) / (lab::kLayerCount - 1);
    const Rgb c = colour_of(o.field, t);
    for (int xx = bx; xx < bx + bw && xx < W; ++xx) {
      const std::size_t k = 3 * (static_cast<std::size_t>(yy) * static_cast<std::size_t>(W) + static_cast<std::size_t>(xx));
      img.rgb[k] = c.r;
      img.rgb[k + 1] = c.g;
      img.rgb[k + 2] = c.b;
    }
  }
  const int lx = bx + bw + std::max(3, px / 3), lpx = std::max(8, px * 4 / 5);
  if (discrete) {
    text.draw(img, "top", lx, top + lpx, lpx, grey);
    text.draw(img, "bottom", lx, bottom, lpx, grey);
  } else {
    for (int k = 0; k <= 4; ++k) {
      const double t = k / 4.0;
      const int yy = static_cast<int>(bottom - t * (bottom - top));
      text.draw(img, number(sc.lo + t * (sc.hi - sc.lo)), lx, yy + lpx / 3, lpx, grey);
    }
  }
}

}  // namespace

const std::array<FieldInfo, 7>& fields() { return kFields; }
const std::array<ViewInfo, 3>& views() { return kViews; }

std::optional<Field> field_named(std::string_view name) {
  for (const auto& f : kFields)
    if (f.name == name) return f.field;
  return std::nullopt;
}
std::optional<View> view_named(std::string_view name) {
  for (const auto& v : kViews)
    if (v.name == name) return v.view;
  return std::nullopt;
}
const FieldInfo& info(Field field) { return kFields[static_cast<std::size_t>(field)]; }
const ViewInfo& info(View view) { return kViews[static_cast<std::size_t>(view)]; }

Rgb colour_of(Field field, double t) {
  switch (field) {
    case Field::pore_pressure:  // blue (back pressure) to red (the confining pressure)
      return ramp({{0, 59, 76, 192}, {0.5, 221, 221, 221}, {1, 180, 4, 38}}, t);
    case Field::displacement:
    case Field::speed:  // viridis
      return ramp({{0, 68, 1, 84}, {0.25, 59, 82, 139}, {0.5, 33, 145, 140}, {0.75, 94, 201, 98}, {1, 253, 231, 37}},
                  t);
    case Field::rotation:  // inferno, without its darkest end
      return ramp({{0, 40, 11, 84}, {0.3, 120, 28, 109}, {0.55, 188, 55, 84}, {0.8, 249, 142, 9}, {1, 252, 255, 164}},
                  t);
    case Field::layers: {  // alternating stripes of coloured sand
      const int layer = static_cast<int>(std::lround(std::clamp(t, 0.0, 1.0) * (lab::kLayerCount - 1)));
      return layer % 2 == 0 ? Rgb{226, 200, 150} : Rgb{168, 62, 48};
    }
    case Field::broken_bonds:  // grey where none broke, then yellow to dark red
      if (t <= 0) return {190, 190, 190};
      return ramp({{0, 254, 217, 118}, {0.5, 240, 59, 32}, {1, 128, 0, 38}}, t);
    case Field::force_chains:  // YlOrRd
      return ramp({{0, 255, 237, 160}, {0.3, 254, 178, 76}, {0.65, 240, 59, 32}, {1, 128, 0, 38}}, t);
  }
  return {};
}

std::string gl_version() {
  Gl& gl = Gl::get();
  std::lock_guard lock(gl.mutex);
  gl.bind(kMinSize, kMinSize);
  gl.release();
  return gl.version();
}

Rect specimen_area(int W, int H) {
  const int caption = static_cast<int>(std::clamp(H * 0.12, 24.0, 160.0));
  Rect r;
  r.x = W / 80;
  r.width = static_cast<int>(W * 0.78) - W / 40;
  r.height = H - caption - H / 30;
  r.y = H - H / 60 - r.height;
  return r;
}

Image render(const lab::Snapshot& s, const RenderOptions& o) {
  if (o.width < kMinSize || o.width > kMaxSize)
    throw RenderError("width must be " + std::to_string(kMinSize) + " to " + std::to_string(kMaxSize) + ", got " +
                      std::to_string(o.width));
  if (o.height < kMinSize || o.height > kMaxSize)
    throw RenderError("height must be " + std::to_string(kMinSize) + " to " + std::to_string(kMaxSize) + ", got " +
                      std::to_string(o.height));
  const std::size_t n = s.grains();
  Frame f;
  f.centre = {0.5 * (s.bounds[0] + s.bounds[1]), 0.5 * (s.bounds[2] + s.bounds[3]), 0.5 * (s.bounds[4] + s.bounds[5])};
  f.half_xy = 0.5 * std::max(s.bounds[1] - s.bounds[0], s.bounds[3] - s.bounds[2]);
  f.half_z = 0.5 * (s.bounds[5] - s.bounds[4]);
  double rsum = 0;
  for (double r : s.radius) rsum += r;
  f.mean_d = n ? 2 * rsum / static_cast<double>(n) : 0.01 * f.half_z;
  if (!(f.half_xy > 0 && f.half_z > 0)) throw RenderError("snapshot: the cell's bounds are empty");
  const Scale sc = grain_scale(s, o.field, f);

  // The specimen takes the left of the image, the colour bar the right; the caption the top.
  const int W = o.width, H = o.height;
  const int bar_x = static_cast<int>(W * 0.78);
  const Rect area = specimen_area(W, H);
  const int vw = area.width, vh = area.height;
  const Cut cut{o.view, f};
  const Camera cam = camera_for(o.view, f, static_cast<double>(vw) / vh);
  // The key light: above and to the left of the eye, in view space.
  const V3 light = unit({-0.35, 0.45, 0.82});

  // Instances: grains (centre, radius, colour), front to back so that the depth test spares work.
  const bool chains = o.field == Field::force_chains;
  // The section keeps a slab about a grain thick; the top view every grain below its cut.
  const double grain_slab = o.view == View::top ? 1e300 : 0.6 * f.mean_d;
  std::vector<std::pair<float, std::uint32_t>> order;
  order.reserve(n);
  for (std::size_t k = 0; k < n; ++k) {
    const V3 p{s.x[k], s.y[k], s.z[k]};
    if (!cut.keeps(p, grain_slab)) continue;
    order.push_back({static_cast<float>(-dot(p, cam.eye_dir)), static_cast<std::uint32_t>(k)});
  }
  std::sort(order.begin(), order.end());
  std::vector<float> spheres;
  spheres.reserve(order.size() * 7);
  for (const auto& [depth, k] : order) {
    (void)depth;
    const double r = chains ? 0.3 * s.radius[k] : s.radius[k];
    for (double v : {s.x[k], s.y[k], s.z[k], r}) spheres.push_back(static_cast<float>(v));
    push_rgb(spheres, chains ? kGhost : colour_of(o.field, (sc.value[k] - sc.lo) / (sc.hi - sc.lo)));
  }
  // Force chains: contacts above the mean normal force, width and colour by the force.
  std::vector<float> ribbons;
  std::size_t ribbon_count = 0;
  double f_ref = 0, f_max = 1;
  if (chains) {
    f_ref = o.force_reference_pa * f.mean_d * f.mean_d;
    f_max = 10 * f_ref;
    double mean = 0;
    std::size_t compressive = 0;
    for (double fn : s.contact_normal_force_n)
      if (fn > 0) {
        mean += fn;
        ++compressive;
      }
    mean = compressive ? mean / static_cast<double>(compressive) : 0;
    for (std::size_t c = 0; c < s.contacts(); ++c) {
      const double fn = s.contact_normal_force_n[c];
      if (!(fn > mean) || fn <= 0) continue;
      const std::uint32_t i = s.contact_i[c], j = s.contact_j[c];
      const V3 a{s.x[i], s.y[i], s.z[i]}, b{s.x[j], s.y[j], s.z[j]};
      if (o.view == View::perspective ? !(cut.keeps(a, 0) && cut.keeps(b, 0)) : !cut.keeps((a + b) * 0.5, f.mean_d))
        continue;
      const double w = std::min(0.6, 0.12 * fn / f_ref) * f.mean_d;
      for (double v : {a.x, a.y, a.z, w, b.x, b.y, b.z}) ribbons.push_back(static_cast<float>(v));
      push_rgb(ribbons, colour_of(Field::force_chains, fn / f_max));
      ++ribbon_count;
    }
  }
  Mesh walls;
  wall_mesh(walls, s, f, o.view, cam.eye_dir);

  Image img;
  img.width = W;
  img.height = H;
  img.rgb.assign(static_cast<std::size_t>(W) * static_cast<std::size_t>(H) * 3, 0);
  {
    Gl& gl = Gl::get();
    std::lock_guard lock(gl.mutex);
    gl.bind(W, H);
    glViewport(0, 0, W, H);
    glDisable(GL_SCISSOR_TEST);
    glClearColor(kBackground.r / 255.0f, kBackground.g / 255.0f, kBackground.b / 255.0f, 1.0f);
    glClearDepth(1.0);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    glViewport(area.x, H - area.y - area.height, vw, vh);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glDisable(GL_CULL_FACE);
    const float lv[3] = {static_cast<float>(light.x), static_cast<float>(light.y), static_cast<float>(light.z)};

    glUseProgram(gl.sphere_);
    set_matrix(gl.sphere_, "view", cam.view);
    set_matrix(gl.sphere_, "proj", cam.proj);
    glUniform1i(glGetUniformLocation(gl.sphere_, "ortho"), cam.ortho ? 1 : 0);
    glUniform3fv(glGetUniformLocation(gl.sphere_, "light"), 1, lv);
    draw_instanced(gl, {-1, -1, 1, -1, -1, 1, 1, 1}, spheres, {4, 3}, spheres.size() / 7);

    glUseProgram(gl.chain_);
    set_matrix(gl.chain_, "view", cam.view);
    set_matrix(gl.chain_, "proj", cam.proj);
    glUniform1i(glGetUniformLocation(gl.chain_, "ortho"), cam.ortho ? 1 : 0);
    draw_instanced(gl, {0, -1, 1, -1, 0, 1, 1, 1}, ribbons, {4, 3, 3}, ribbon_count);

    glUseProgram(gl.mesh_);
    set_matrix(gl.mesh_, "view", cam.view);
    set_matrix(gl.mesh_, "proj", cam.proj);
    glUniform3fv(glGetUniformLocation(gl.mesh_, "light"), 1, lv);
    draw_mesh(gl, walls);
    glFinish();
    const GLenum err = glGetError();
    if (err != GL_NO_ERROR) throw RenderError("renderer: OpenGL error " + std::to_string(err));
    // OSMesa's rows run bottom to top.
    const auto& buf = gl.buffer();
    for (int y = 0; y < H; ++y) {
      const std::uint8_t* src = buf.data() + static_cast<std::size_t>(H - 1 - y) * static_cast<std::size_t>(W) * 4;
      std::uint8_t* dst = img.rgb.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(W) * 3;
      for (int x = 0; x < W; ++x) {
        dst[3 * x] = src[4 * x];
        dst[3 * x + 1] = src[4 * x + 1];
        dst[3 * x + 2] = src[4 * x + 2];
      }
    }
    gl.release();
  }
  Scale bar = sc;
  if (chains) {
    bar.lo = 0;
    bar.hi = f_max;
  }
  annotate(img, s, o, bar, bar_x);
  return img;
}

}  // namespace vgl::render
