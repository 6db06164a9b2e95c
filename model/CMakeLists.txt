# The bilinear model, its kernels, topology, database format and biometrics. nlohmann_json
# is public because model/database.h includes json_fwd.hpp.
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
embody_add_library(embody_model
  SOURCES ${sources}
  PUBLIC_DEPS embody_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS meshoptimizer::meshoptimizer)
# The Poisson rebuild's sparse Cholesky (model/poisson.cc); no CHOLMOD type is public.
if(TARGET SuiteSparse::CHOLMOD)
  target_link_libraries(embody_model PRIVATE SuiteSparse::CHOLMOD)
  target_compile_definitions(embody_model PRIVATE EMBODY_HAVE_CHOLMOD=1)
endif()
