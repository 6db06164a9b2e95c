# The tracker: reads frames through capture/, fits the model of model/; never synth/ or
# display/.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
embody_add_library(embody_tracker
  SOURCES ${sources}
  PUBLIC_DEPS embody_model embody_capture opencv_core
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs opencv_video)
