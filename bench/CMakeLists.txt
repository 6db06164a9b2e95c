file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cc)
foreach(source ${sources})
  get_filename_component(name ${source} NAME_WE)
  add_executable(embody_${name} ${source})
  target_link_libraries(embody_${name} PRIVATE embody_model embody_synth embody_tracker
    embody_test_support benchmark::benchmark)
  # The bundled recordings some benchmarks replay.
  target_compile_definitions(embody_${name} PRIVATE EMBODY_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()
