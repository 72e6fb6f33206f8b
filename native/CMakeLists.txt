# dcbf_native: the learned contact barrier of dcbf_zoo in C++17, standard library only.
#   cmake -S native -B native/build -DCMAKE_BUILD_TYPE=Release && cmake --build native/build
#   ctest --test-dir native/build
cmake_minimum_required(VERSION 3.16)
project(dcbf_native VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(DCBF_NATIVE_ARCH "Compile for this machine's instruction set (-march=native): faster, not portable" ON)
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-march=native DCBF_HAS_MARCH_NATIVE)

# the shared library a C or C++ loop links and Python loads with ctypes; only the C interface is exported
add_library(dcbf_native SHARED src/json.cpp src/sha256.cpp src/barrier.cpp src/load.cpp src/step.cpp src/c_api.cpp)
target_include_directories(dcbf_native PUBLIC include PRIVATE src)
target_compile_options(dcbf_native PRIVATE -Wall -Wextra -O3)
if(DCBF_NATIVE_ARCH AND DCBF_HAS_MARCH_NATIVE)
  target_compile_options(dcbf_native PRIVATE -march=native)
endif()

enable_testing()
# the test opens the exported folder named by the environment's DCBF_TEST_EXPORT, and compares its B with
# torch's in DCBF_TEST_PROBE, where set (tests/native/test_ctest.py sets both); else the checksum tests alone
add_executable(dcbf_native_test tests/native_test.cpp)
target_link_libraries(dcbf_native_test PRIVATE dcbf_native)
add_test(NAME dcbf_native_test COMMAND dcbf_native_test)


# a loop to copy: a recorded steps file (.csv) replayed through the filter at 1 kHz, latency printed
add_executable(replay_1khz examples/replay_1khz.cpp)
target_link_libraries(replay_1khz PRIVATE dcbf_native)
find_package(Threads)
if(Threads_FOUND)
  target_link_libraries(replay_1khz PRIVATE Threads::Threads)
endif()
