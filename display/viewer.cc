#include "display/viewer.h"

#define GLFW_INCLUDE_NONE
#include <GL/gl.h>  // OpenGL 1.1 entry points and, through glext.h, later typedefs
#include <GLFW/glfw3.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <string>
#include <utility>

#include "core/error.h"

namespace embody {
namespace {

// Entry points beyond OpenGL 1.1, which the system library need not export: they are
// looked up through GLFW once the context exists.
#define EMBODY_GL_FUNCTIONS(X)                                 \
  X(PFNGLACTIVETEXTUREPROC, ActiveTexture)                     \
  X(PFNGLATTACHSHADERPROC, AttachShader)                       \
  X(PFNGLBINDATTRIBLOCATIONPROC, BindAttribLocation)           \
  X(PFNGLBINDBUFFERPROC, BindBuffer)                           \
  X(PFNGLBUFFERDATAPROC, BufferData)                           \
  X(PFNGLBUFFERSUBDATAPROC, BufferSubData)                     \
  X(PFNGLCOMPILESHADERPROC, CompileShader)                     \
  X(PFNGLCREATEPROGRAMPROC, CreateProgram)                     \
  X(PFNGLCREATESHADERPROC, CreateShader)                       \
  X(PFNGLDELETEBUFFERSPROC, DeleteBuffers)                     \
  X(PFNGLDELETEPROGRAMPROC, DeleteProgram)                     \
  X(PFNGLDELETESHADERPROC, DeleteShader)                       \
  X(PFNGLENABLEVERTEXATTRIBARRAYPROC, EnableVertexAttribArray) \
  X(PFNGLGENBUFFERSPROC, GenBuffers)                           \
  X(PFNGLGETPROGRAMINFOLOGPROC, GetProgramInfoLog)             \
  X(PFNGLGETPROGRAMIVPROC, GetProgramiv)                       \
  X(PFNGLGETSHADERINFOLOGPROC, GetShaderInfoLog)               \
  X(PFNGLGETSHADERIVPROC, GetShaderiv)                         \
  X(PFNGLGETUNIFORMLOCATIONPROC, GetUniformLocation)           \
  X(PFNGLLINKPROGRAMPROC, LinkProgram)                         \
  X(PFNGLSHADERSOURCEPROC, ShaderSource)                       \
  X(PFNGLUNIFORM1IPROC, Uniform1i)                             \
  X(PFNGLUNIFORM2FPROC, Uniform2f)                             \
  X(PFNGLUSEPROGRAMPROC, UseProgram)                           \
  X(PFNGLVERTEXATTRIBPOINTERPROC, VertexAttribPointer)

// Only a core profile needs (and only 3.0+ has) vertex array objects.
#define EMBODY_GL_CORE_FUNCTIONS(X)                  \
  X(PFNGLBINDVERTEXARRAYPROC, BindVertexArray)       \
  X(PFNGLDELETEVERTEXARRAYSPROC, DeleteVertexArrays) \
  X(PFNGLGENVERTEXARRAYSPROC, GenVertexArrays)

struct GlFunctions {
#define EMBODY_DECLARE(type, name) type name = nullptr;
  EMBODY_GL_FUNCTIONS(EMBODY_DECLARE)
  EMBODY_GL_CORE_FUNCTIONS(EMBODY_DECLARE)
#undef EMBODY_DECLARE

  // Returns the name of the first missing function, or an empty string.
  std::string load(bool core_profile) {
#define EMBODY_LOAD(type, name)                                  \
  name = reinterpret_cast<type>(glfwGetProcAddress("gl" #name)); \
  if (!name) return "gl" #name;
    EMBODY_GL_FUNCTIONS(EMBODY_LOAD)
    if (core_profile) {
      EMBODY_GL_CORE_FUNCTIONS(EMBODY_LOAD)
    }
#undef EMBODY_LOAD
    return "";
  }
};

// GLFW reports errors through a callback; the latest one explains a failed call.
std::string& lastGlfwError() {
  static std::string message;
  return message;
}

void rememberGlfwError(int code, const char* description) {
  lastGlfwError() = "GLFW error " + std::to_string(code) + ": " + description;
}

// GLFW is process-wide: initialised by the first open() and terminated at exit, not when
// the last viewer closes. Dropping the last X connection makes Xvfb reset, and a window
// opened during the reset fails ("Failed to open display").
struct GlfwState {
  bool initialised = false;
  bool terminated = false;  // at exit: later viewer destructors must not touch GLFW or GL
};

GlfwState& glfwState() {
  static GlfwState state;
  return state;
}

void terminateGlfwAtExit() {
  glfwTerminate();
  glfwState().terminated = true;
}

bool initialiseGlfw(std::string& message) {
  GlfwState& state = glfwState();
  if (state.initialised) return true;
  lastGlfwError().clear();
  if (!glfwInit()) {
    message = "cannot initialise GLFW: " + lastGlfwError();
    return false;  // the next open() tries again
  }
  state.initialised = true;
  std::atexit(terminateGlfwAtExit);
  return true;
}

void closeEscOrQ(GLFWwindow* window, int key, int /*scancode*/, int action, int /*mods*/) {
  if (action == GLFW_PRESS && (key == GLFW_KEY_ESCAPE || key == GLFW_KEY_Q)) {
    glfwSetWindowShouldClose(window, GLFW_TRUE);
  }
}

// Shader sources shared by GLSL 1.20 (OpenGL 2.1) and 3.30 core through these prefixes.
constexpr const char* kVertexPrefix120 =
    "#version 120\n#define ATTRIBUTE attribute\n#define VARYING varying\n";
constexpr const char* kFragmentPrefix120 =
    "#version 120\n#define VARYING varying\n#define FRAG_COLOUR gl_FragColor\n"
    "#define TEXTURE texture2D\n";
constexpr const char* kVertexPrefix330 =
    "#version 330 core\n#define ATTRIBUTE in\n#define VARYING out\n";
constexpr const char* kFragmentPrefix330 =
    "#version 330 core\n#define VARYING in\nout vec4 frag_colour;\n"
    "#define FRAG_COLOUR frag_colour\n#define TEXTURE texture\n";

constexpr const char* kImageVertexShader = R"(
ATTRIBUTE vec2 position_ndc;
ATTRIBUTE vec2 tex_coord;
VARYING vec2 v_tex_coord;
void main() {
  v_tex_coord = tex_coord;
  gl_Position = vec4(position_ndc, 0.0, 1.0);
}
)";
constexpr const char* kImageFragmentShader = R"(
uniform sampler2D image;
VARYING vec2 v_tex_coord;
void main() { FRAG_COLOUR = vec4(TEXTURE(image, v_tex_coord).rgb, 1.0); }
)";
constexpr const char* kOverlayVertexShader = R"(
ATTRIBUTE vec2 position_px;
ATTRIBUTE vec3 colour;
uniform vec2 px_to_ndc_scale;
uniform vec2 px_to_ndc_offset;
VARYING vec3 v_colour;
void main() {
  v_colour = colour;
  gl_Position = vec4(position_px * px_to_ndc_scale + px_to_ndc_offset, 0.0, 1.0);
}
)";
constexpr const char* kOverlayFragmentShader = R"(
VARYING vec3 v_colour;
void main() { FRAG_COLOUR = vec4(v_colour, 1.0); }
)";

// Whether a shader compiled or a program linked (`status`: GL_COMPILE_STATUS or
// GL_LINK_STATUS, read with `get_iv`); if not, *error is `what` and the driver's log.
bool builtOrSayWhy(GLuint object, GLenum status, PFNGLGETSHADERIVPROC get_iv,
                   PFNGLGETSHADERINFOLOGPROC get_log, const char* what, std::string* error) {
  GLint ok = GL_FALSE;
  get_iv(object, status, &ok);
  if (ok) return true;
  char log[1024] = "";
  get_log(object, sizeof(log), nullptr, log);
  *error = std::string(what) + log;
  return false;
}

// The frame's quad fills the viewport; texture row 0 (the image's top row) at the top.
constexpr float kImageQuad[] = {
    // x, y (NDC), u, v
    -1, 1,  0, 0,  //
    -1, -1, 0, 1,  //
    1,  1,  1, 0,  //
    1,  -1, 1, 1,  //
};

// Overlays are drawn as triangles so that line widths and point sizes look the same in
// every profile and driver (core profiles need not support wide lines).
struct OverlayVertex {
  float x, y;     // image pixels
  float r, g, b;  // 0..1
};

// Where the frame lands in the framebuffer: the largest rectangle of its aspect ratio,
// centred.
struct Letterbox {
  int x = 0, y = 0, width = 0, height = 0;  // GL window coordinates (origin bottom left)
  float window_px_per_image_px = 1;
};

Letterbox fitFrame(int frame_width, int frame_height, int framebuffer_width,
                   int framebuffer_height) {
  Letterbox box;
  box.window_px_per_image_px =
      std::min(static_cast<float>(framebuffer_width) / static_cast<float>(frame_width),
               static_cast<float>(framebuffer_height) / static_cast<float>(frame_height));
  box.width = std::max(1, static_cast<int>(std::lround(frame_width * box.window_px_per_image_px)));
  box.height =
      std::max(1, static_cast<int>(std::lround(frame_height * box.window_px_per_image_px)));
  box.x = (framebuffer_width - box.width) / 2;
  box.y = (framebuffer_height - box.height) / 2;
  return box;
}

}  // namespace

struct Viewer::Impl {
  GLFWwindow* window = nullptr;
  bool core_profile = false;
  GlFunctions gl;
  GLuint image_program = 0, overlay_program = 0;
  GLint px_to_ndc_scale = -1, px_to_ndc_offset = -1;
  GLuint vertex_array = 0;  // core profile only
  GLuint image_quad_buffer = 0;
  GLuint overlay_buffer = 0;
  size_t overlay_buffer_capacity = 0;  // vertices
  GLuint texture = 0;
  cv::Size frame_size;  // of the last frame and the texture; empty before the first frame
  std::vector<OverlayVertex> overlay_vertices;  // reused from frame to frame
  double last_frame_ms = 0;

  ~Impl();
  std::string createGlObjects();
  GLuint compileProgram(const char* vertex_source, const char* fragment_source,
                        const char* first_attribute, const char* second_attribute,
                        std::string* error);
  void uploadFrame(const cv::Mat& bgr);
  void buildOverlayTriangles(std::span<const Overlay> overlays, float half_width_scale);
  void uploadOverlayTriangles();
  void drawScene();
};

Viewer::Impl::~Impl() {
  if (!window || glfwState().terminated) return;
  glfwMakeContextCurrent(window);
  if (texture) glDeleteTextures(1, &texture);
  if (gl.DeleteBuffers) {
    if (image_quad_buffer) gl.DeleteBuffers(1, &image_quad_buffer);
    if (overlay_buffer) gl.DeleteBuffers(1, &overlay_buffer);
  }
  if (gl.DeleteProgram) {
    if (image_program) gl.DeleteProgram(image_program);
    if (overlay_program) gl.DeleteProgram(overlay_program);
  }
  if (vertex_array && gl.DeleteVertexArrays) gl.DeleteVertexArrays(1, &vertex_array);
  glfwDestroyWindow(window);
}

GLuint Viewer::Impl::compileProgram(const char* vertex_source, const char* fragment_source,
                                    const char* first_attribute, const char* second_attribute,
                                    std::string* error) {
  const auto compile = [&](GLenum type, const char* prefix, const char* source) -> GLuint {
    const GLuint shader = gl.CreateShader(type);
    const char* parts[] = {prefix, source};
    gl.ShaderSource(shader, 2, parts, nullptr);
    gl.CompileShader(shader);
    if (builtOrSayWhy(shader, GL_COMPILE_STATUS, gl.GetShaderiv, gl.GetShaderInfoLog,
                      "shader does not compile: ", error)) {
      return shader;
    }
    gl.DeleteShader(shader);
    return 0;
  };
  const GLuint vertex =
      compile(GL_VERTEX_SHADER, core_profile ? kVertexPrefix330 : kVertexPrefix120, vertex_source);
  const GLuint fragment = compile(
      GL_FRAGMENT_SHADER, core_profile ? kFragmentPrefix330 : kFragmentPrefix120, fragment_source);
  GLuint program = 0;
  if (vertex && fragment) {
    program = gl.CreateProgram();
    gl.AttachShader(program, vertex);
    gl.AttachShader(program, fragment);
    gl.BindAttribLocation(program, 0, first_attribute);
    gl.BindAttribLocation(program, 1, second_attribute);
    gl.LinkProgram(program);
    if (!builtOrSayWhy(program, GL_LINK_STATUS, gl.GetProgramiv, gl.GetProgramInfoLog,
                       "shaders do not link: ", error)) {
      gl.DeleteProgram(program);
      program = 0;
    }
  }
  if (vertex) gl.DeleteShader(vertex);  // the program keeps them while it lives
  if (fragment) gl.DeleteShader(fragment);
  return program;
}

// Returns an empty string, or what went wrong.
std::string Viewer::Impl::createGlObjects() {
  const std::string missing = gl.load(core_profile);
  if (!missing.empty()) return "OpenGL function " + missing + " is missing";
  std::string error;
  image_program =
      compileProgram(kImageVertexShader, kImageFragmentShader, "position_ndc", "tex_coord", &error);
  if (!image_program) return error;
  overlay_program =
      compileProgram(kOverlayVertexShader, kOverlayFragmentShader, "position_px", "colour", &error);
  if (!overlay_program) return error;
  px_to_ndc_scale = gl.GetUniformLocation(overlay_program, "px_to_ndc_scale");
  px_to_ndc_offset = gl.GetUniformLocation(overlay_program, "px_to_ndc_offset");
  gl.UseProgram(image_program);
  gl.Uniform1i(gl.GetUniformLocation(image_program, "image"), 0);

  if (core_profile) {
    gl.GenVertexArrays(1, &vertex_array);
    gl.BindVertexArray(vertex_array);  // stays bound: one layout is set per draw
  }
  gl.GenBuffers(1, &image_quad_buffer);
  gl.BindBuffer(GL_ARRAY_BUFFER, image_quad_buffer);
  gl.BufferData(GL_ARRAY_BUFFER, sizeof(kImageQuad), kImageQuad, GL_STATIC_DRAW);
  gl.GenBuffers(1, &overlay_buffer);
  gl.EnableVertexAttribArray(0);
  gl.EnableVertexAttribArray(1);

  glGenTextures(1, &texture);
  gl.ActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, texture);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  glDisable(GL_DEPTH_TEST);
  glClearColor(0, 0, 0, 1);

  const GLenum status = glGetError();
  if (status != GL_NO_ERROR) return "OpenGL set-up failed with error " + std::to_string(status);
  return "";
}

void Viewer::Impl::uploadFrame(const cv::Mat& bgr) {
  glBindTexture(GL_TEXTURE_2D, texture);
  if (bgr.size() != frame_size) {
    // Exactly the frame's size, so that filtering at its edges sees no stale texels.
    frame_size = bgr.size();
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB8, frame_size.width, frame_size.height, 0, GL_BGR,
                 GL_UNSIGNED_BYTE, nullptr);
  }
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  // A region of a larger image is uploaded in place: rows are step apart.
  glPixelStorei(GL_UNPACK_ROW_LENGTH, static_cast<GLint>(bgr.step[0] / bgr.elemSize()));
  glTexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, bgr.cols, bgr.rows, GL_BGR, GL_UNSIGNED_BYTE, bgr.data);
  glPixelStorei(GL_UNPACK_ROW_LENGTH, 0);
}

// `half_width_scale` turns a width in window pixels into half that width in image pixels.
void Viewer::Impl::buildOverlayTriangles(std::span<const Overlay> overlays,
                                         float half_width_scale) {
  overlay_vertices.clear();
  for (const Overlay& overlay : overlays) {
    const float r = static_cast<float>(overlay.colour_bgr[2] / 255.0);
    const float g = static_cast<float>(overlay.colour_bgr[1] / 255.0);
    const float b = static_cast<float>(overlay.colour_bgr[0] / 255.0);
    const float half = std::max(overlay.width, 1.0f) * half_width_scale;
    const auto add_quad = [&](const Eigen::Vector2f& centre_a, const Eigen::Vector2f& centre_b,
                              const Eigen::Vector2f& along, const Eigen::Vector2f& across) {
      const Eigen::Vector2f corners[4] = {centre_a - along - across, centre_a - along + across,
                                          centre_b + along + across, centre_b + along - across};
      for (int i : {0, 1, 2, 0, 2, 3}) {
        overlay_vertices.push_back({corners[i].x(), corners[i].y(), r, g, b});
      }
    };
    const auto add_dot = [&](const Eigen::Vector2f& p) {
      add_quad(p, p, Eigen::Vector2f(half, 0), Eigen::Vector2f(0, half));
    };
    const std::vector<Eigen::Vector2f>& points = overlay.points_px;
    if (overlay.as_points || points.size() == 1) {
      for (const Eigen::Vector2f& p : points) add_dot(p);
      continue;
    }
    if (points.size() < 2) continue;
    const size_t segments = overlay.closed && points.size() > 2 ? points.size() : points.size() - 1;
    for (size_t i = 0; i < segments; ++i) {
      const Eigen::Vector2f& a = points[i];
      const Eigen::Vector2f& b = points[(i + 1) % points.size()];
      const float length = (b - a).norm();
      if (length < 1e-6f) {
        add_dot(a);
        continue;
      }
      // Square caps of half the width let consecutive segments overlap at the joints.
      const Eigen::Vector2f along = (b - a) * (half / length);
      add_quad(a, b, along, Eigen::Vector2f(-along.y(), along.x()));
    }
  }
}

void Viewer::Impl::uploadOverlayTriangles() {
  if (overlay_vertices.empty()) return;
  gl.BindBuffer(GL_ARRAY_BUFFER, overlay_buffer);
  const size_t bytes = overlay_vertices.size() * sizeof(OverlayVertex);
  if (overlay_vertices.size() > overlay_buffer_capacity) {
    overlay_buffer_capacity = std::max(overlay_vertices.size(), 2 * overlay_buffer_capacity);
    gl.BufferData(GL_ARRAY_BUFFER,
                  static_cast<GLsizeiptr>(overlay_buffer_capacity * sizeof(OverlayVertex)), nullptr,
                  GL_DYNAMIC_DRAW);
  }
  gl.BufferSubData(GL_ARRAY_BUFFER, 0, static_cast<GLsizeiptr>(bytes), overlay_vertices.data());
}

// Draws the last frame and overlays into the back buffer; show() swaps it to the screen,
// readBack() reads it.
void Viewer::Impl::drawScene() {
  int framebuffer_width = 0, framebuffer_height = 0;
  glfwGetFramebufferSize(window, &framebuffer_width, &framebuffer_height);
  glViewport(0, 0, framebuffer_width, framebuffer_height);
  glClear(GL_COLOR_BUFFER_BIT);
  if (frame_size.empty() || framebuffer_width <= 0 || framebuffer_height <= 0) return;

  const Letterbox box =
      fitFrame(frame_size.width, frame_size.height, framebuffer_width, framebuffer_height);
  glViewport(box.x, box.y, box.width, box.height);

  gl.UseProgram(image_program);
  gl.ActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, texture);
  gl.BindBuffer(GL_ARRAY_BUFFER, image_quad_buffer);
  gl.VertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, 4 * sizeof(float), nullptr);
  gl.VertexAttribPointer(1, 2, GL_FLOAT, GL_FALSE, 4 * sizeof(float),
                         reinterpret_cast<const void*>(2 * sizeof(float)));
  glDrawArrays(GL_TRIANGLE_STRIP, 0, 4);

  if (overlay_vertices.empty()) return;
  gl.UseProgram(overlay_program);
  // Image pixel (x, y) has its centre at x + 0.5 pixels from the frame's left edge.
  const float w = static_cast<float>(frame_size.width);
  const float h = static_cast<float>(frame_size.height);
  gl.Uniform2f(px_to_ndc_scale, 2 / w, -2 / h);
  gl.Uniform2f(px_to_ndc_offset, 1 / w - 1, 1 - 1 / h);
  gl.BindBuffer(GL_ARRAY_BUFFER, overlay_buffer);
  gl.VertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, sizeof(OverlayVertex), nullptr);
  gl.VertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, sizeof(OverlayVertex),
                         reinterpret_cast<const void*>(offsetof(OverlayVertex, r)));
  glDrawArrays(GL_TRIANGLES, 0, static_cast<GLsizei>(overlay_vertices.size()));
}

Viewer::Viewer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Viewer::~Viewer() = default;

std::unique_ptr<Viewer> Viewer::open(const ViewerOptions& options, std::string* error) {
  std::string ignored;
  std::string& message = error ? *error : ignored;
  message.clear();
  if (options.width <= 0 || options.height <= 0) {
    message = "window size must be positive, got " + std::to_string(options.width) + "x" +
              std::to_string(options.height);
    return nullptr;
  }
  if (!std::getenv("DISPLAY") && !std::getenv("WAYLAND_DISPLAY")) {
    message = "no display: DISPLAY is not set (run under xvfb-run for a virtual one)";
    return nullptr;
  }
  glfwSetErrorCallback(rememberGlfwError);
  if (!initialiseGlfw(message)) return nullptr;
  auto impl = std::make_unique<Impl>();

  // 3.3 core first; 2.1 for drivers without it. Both run the same shaders (see prefixes).
  for (const bool core : {true, false}) {
    glfwDefaultWindowHints();
    glfwWindowHint(GLFW_VISIBLE, options.visible ? GLFW_TRUE : GLFW_FALSE);
    glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, core ? 3 : 2);
    glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, core ? 3 : 1);
    if (core) {
      glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
      glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
    }
    lastGlfwError().clear();
    impl->window =
        glfwCreateWindow(options.width, options.height, options.title.c_str(), nullptr, nullptr);
    if (impl->window) {
      impl->core_profile = core;
      break;
    }
  }
  if (!impl->window) {
    message = "cannot open an OpenGL 3.3 core or 2.1 window: " + lastGlfwError();
    return nullptr;
  }
  glfwMakeContextCurrent(impl->window);
  glfwSwapInterval(options.vsync ? 1 : 0);
  glfwSetKeyCallback(impl->window, closeEscOrQ);
  message = impl->createGlObjects();
  if (!message.empty()) return nullptr;  // ~Impl closes the window
  return std::unique_ptr<Viewer>(new Viewer(std::move(impl)));
}

void Viewer::show(const cv::Mat& bgr, std::span<const Overlay> overlays) {
  if (bgr.empty() || bgr.type() != CV_8UC3) {
    throw Error("Viewer::show: frame must be a non-empty CV_8UC3 (BGR) image; got " +
                (bgr.empty() ? std::string("an empty image") : cv::typeToString(bgr.type())));
  }
  const auto start = std::chrono::steady_clock::now();
  Impl& v = *impl_;
  glfwMakeContextCurrent(v.window);
  v.uploadFrame(bgr);
  int framebuffer_width = 0, framebuffer_height = 0;
  glfwGetFramebufferSize(v.window, &framebuffer_width, &framebuffer_height);
  const float window_px_per_image_px =
      framebuffer_width > 0 && framebuffer_height > 0
          ? fitFrame(bgr.cols, bgr.rows, framebuffer_width, framebuffer_height)
                .window_px_per_image_px
          : 1.0f;
  v.buildOverlayTriangles(overlays, 0.5f / window_px_per_image_px);
  v.uploadOverlayTriangles();
  v.drawScene();
  glfwSwapBuffers(v.window);
  glfwPollEvents();
  v.last_frame_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

bool Viewer::closeRequested() const { return glfwWindowShouldClose(impl_->window); }

cv::Mat Viewer::readBack() const {
  Impl& v = *impl_;
  glfwMakeContextCurrent(v.window);
  // The back buffer is undefined after a swap and the front buffer of a hidden window
  // cannot be read, so draw the scene again and read that.
  v.drawScene();
  int width = 0, height = 0;
  glfwGetFramebufferSize(v.window, &width, &height);
  cv::Mat bottom_up(std::max(height, 0), std::max(width, 0), CV_8UC3);
  if (bottom_up.empty()) return bottom_up;
  glReadBuffer(GL_BACK);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, width, height, GL_BGR, GL_UNSIGNED_BYTE, bottom_up.data);
  cv::Mat top_down;
  cv::flip(bottom_up, top_down, 0);
  return top_down;
}

double Viewer::lastFrameMs() const { return impl_->last_frame_ms; }

std::string Viewer::glVersion() const {
  glfwMakeContextCurrent(impl_->window);
  const auto* version = reinterpret_cast<const char*>(glGetString(GL_VERSION));
  return version ? version : "";
}

}  // namespace embody
