# Segmentation and silhouettes: OpenCV images in, contours out. No model type appears in
# its headers, so it stands on core alone.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
embody_add_library(embody_tracker
  SOURCES ${sources}
  PUBLIC_DEPS embody_core opencv_core
  PRIVATE_DEPS opencv_imgproc opencv_video)
