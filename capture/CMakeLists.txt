# Frame sources: recorded clips (OpenCV video decoding), V4L2, libcamera, synthetic.
# No V4L2, libcamera or OpenCV-videoio type appears in a public header. nlohmann_json is
# public because SubjectTruth::parameters is a free-form JSON object.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
embody_add_library(embody_capture
  SOURCES ${sources}
  PUBLIC_DEPS embody_core opencv_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs opencv_videoio)
# libcamera is optional: without it openLibcamera() returns kUnsupported.
if(LIBCAMERA_FOUND)
  target_link_libraries(embody_capture PRIVATE PkgConfig::LIBCAMERA)
  target_compile_definitions(embody_capture PRIVATE EMBODY_HAVE_LIBCAMERA)
endif()
