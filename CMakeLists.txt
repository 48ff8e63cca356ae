cmake_minimum_required(VERSION 3.18)
project(nscd VERSION 0.1 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG -march=native")
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# Sanitizer build (./test.sh --sanitize, in build-sanitize): ASan + UBSan on every target
# of the project (not on PETSc/MPI), -O2 -g -march=native so that the suite runs in reasonable time, and
# any UBSan finding aborts. The tests see NSCD_SANITIZE (compile definition for the
# GoogleTest executables, environment variable for tests/cli) and use smaller problems
# where their physics allows it. docs/build-and-run.md, "Sanitizers".
option(NSCD_SANITIZE "Build with -fsanitize=address,undefined (tests use smaller problems)" OFF)
if(NSCD_SANITIZE)
  set(NSCD_SAN_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  # -O2 -march=native as in Release (FMA contraction, vector code): the same rounding, so
  # the tests see the same packings as in the ordinary build.
  add_compile_options(${NSCD_SAN_FLAGS} -O2 -g -march=native)
  add_link_options(${NSCD_SAN_FLAGS})
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(PETSC REQUIRED IMPORTED_TARGET PETSc>=3.18)
pkg_check_modules(HDF5MPI REQUIRED IMPORTED_TARGET hdf5-openmpi)
find_package(MPI REQUIRED COMPONENTS C CXX)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(GTest REQUIRED)
find_path(METIS_INCLUDE_DIR metis.h REQUIRED)
find_library(METIS_LIBRARY metis REQUIRED)

# The library: every source under src/ (one folder per part, see docs/architecture.md; a
# part's private headers sit beside its sources, e.g. src/decompose/distributed_impl.hpp).
file(GLOB_RECURSE NSCD_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/*.cpp)
add_library(nscd ${NSCD_SOURCES})
target_include_directories(nscd PUBLIC ${PROJECT_SOURCE_DIR}/include ${METIS_INCLUDE_DIR})
target_link_libraries(nscd PUBLIC PkgConfig::PETSC PkgConfig::HDF5MPI MPI::MPI_CXX Eigen3::Eigen ${METIS_LIBRARY})
target_compile_options(nscd PRIVATE -Wall -Wextra -Wno-unused-parameter)
# The revision at build time, not at configure time (version.hpp).
set(NSCD_GIT_REV_CPP ${PROJECT_BINARY_DIR}/generated/git_rev.cpp)
add_custom_target(nscd_git_rev
  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DOUT=${NSCD_GIT_REV_CPP} -P ${PROJECT_SOURCE_DIR}/cmake/git_rev.cmake
  BYPRODUCTS ${NSCD_GIT_REV_CPP}
  COMMENT "git revision")
target_sources(nscd PRIVATE ${NSCD_GIT_REV_CPP})
add_dependencies(nscd nscd_git_rev)

# Apps: apps/<name>.cpp -> executable <name>.
file(GLOB NSCD_APPS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/apps/*.cpp)
foreach(app ${NSCD_APPS})
  get_filename_component(name ${app} NAME_WE)
  add_executable(${name} ${app})
  target_link_libraries(${name} PRIVATE nscd)
endforeach()

# Tests: tests/test_<name>.cpp -> one GoogleTest executable each, run on 1 rank;
# a file named test_<name>_mpi.cpp is also run on 2, 3 and 4 ranks (oversubscribed).
enable_testing()
add_library(nscd_gtest_main STATIC ${PROJECT_SOURCE_DIR}/tests/support/gtest_mpi_main.cpp)
target_link_libraries(nscd_gtest_main PUBLIC nscd GTest::gtest)
target_include_directories(nscd_gtest_main PUBLIC ${PROJECT_SOURCE_DIR}/tests/support)
file(GLOB NSCD_TESTS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/test_*.cpp)
set(NSCD_TEST_ENV "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;OMPI_MCA_rmaps_base_oversubscribe=1;NSCD_SOURCE_DIR=${PROJECT_SOURCE_DIR};NSCD_BINARY_DIR=${PROJECT_BINARY_DIR}")
if(NSCD_SANITIZE)
  # halt_on_error: the first report ends the process with a non-zero exit, so the test fails.
  # Leaks are off by default: OpenMPI 4.1 dlcloses its MCA components (this build has no
  # mca_base_component_disable_dlclose), so its own exit-time leaks have "<unknown module>"
  # frames that no suppression can match, unless every malloc is unwound in full
  # (fast_unwind_on_malloc=0, about 1.8x slower). To check leaks too, configure with
  #   -DNSCD_ASAN_OPTIONS=halt_on_error=1:detect_leaks=1:fast_unwind_on_malloc=0
  # tests/sanitize/lsan.supp then mutes only stacks through OpenMPI, PETSc and hwloc.
  set(NSCD_ASAN_OPTIONS "halt_on_error=1:detect_leaks=0"
      CACHE STRING "ASAN_OPTIONS of the tests in the sanitizer build")
  list(APPEND NSCD_TEST_ENV
       "NSCD_SANITIZE=1"
       "ASAN_OPTIONS=${NSCD_ASAN_OPTIONS}"
       "LSAN_OPTIONS=suppressions=${PROJECT_SOURCE_DIR}/tests/sanitize/lsan.supp:print_suppressions=0"
       "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
endif()
foreach(t ${NSCD_TESTS})
  get_filename_component(name ${t} NAME_WE)
  add_executable(${name} ${t})
  target_link_libraries(${name} PRIVATE nscd_gtest_main)
  if(NSCD_SANITIZE)
    target_compile_definitions(${name} PRIVATE NSCD_SANITIZE=1)
  endif()
  set(ranks 1)
  if(name MATCHES "_mpi$")
    set(ranks 1 2 3 4)
  endif()
  foreach(np ${ranks})
    add_test(NAME ${name}_np${np}
             COMMAND ${MPIEXEC_EXECUTABLE} -n ${np} --oversubscribe $<TARGET_FILE:${name}>)
    set_tests_properties(${name}_np${np} PROPERTIES ENVIRONMENT "${NSCD_TEST_ENV}" TIMEOUT 900
                         PROCESSORS ${np})
  endforeach()
endforeach()

# App-level tests (options, bad input, scenes) are shell scripts in tests/cli/.
file(GLOB NSCD_CLI_TESTS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/cli/*.sh)
foreach(t ${NSCD_CLI_TESTS})
  get_filename_component(name ${t} NAME_WE)
  add_test(NAME cli_${name} COMMAND bash ${t} ${PROJECT_BINARY_DIR})
  set_tests_properties(cli_${name} PROPERTIES ENVIRONMENT "${NSCD_TEST_ENV}" TIMEOUT 900)
endforeach()
