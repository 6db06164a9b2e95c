file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_executable(embody ${sources})
target_link_libraries(embody PRIVATE embody_body embody_model embody_capture embody_tracker embody_display
  embody_synth CLI11::CLI11 nlohmann_json::nlohmann_json opencv_imgcodecs)
target_compile_definitions(embody PRIVATE EMBODY_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
