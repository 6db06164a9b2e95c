# Drawing of tracker results on images (overlays, image grids: OpenCV only) and, with
# EMBODY_BUILD_DISPLAY (default ON), the viewer window: the only code that links GLFW and
# OpenGL. Without it display/viewer.h's Viewer is not built, and EMBODY_HAVE_VIEWER is 0.
set(sources image_grid.cc overlay.cc)
if(EMBODY_BUILD_DISPLAY)
  list(APPEND sources viewer.cc)
endif()
list(TRANSFORM sources PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
embody_add_library(embody_display
  SOURCES ${sources}
  PUBLIC_DEPS embody_core opencv_core
  PRIVATE_DEPS opencv_imgproc)
if(EMBODY_BUILD_DISPLAY)
  target_link_libraries(embody_display PRIVATE glfw OpenGL::GL)
  target_compile_definitions(embody_display PUBLIC EMBODY_HAVE_VIEWER=1)
else()
  target_compile_definitions(embody_display PUBLIC EMBODY_HAVE_VIEWER=0)
endif()
