#include "blocks/render/renderer.h"

#include <GL/gl.h>
#include <GL/osmesa.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "text.h"

namespace blocks::render {

namespace {

constexpr double kPi = 3.14159265358979323846;

// Column-major 4x4 of a look-at camera (gluLookAt without GLU).
void LookAt(double ex, double ey, double ez, double cx, double cy, double cz, double ux, double uy, double uz) {
  double f[3] = {cx - ex, cy - ey, cz - ez};
  const double fn = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  for (double& v : f) v /= fn;
  double s[3] = {f[1] * uz - f[2] * uy, f[2] * ux - f[0] * uz, f[0] * uy - f[1] * ux};
  const double sn = std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
  for (double& v : s) v /= sn;
  const double u[3] = {s[1] * f[2] - s[2] * f[1], s[2] * f[0] - s[0] * f[2], s[0] * f[1] - s[1] * f[0]};
  const double m[16] = {s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0, 0, 0, 0, 1};
  glMultMatrixd(m);
  glTranslated(-ex, -ey, -ez);
}

void Vertex(const std::array<double, 3>& p) { glVertex3d(p[0], p[1], p[2]); }

// Rotates v by the unit quaternion q = (w, x, y, z).
std::array<double, 3> Rotate(const std::array<double, 4>& q, const std::array<double, 3>& v) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  const double tx = 2 * (y * v[2] - z * v[1]), ty = 2 * (z * v[0] - x * v[2]), tz = 2 * (x * v[1] - y * v[0]);
  return {v[0] + w * tx + (y * tz - z * ty), v[1] + w * ty + (z * tx - x * tz), v[2] + w * tz + (x * ty - y * tx)};
}

std::array<double, 3> Corner(const SceneBlock& b, double h, int i) {
  const std::array<double, 3> local = {(i & 1) ? h : -h, (i & 2) ? h : -h, (i & 4) ? h : -h};
  const auto r = Rotate(b.orientation, local);
  return {b.position[0] + r[0], b.position[1] + r[1], b.position[2] + r[2]};
}

void DrawBlock(const SceneBlock& b, double side) {
  const double h = side / 2;
  // Faces as corner indices (bit 0: +x, bit 1: +y, bit 2: +z) with their outward normals.
  static const int kFaces[6][4] = {{1, 3, 7, 5}, {0, 4, 6, 2}, {2, 6, 7, 3}, {0, 1, 5, 4}, {4, 5, 7, 6}, {0, 2, 3, 1}};
  static const double kNormals[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  glColor3f(b.colour[0], b.colour[1], b.colour[2]);
  glBegin(GL_QUADS);
  for (int f = 0; f < 6; ++f) {
    const auto n = Rotate(b.orientation, {kNormals[f][0], kNormals[f][1], kNormals[f][2]});
    glNormal3d(n[0], n[1], n[2]);
    for (int k = 0; k < 4; ++k) Vertex(Corner(b, h, kFaces[f][k]));
  }
  glEnd();
  // Edges, darker; the highlighted block gets a thick bright outline.
  static const int kEdges[12][2] = {{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3}, {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  glDisable(GL_LIGHTING);
  glLineWidth(b.highlighted ? 4.0f : 1.0f);
  if (b.highlighted)
    glColor3f(1.0f, 0.85f, 0.0f);
  else
    glColor3f(b.colour[0] * 0.5f, b.colour[1] * 0.5f, b.colour[2] * 0.5f);
  glBegin(GL_LINES);
  for (const auto& e : kEdges) {
    Vertex(Corner(b, h * 1.001, e[0]));
    Vertex(Corner(b, h * 1.001, e[1]));
  }
  glEnd();
  glEnable(GL_LIGHTING);
}

void DrawTable(const Scene& s) {
  const double t = s.table_half_extent;
  glDisable(GL_LIGHTING);
  glColor3f(kTableColour[0], kTableColour[1], kTableColour[2]);
  glBegin(GL_QUADS);
  glVertex3d(-t, 0, -t);
  glVertex3d(t, 0, -t);
  glVertex3d(t, 0, t);
  glVertex3d(-t, 0, t);
  glEnd();
  // Faint grid, one block side apart, centred on the origin; lifted a little above the table.
  glLineWidth(1.0f);
  glColor3f(0.85f, 0.83f, 0.78f);
  glBegin(GL_LINES);
  const int n = static_cast<int>(std::floor(t / s.block_side));
  for (int i = -n; i <= n; ++i) {
    const double v = i * s.block_side;
    glVertex3d(v, 0.0005, -t);
    glVertex3d(v, 0.0005, t);
    glVertex3d(-t, 0.0005, v);
    glVertex3d(t, 0.0005, v);
  }
  glEnd();
  const double b = s.board_half_extent;
  glLineWidth(2.0f);
  glColor3f(0.45f, 0.42f, 0.38f);
  glBegin(GL_LINE_LOOP);
  glVertex3d(-b, 0.001, -b);
  glVertex3d(b, 0.001, -b);
  glVertex3d(b, 0.001, b);
  glVertex3d(-b, 0.001, b);
  glEnd();
  glEnable(GL_LIGHTING);
}

// Soft shadows: under every block, on the table, a dark square of the block's footprint fading
// to nothing a third of a side beyond it, fainter the higher the block's bottom is (so a carried
// block's shadow shows where it is above the table, and stacks stand on a darker patch).
constexpr float kShadowAlpha = 0.32f;
constexpr double kShadowFade = 0.35;   // m of height over which the shadow fades by 1/e
constexpr double kShadowSpread = 0.35; // of a side, beyond the footprint
void DrawShadows(const Scene& s) {
  glDisable(GL_LIGHTING);
  glEnable(GL_BLEND);
  glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
  glDepthMask(GL_FALSE);  // shadows never hide what is drawn after them
  glShadeModel(GL_SMOOTH);
  const double h = s.block_side / 2, out = h + kShadowSpread * s.block_side, y = 0.003;
  for (const auto& b : s.blocks) {
    const double height = std::max(0.0, b.position[1] - h);
    const float a = kShadowAlpha * static_cast<float>(std::exp(-height / kShadowFade));
    const double x = b.position[0], z = b.position[2];
    const double inner[4][2] = {{x - h, z - h}, {x + h, z - h}, {x + h, z + h}, {x - h, z + h}};
    const double outer[4][2] = {{x - out, z - out}, {x + out, z - out}, {x + out, z + out}, {x - out, z + out}};
    glBegin(GL_QUADS);
    glColor4f(0, 0, 0, a);
    for (const auto& p : inner) glVertex3d(p[0], y, p[1]);
    for (int k = 0; k < 4; ++k) {  // the fading ring, one quad per side
      const int n = (k + 1) % 4;
      glColor4f(0, 0, 0, a);
      glVertex3d(inner[k][0], y, inner[k][1]);
      glVertex3d(inner[n][0], y, inner[n][1]);
      glColor4f(0, 0, 0, 0);
      glVertex3d(outer[n][0], y, outer[n][1]);
      glVertex3d(outer[k][0], y, outer[k][1]);
    }
    glEnd();
  }
  glShadeModel(GL_FLAT);
  glDepthMask(GL_TRUE);
  glDisable(GL_BLEND);
  glEnable(GL_LIGHTING);
}

void DrawMarker(const Marker& m, double y) {
  const double h = m.size / 2, x = m.position[0], z = m.position[2];
  glColor3f(m.colour[0], m.colour[1], m.colour[2]);
  glLineWidth(3.0f);
  switch (m.shape) {
    case MarkerShape::kCross:
      glBegin(GL_LINES);
      glVertex3d(x - h, y, z - h);
      glVertex3d(x + h, y, z + h);
      glVertex3d(x - h, y, z + h);
      glVertex3d(x + h, y, z - h);
      glEnd();
      break;
    case MarkerShape::kCircle:
      glBegin(GL_LINE_LOOP);
      for (int i = 0; i < 48; ++i) {
        const double a = 2 * kPi * i / 48;
        glVertex3d(x + h * std::cos(a), y, z + h * std::sin(a));
      }
      glEnd();
      break;
    case MarkerShape::kSquare:
      glBegin(GL_LINE_LOOP);
      glVertex3d(x - h, y, z - h);
      glVertex3d(x + h, y, z - h);
      glVertex3d(x + h, y, z + h);
      glVertex3d(x - h, y, z + h);
      glEnd();
      break;
  }
}

// The legend's glyphs, drawn straight into the image (2-D, after GL): `size` px square at (x0, y0).
void DrawGlyph(const LegendEntry& e, int x0, int y0, int size, Image* img) {
  auto put = [&](int x, int y) {
    if (x < 0 || y < 0 || x >= img->width || y >= img->height) return;
    uint8_t* p = img->rgba.data() + (static_cast<size_t>(y) * static_cast<size_t>(img->width) + static_cast<size_t>(x)) * 4;
    for (int k = 0; k < 3; ++k) p[k] = static_cast<uint8_t>(std::lround(255 * std::clamp(e.colour[static_cast<size_t>(k)], 0.0f, 1.0f)));
  };
  const double c = (size - 1) / 2.0, r = size / 2.0 - 1;
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const double dx = x - c, dy = y - c;
      bool on = false;
      switch (e.shape) {
        case MarkerShape::kCross: on = std::abs(std::abs(dx) - std::abs(dy)) < 1.5; break;
        case MarkerShape::kCircle: on = std::abs(std::hypot(dx, dy) - r) < 1.2; break;
        case MarkerShape::kSquare:
          on = e.filled || std::max(std::abs(dx), std::abs(dy)) > r - 1.5;
          break;
      }
      if (on) put(x0 + x, y0 + y);
    }
}

constexpr double kNear = 0.1;  // m, the perspective camera's near plane

struct Frustum {
  double left, right, bottom, top;  // at the near plane, m
};

// The perspective view framed on the board: the smallest window (at the near plane, centred
// padding to the image's aspect) that holds the board's corners and, above its far edge, a stack
// kFrameHeight high -- the same frame for every image of a scene's table, so an animation's
// camera stays still. Uses the current modelview matrix (the camera).
constexpr double kFrameHeight = 0.35;  // m, a little over two blocks
Frustum FitPerspective(const Scene& scene, double aspect) {
  GLdouble mv[16];
  glGetDoublev(GL_MODELVIEW_MATRIX, mv);
  // The board and a block's width around it (the table beyond may run off the image's sides).
  const double t = std::min(scene.table_half_extent, scene.board_half_extent + scene.block_side);
  double l = 1e9, r = -1e9, b = 1e9, top = -1e9;
  for (int i = 0; i < 8; ++i) {
    const double p[3] = {(i & 1) ? t : -t, (i & 4) ? kFrameHeight : 0.0, (i & 2) ? t : -t};
    if ((i & 4) && p[2] > 0) continue;  // the height counts at the far edge only (mirrored z: far is -z here)
    double eye[3];
    for (int k = 0; k < 3; ++k) eye[k] = mv[k] * p[0] + mv[4 + k] * p[1] + mv[8 + k] * p[2] + mv[12 + k];
    const double x = kNear * eye[0] / -eye[2], y = kNear * eye[1] / -eye[2];
    l = std::min(l, x);
    r = std::max(r, x);
    b = std::min(b, y);
    top = std::max(top, y);
  }
  // A 2% margin, then widen the narrow side to the image's aspect.
  const double mx = 0.02 * (r - l), my = 0.02 * (top - b);
  l -= mx, r += mx, b -= my, top += my;
  const double w = r - l, h = top - b;
  if (w / h < aspect) {
    const double extra = (h * aspect - w) / 2;
    l -= extra, r += extra;
  } else {
    const double extra = (w / aspect - h) / 2;
    b -= extra, top += extra;
  }
  return {l, r, b, top};
}

}  // namespace

std::array<uint8_t, 4> Image::At(int x, int y) const {
  if (x < 0 || y < 0 || x >= width || y >= height) throw std::out_of_range("pixel outside the image");
  const size_t i = (static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)) * 4;
  return {rgba[i], rgba[i + 1], rgba[i + 2], rgba[i + 3]};
}

struct Renderer::Impl {
  OSMesaContext context = nullptr;
  std::vector<uint8_t> buffer;
  TextRenderer text;
  explicit Impl(const std::string& font) : text(font) {}
  ~Impl() {
    if (context != nullptr) OSMesaDestroyContext(context);
  }
};

Renderer::Renderer(const std::string& font_path)
    : impl_(std::make_unique<Impl>(font_path.empty() ? std::string(BLOCKS_DEFAULT_FONT) : font_path)) {
  impl_->context = OSMesaCreateContextExt(OSMESA_RGBA, 24, 0, 0, nullptr);
  if (impl_->context == nullptr) throw std::runtime_error("OSMesa: cannot create an offscreen GL context");
}

Renderer::~Renderer() = default;

Image Renderer::Render(const Scene& scene, const RenderOptions& o) {
  if (o.width < 1 || o.height < 1 || o.width > kMaxImageSide || o.height > kMaxImageSide)
    throw std::invalid_argument("image size " + std::to_string(o.width) + "x" + std::to_string(o.height) +
                                " outside 1.." + std::to_string(kMaxImageSide) + " px");
  if (scene.blocks.empty()) throw std::invalid_argument("scene has no blocks to render");
  for (size_t i = 0; i < scene.blocks.size(); ++i)
    for (double v : scene.blocks[i].position)
      if (!std::isfinite(v)) throw std::invalid_argument("block " + std::to_string(i) + " has a non-finite position");
  Impl& im = *impl_;
  im.buffer.assign(static_cast<size_t>(o.width) * static_cast<size_t>(o.height) * 4, 0);
  if (!OSMesaMakeCurrent(im.context, im.buffer.data(), GL_UNSIGNED_BYTE, o.width, o.height))
    throw std::runtime_error("OSMesa: cannot make the context current");
  // Released on the way out: a context left current on this thread would still be bound to it when
  // the next Render of this renderer runs on another thread (a pool's), and GL allows a context
  // current on one thread at a time.
  struct ReleaseContext {
    ~ReleaseContext() { OSMesaMakeCurrent(nullptr, nullptr, 0, 0, 0); }
  } release;
  OSMesaPixelStore(OSMESA_Y_UP, 0);  // row 0 is the top row, as in PNG
  glViewport(0, 0, o.width, o.height);
  glClearColor(1, 1, 1, 1);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  glEnable(GL_DEPTH_TEST);
  glDisable(GL_CULL_FACE);
  glEnable(GL_NORMALIZE);
  glShadeModel(GL_FLAT);
  glMatrixMode(GL_MODELVIEW);
  glLoadIdentity();
  // The data's frame is left-handed (x right, y up, +z to the top of the images); GL's is
  // right-handed, so z is mirrored and the cameras are placed in the mirrored frame.
  if (o.view == View::kTop)
    LookAt(0, 10, 0, 0, 0, 0, 0, 0, -1);
  else
    LookAt(0, 2.72, 1.27, 0, 0, 0, 0, 1, 0);  // 3 m away, 65 degrees above the table
  glMatrixMode(GL_PROJECTION);
  glLoadIdentity();
  const double aspect = static_cast<double>(o.width) / o.height;
  const double e = scene.table_half_extent * 1.02;
  if (o.view == View::kTop) {
    glOrtho(-e * std::max(1.0, aspect), e * std::max(1.0, aspect), -e / std::min(1.0, aspect), e / std::min(1.0, aspect), 0.1, 20);
  } else {
    const Frustum f = FitPerspective(scene, aspect);
    glFrustum(f.left, f.right, f.bottom, f.top, kNear, 20);
  }
  glMatrixMode(GL_MODELVIEW);
  // Light fixed in the scene (set before the mirror so it is not mirrored twice).
  glEnable(GL_LIGHTING);
  glEnable(GL_LIGHT0);
  glEnable(GL_COLOR_MATERIAL);
  glColorMaterial(GL_FRONT_AND_BACK, GL_AMBIENT_AND_DIFFUSE);
  // One-sided lighting: the mirror reverses winding, and two-sided lighting would flip the
  // explicit normals of faces it then takes for back faces.
  glLightModeli(GL_LIGHT_MODEL_TWO_SIDE, GL_FALSE);
  const GLfloat no_global_ambient[4] = {0, 0, 0, 1};
  glLightModelfv(GL_LIGHT_MODEL_AMBIENT, no_global_ambient);
  const GLfloat light_dir[4] = {0.3f, 1.0f, 0.5f, 0.0f};  // directional, from above and in front
  const GLfloat ambient[4] = {0.45f, 0.45f, 0.45f, 1.0f};
  const GLfloat diffuse[4] = {0.6f, 0.6f, 0.6f, 1.0f};
  glLightfv(GL_LIGHT0, GL_POSITION, light_dir);
  glLightfv(GL_LIGHT0, GL_AMBIENT, ambient);
  glLightfv(GL_LIGHT0, GL_DIFFUSE, diffuse);
  glScaled(1, 1, -1);
  // Where the labels land: the points projected with this frame's matrices (window y is up).
  std::vector<std::array<double, 2>> label_px;
  {
    GLdouble mv[16], pr[16];
    glGetDoublev(GL_MODELVIEW_MATRIX, mv);
    glGetDoublev(GL_PROJECTION_MATRIX, pr);
    for (const auto& l : scene.labels) {
      const double in[4] = {l.position[0], l.position[1], l.position[2], 1.0};
      double eye[4], clip[4];
      for (int r = 0; r < 4; ++r) eye[r] = mv[r] * in[0] + mv[4 + r] * in[1] + mv[8 + r] * in[2] + mv[12 + r] * in[3];
      for (int r = 0; r < 4; ++r) clip[r] = pr[r] * eye[0] + pr[4 + r] * eye[1] + pr[8 + r] * eye[2] + pr[12 + r] * eye[3];
      label_px.push_back({(clip[0] / clip[3] * 0.5 + 0.5) * o.width, (0.5 - clip[1] / clip[3] * 0.5) * o.height});
    }
  }
  DrawTable(scene);
  // Advice regions are painted on the table, under the blocks: a translucent overlay drawn over
  // them would change their colours (a green block inside a blue region would look teal).
  glDisable(GL_LIGHTING);
  glEnable(GL_BLEND);
  glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
  for (const auto& r : scene.regions) {
    glColor4f(r.colour[0], r.colour[1], r.colour[2], r.colour[3]);
    glBegin(GL_QUADS);
    glVertex3d(r.x_min, 0.002, r.z_min);
    glVertex3d(r.x_max, 0.002, r.z_min);
    glVertex3d(r.x_max, 0.002, r.z_max);
    glVertex3d(r.x_min, 0.002, r.z_max);
    glEnd();
  }
  glDisable(GL_BLEND);
  glEnable(GL_LIGHTING);
  DrawShadows(scene);
  for (const auto& b : scene.blocks) DrawBlock(b, scene.block_side);
  // Markers: drawn last, over everything, so they stay visible.
  glDisable(GL_LIGHTING);
  glDisable(GL_DEPTH_TEST);
  for (const auto& m : scene.markers) DrawMarker(m, o.view == View::kTop ? 5.0 : m.position[1]);
  glFinish();

  Image img;
  img.width = o.width;
  // The caption strip stays readable and bounded whatever the text: long lines are cut, and at
  // most kMaxCaptionLines wrapped lines are drawn.
  std::vector<std::string> wrapped;
  for (const auto& line : scene.caption) {
    std::string text = line;
    if (text.size() > kMaxCaptionLineChars) {
      size_t cut = kMaxCaptionLineChars;
      while (cut > 0 && (static_cast<unsigned char>(text[cut]) & 0xC0) == 0x80) --cut;  // not inside a UTF-8 sequence
      text = text.substr(0, cut) + "...";
    }
    for (auto& piece : im.text.Wrap(text, o.caption_line_height, o.width - 12)) wrapped.push_back(std::move(piece));
  }
  if (wrapped.size() > kMaxCaptionLines) {
    wrapped.resize(kMaxCaptionLines);
    wrapped.back() = "...";
  }
  // The legend: glyph and text per entry, left to right, a new row when the next would not fit.
  const int lh = o.caption_line_height, glyph = std::max(6, lh - 6);
  struct Placed {
    int x, row;
  };
  std::vector<Placed> placed;
  int legend_rows = 0;
  for (int i = 0, x = 6; i < static_cast<int>(scene.legend.size()); ++i) {
    const int w = glyph + 4 + im.text.Measure(scene.legend[static_cast<size_t>(i)].text, lh) + 14;
    if (legend_rows == 0 || (x + w > o.width - 6 && x > 6)) {
      ++legend_rows;
      x = 6;
    }
    placed.push_back({x, legend_rows - 1});
    x += w;
  }
  const int lines = static_cast<int>(wrapped.size()) + legend_rows;
  const int strip = lines > 0 ? lines * lh + 8 : 0;
  img.height = o.height + strip;
  img.rgba.assign(static_cast<size_t>(img.width) * static_cast<size_t>(img.height) * 4, 255);
  std::copy(im.buffer.begin(), im.buffer.end(), img.rgba.begin());
  for (size_t i = 0; i < wrapped.size(); ++i)
    im.text.Draw(wrapped[i], 6, o.height + 4 + static_cast<int>(i) * lh, lh, &img.rgba, img.width, img.height);
  for (size_t i = 0; i < placed.size(); ++i) {
    const int y = o.height + 4 + (static_cast<int>(wrapped.size()) + placed[i].row) * lh;
    DrawGlyph(scene.legend[i], placed[i].x, y + (lh - glyph) / 2, glyph, &img);
    im.text.Draw(scene.legend[i].text, placed[i].x + glyph + 4, y, lh, &img.rgba, img.width, img.height);
  }
  if (o.view == View::kTop) {
    // Stack heights on white patches, a third of a block's width high.
    const int label_h = std::max(10, static_cast<int>(o.width * scene.block_side / (2 * 1.02 * scene.table_half_extent) * 0.55));
    for (size_t i = 0; i < scene.labels.size(); ++i) {
      const int w = im.text.Measure(scene.labels[i].text, label_h);
      const int x0 = static_cast<int>(label_px[i][0]) - w / 2 - 2, y0 = static_cast<int>(label_px[i][1]) - label_h / 2 - 1;
      for (int y = std::max(0, y0); y < std::min(o.height, y0 + label_h + 2); ++y)
        for (int x = std::max(0, x0); x < std::min(o.width, x0 + w + 4); ++x)
          for (int k = 0; k < 3; ++k) img.rgba[(static_cast<size_t>(y) * static_cast<size_t>(img.width) + static_cast<size_t>(x)) * 4 + static_cast<size_t>(k)] = 255;
      im.text.Draw(scene.labels[i].text, x0 + 2, y0 + 1, label_h, &img.rgba, o.width, o.height);
    }
  }
  return img;
}

namespace {

// Images one after another on a white background, left to right or top to bottom; the other
// side is the largest image's.
Image Tile(const std::vector<Image>& images, int gap, bool across, const char* what) {
  if (images.empty()) throw std::invalid_argument(std::string(what) + ": no images");
  Image out;
  for (const auto& im : images) {
    out.width = across ? out.width + im.width : std::max(out.width, im.width);
    out.height = across ? std::max(out.height, im.height) : out.height + im.height;
  }
  (across ? out.width : out.height) += gap * static_cast<int>(images.size() - 1);
  out.rgba.assign(static_cast<size_t>(out.width) * static_cast<size_t>(out.height) * 4, 255);
  int offset = 0;  // px, of the next image along the tiling direction
  for (const auto& im : images) {
    const int x0 = across ? offset : 0, y0 = across ? 0 : offset;
    for (int y = 0; y < im.height; ++y)
      std::copy_n(im.rgba.begin() + static_cast<std::ptrdiff_t>(y) * im.width * 4, im.width * 4,
                  out.rgba.begin() + (static_cast<std::ptrdiff_t>(y0 + y) * out.width + x0) * 4);
    offset += (across ? im.width : im.height) + gap;
  }
  return out;
}

}  // namespace

Image SideBySide(const std::vector<Image>& images, int gap) { return Tile(images, gap, true, "SideBySide"); }

Image Stacked(const std::vector<Image>& images, int gap) { return Tile(images, gap, false, "Stacked"); }

}  // namespace blocks::render
