// A window that shows camera frames with 2D overlays (projected mesh outlines, joints).
// GLFW and OpenGL stay inside display/: nothing here includes them. Like GLFW itself, a
// Viewer must be opened, used and destroyed on the main thread.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <opencv2/core.hpp>
#include <span>
#include <string>
#include <vector>

#include "display/overlay.h"

namespace embody {

struct ViewerOptions {
  std::string title = "embody";
  int width = 640;  // window size, screen pixels
  int height = 480;
  bool visible = true;  // false: an offscreen window, for tests and screenshots
  bool vsync = false;   // true: show() waits for the display's refresh
};

class Viewer {
 public:
  // Opens a window with an OpenGL 3.3 core context, or 2.1 when that is all the driver
  // offers (Mesa's llvmpipe under Xvfb gives either). Returns nullptr and sets *error
  // (e.g. "no display: DISPLAY is not set", or GLFW's own message) when no window can be
  // made; `error` may be null.
  static std::unique_ptr<Viewer> open(const ViewerOptions& options, std::string* error);
  ~Viewer();
  Viewer(const Viewer&) = delete;
  Viewer& operator=(const Viewer&) = delete;

  // Shows `bgr` (CV_8UC3, any size) scaled to fit the window with its aspect ratio kept
  // (black bars fill the rest), draws `overlays` on top, then polls window events. The
  // texture and vertex buffers are reused; they grow only for a larger frame or more
  // overlay points. Throws embody::Error for an empty frame or another type.
  void show(const cv::Mat& bgr, std::span<const Overlay> overlays = {});

  // True once the window was closed or Esc or q was pressed (seen by show()'s polling).
  bool closeRequested() const;

  // What the window shows now, BGR, top row first, the size of the window's framebuffer.
  // Black before the first show().
  cv::Mat readBack() const;

  // Wall time the last show() took, milliseconds (upload, drawing, buffer swap, events).
  double lastFrameMs() const;

  // The context's GL_VERSION string, e.g. "4.5 (Core Profile) Mesa 22.3.6".
  std::string glVersion() const;

 private:
  struct Impl;
  explicit Viewer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace embody
