// `embody devices`: the cameras on this machine (capture/frame_source.h: listCameras()),
// by the names --camera takes, with the formats, sizes and rates each one lists.
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "apps/commands.h"
#include "capture/frame_source.h"

namespace embody::apps {
namespace {

// "  YUYV 640x480 @ 30 25 15 fps"; without the rates when the device does not list them.
std::string formatLine(const CameraFormat& format) {
  std::string line = "  " + format.pixel_format;
  if (format.width > 0 && format.height > 0) {
    line += " " + std::to_string(format.width) + "x" + std::to_string(format.height);
  } else {
    line += " (no sizes listed)";
  }
  if (!format.fps.empty()) {
    line += " @";
    for (double fps : format.fps) {
      char rate[32];
      std::snprintf(rate, sizeof(rate), " %g", fps);
      line += rate;
    }
    line += " fps";
  }
  return line;
}

nlohmann::ordered_json camerasJson(const std::vector<CameraDescription>& cameras) {
  nlohmann::ordered_json list = nlohmann::ordered_json::array();
  for (const CameraDescription& camera : cameras) {
    nlohmann::ordered_json formats = nlohmann::ordered_json::array();
    for (const CameraFormat& f : camera.formats)
      formats.push_back({{"pixel_format", f.pixel_format},
                         {"width", f.width},
                         {"height", f.height},
                         {"fps", f.fps}});
    list.push_back({{"name", camera.name},
                    {"backend", camera.backend},
                    {"label", camera.label},
                    {"formats", std::move(formats)}});
  }
  return list;
}

}  // namespace

Command addDevicesCommand(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "devices", "List the cameras (V4L2 and libcamera) with their formats, sizes and rates");
  auto json = std::make_shared<bool>(false);
  sub->add_flag("--json", *json, "Print the list as one JSON array");
  Command command;
  command.app = sub;
  command.run = [json] {
    const std::vector<CameraDescription> cameras = listCameras();
    if (*json) {
      std::printf("%s\n", camerasJson(cameras).dump().c_str());
      return 0;
    }
    if (cameras.empty()) {
      std::printf(
          "no cameras found (looked for /dev/video* capture nodes and libcamera cameras)\n");
      return 0;
    }
    for (size_t i = 0; i < cameras.size(); ++i) {
      const CameraDescription& camera = cameras[i];
      std::printf("%s%s\n  backend: %s\n  label: %s\n", i > 0 ? "\n" : "", camera.name.c_str(),
                  camera.backend.c_str(), camera.label.c_str());
      for (const CameraFormat& format : camera.formats)
        std::printf("%s\n", formatLine(format).c_str());
    }
    return 0;
  };
  return command;
}

}  // namespace embody::apps
