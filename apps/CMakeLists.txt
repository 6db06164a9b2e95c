# The `embody` command line. Without the viewer (EMBODY_BUILD_DISPLAY=OFF), `replay
# --display` says so at run time; its --out frames need only display's OpenCV drawing.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_executable(embody ${sources})
target_link_libraries(embody PRIVATE embody_body embody_model embody_capture embody_tracker
  embody_synth embody_display CLI11::CLI11 nlohmann_json::nlohmann_json opencv_imgcodecs)
install(TARGETS embody RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
