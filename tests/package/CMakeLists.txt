# A program outside the tree that uses the installed package as a user would:
# find_package(embody) and the embody:: targets (run by run_package_test.cmake).
cmake_minimum_required(VERSION 3.25)
project(embody_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(embody 0.1 REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE embody::core embody::model embody::capture embody::tracker
  embody::synth)
target_link_libraries(consumer PRIVATE embody::display)
target_compile_definitions(consumer PRIVATE CONSUMER_HAVE_DISPLAY=1)
