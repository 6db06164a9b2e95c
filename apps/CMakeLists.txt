# The `embody` command line. Without the display library (EMBODY_BUILD_DISPLAY=OFF),
# `replay --display` says so at run time; the image grid its --out frames use is plain
# OpenCV, so the CLI compiles that one file itself.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_executable(embody ${sources})
target_link_libraries(embody PRIVATE embody_body embody_model embody_capture embody_tracker
  embody_synth CLI11::CLI11 nlohmann_json::nlohmann_json opencv_imgcodecs)
if(EMBODY_BUILD_DISPLAY)
  target_link_libraries(embody PRIVATE embody_display)
  target_compile_definitions(embody PRIVATE EMBODY_HAVE_DISPLAY=1)
else()
  target_sources(embody PRIVATE ${PROJECT_SOURCE_DIR}/display/image_grid.cc)
  target_link_libraries(embody PRIVATE opencv_imgproc)
  target_compile_definitions(embody PRIVATE EMBODY_HAVE_DISPLAY=0)
endif()
install(TARGETS embody RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
