# The only library that links GLFW and OpenGL; not built with EMBODY_BUILD_DISPLAY=OFF.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
embody_add_library(embody_display
  SOURCES ${sources}
  PUBLIC_DEPS embody_core opencv_core
  PRIVATE_DEPS glfw OpenGL::GL opencv_imgproc)
