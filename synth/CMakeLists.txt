# The synthetic world: population, registered database, CPU renderer, recordings, scenes
# for the image fit (so it links the tracker: evaluation sits above what it evaluates).
# nlohmann_json is public because synth/shape_json.h includes it.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
embody_add_library(embody_synth
  SOURCES ${sources}
  PUBLIC_DEPS embody_body embody_model embody_capture embody_tracker opencv_core
    nlohmann_json::nlohmann_json
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs opencv_videoio opencv_photo)
