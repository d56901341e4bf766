cmake_minimum_required(VERSION 3.18)
project(edbench C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_C_FLAGS_RELEASE "-O2")

option(EDBENCH_WERROR "Treat warnings as errors" ON)
option(EDBENCH_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

add_compile_options($<$<COMPILE_LANGUAGE:C>:-Wall> $<$<COMPILE_LANGUAGE:C>:-Wextra>)
if(EDBENCH_WERROR)
  add_compile_options($<$<COMPILE_LANGUAGE:C>:-Werror> $<$<COMPILE_LANGUAGE:CUDA>:-Werror=all-warnings>)
endif()
add_compile_definitions(_POSIX_C_SOURCE=200809L)
if(EDBENCH_SANITIZE)
  add_compile_options($<$<COMPILE_LANGUAGE:C>:-fsanitize=address,undefined> $<$<COMPILE_LANGUAGE:C>:-fno-omit-frame-pointer>
    $<$<COMPILE_LANGUAGE:C>:-fno-sanitize-recover=undefined>)
  add_link_options(-fsanitize=address,undefined)
endif()

# ---- dependencies -------------------------------------------------------
find_package(PkgConfig REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS C)

function(edbench_require_lib var lib header)
  find_library(${var}_LIB NAMES ${lib} REQUIRED)
  find_path(${var}_INC NAMES ${header} PATH_SUFFIXES suitesparse coin REQUIRED)
  message(STATUS "edbench: ${lib}: ${${var}_LIB} (headers ${${var}_INC})")
  set(${var}_LIB ${${var}_LIB} PARENT_SCOPE)
  set(${var}_INC ${${var}_INC} PARENT_SCOPE)
endfunction()

edbench_require_lib(CHOLMOD cholmod cholmod.h)
edbench_require_lib(UMFPACK umfpack umfpack.h)
edbench_require_lib(SSCONFIG suitesparseconfig SuiteSparse_config.h)
edbench_require_lib(LBFGS lbfgs lbfgs.h)
option(EDBENCH_GMSH "Link Gmsh (teddy meshing); OFF reads teddy meshes from the cache only" ON)
if(EDBENCH_GMSH)
  edbench_require_lib(GMSH gmsh gmshc.h)
else()
  set(GMSH_LIB "")
  set(GMSH_INC "")
  message(STATUS "edbench: Gmsh off: teddy meshes come from the cache")
endif()
pkg_check_modules(JANSSON REQUIRED IMPORTED_TARGET jansson)
pkg_check_modules(GSL REQUIRED IMPORTED_TARGET gsl)
pkg_check_modules(OPENBLAS REQUIRED IMPORTED_TARGET openblas)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
message(STATUS "edbench: jansson ${JANSSON_VERSION}, gsl ${GSL_VERSION}, openblas ${OPENBLAS_VERSION}, ipopt ${IPOPT_VERSION}")
find_package(MPI COMPONENTS C)
if(MPI_C_FOUND)
  message(STATUS "edbench: MPI ${MPI_C_VERSION}: samples can run across ranks (mpirun -np R edbench fit ...)")
else()
  message(STATUS "edbench: MPI not found: one process only")
endif()
find_program(GNUPLOT gnuplot)
message(STATUS "edbench: gnuplot: ${GNUPLOT}")
set(EDBENCH_CGAL_DATA "/usr/share/doc/libcgal-dev/data.tar.gz" CACHE FILEPATH "CGAL demo data archive (meshes)")
message(STATUS "edbench: mesh archive: ${EDBENCH_CGAL_DATA}")

# ---- CUDA (optional) ----------------------------------------------------
include(CheckLanguage)
check_language(CUDA)
if(CMAKE_CUDA_COMPILER)
  set(_cuda_default ON)
else()
  set(_cuda_default OFF)
endif()
option(EDBENCH_CUDA "Build the CUDA solvers" ${_cuda_default})
if(EDBENCH_CUDA)
  if(NOT CMAKE_CUDA_ARCHITECTURES)
    set(CMAKE_CUDA_ARCHITECTURES 90)
  endif()
  enable_language(CUDA)
  find_package(CUDAToolkit REQUIRED)
  message(STATUS "edbench: CUDA ${CUDAToolkit_VERSION}, architectures ${CMAKE_CUDA_ARCHITECTURES}")
else()
  message(STATUS "edbench: CUDA off")
endif()

# ---- versions recorded in each run's meta.json ---------------------------
execute_process(COMMAND git -C ${CMAKE_SOURCE_DIR} rev-parse --short HEAD
  OUTPUT_VARIABLE EDBENCH_GIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT EDBENCH_GIT)
  set(EDBENCH_GIT "unknown")
endif()
function(edbench_deb_version var pkg)
  execute_process(COMMAND dpkg-query -W -f=${Version} ${pkg}
    OUTPUT_VARIABLE v OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(NOT v)
    set(v "unknown")
  endif()
  set(${var} "${v}" PARENT_SCOPE)
endfunction()
edbench_deb_version(EDBENCH_SUITESPARSE_VERSION libsuitesparse-dev)
edbench_deb_version(EDBENCH_LBFGS_VERSION liblbfgs-dev)
if(EDBENCH_CUDA)
  set(EDBENCH_CUDA_VERSION "${CUDAToolkit_VERSION}")
else()
  set(EDBENCH_CUDA_VERSION "none")
endif()

# ---- the core library ---------------------------------------------------
file(GLOB EDCORE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_SOURCE_DIR}/model/*.c
  ${CMAKE_SOURCE_DIR}/solvers/*.c
  ${CMAKE_SOURCE_DIR}/solvers/forward/*.c
  ${CMAKE_SOURCE_DIR}/solvers/adjoint/*.c
  ${CMAKE_SOURCE_DIR}/solvers/update/*.c
  ${CMAKE_SOURCE_DIR}/solvers/linesearch/*.c
  ${CMAKE_SOURCE_DIR}/problems/*.c
  ${CMAKE_SOURCE_DIR}/harness/*.c)
list(FILTER EDCORE_SOURCES EXCLUDE REGEX ".*/harness/main\\.c$")
if(EDBENCH_CUDA)
  file(GLOB EDCUDA_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/solvers/cuda/*.cu)
  list(APPEND EDCORE_SOURCES ${EDCUDA_SOURCES})
else()
  list(APPEND EDCORE_SOURCES ${CMAKE_SOURCE_DIR}/solvers/cuda/gpu_stub.c)
endif()
add_library(edcore STATIC ${EDCORE_SOURCES})
target_include_directories(edcore PUBLIC
  ${CMAKE_SOURCE_DIR} ${CMAKE_SOURCE_DIR}/model ${CMAKE_SOURCE_DIR}/solvers
  ${CMAKE_SOURCE_DIR}/solvers/forward ${CMAKE_SOURCE_DIR}/solvers/adjoint
  ${CMAKE_SOURCE_DIR}/solvers/update ${CMAKE_SOURCE_DIR}/solvers/linesearch ${CMAKE_SOURCE_DIR}/solvers/cuda
  ${CMAKE_SOURCE_DIR}/problems ${CMAKE_SOURCE_DIR}/harness
  ${CHOLMOD_INC} ${UMFPACK_INC} ${SSCONFIG_INC} ${LBFGS_INC} ${GMSH_INC})
target_link_libraries(edcore PUBLIC
  ${CHOLMOD_LIB} ${UMFPACK_LIB} ${SSCONFIG_LIB} ${LBFGS_LIB} ${GMSH_LIB}
  PkgConfig::JANSSON PkgConfig::GSL PkgConfig::IPOPT PkgConfig::OPENBLAS OpenMP::OpenMP_C m)
if(NOT EDBENCH_GMSH)
  target_compile_definitions(edcore PUBLIC EDBENCH_NO_GMSH=1)
endif()
target_compile_definitions(edcore PUBLIC
  EDBENCH_CGAL_DATA="${EDBENCH_CGAL_DATA}" EDBENCH_GNUPLOT="${GNUPLOT}"
  EDBENCH_SOURCE_DIR="${CMAKE_SOURCE_DIR}" EDBENCH_GIT_COMMIT="${EDBENCH_GIT}"
  EDBENCH_SUITESPARSE_VERSION="${EDBENCH_SUITESPARSE_VERSION}" EDBENCH_LBFGS_VERSION="${EDBENCH_LBFGS_VERSION}"
  EDBENCH_IPOPT_VERSION="${IPOPT_VERSION}" EDBENCH_CUDA_VERSION="${EDBENCH_CUDA_VERSION}")
if(MPI_C_FOUND)
  target_compile_definitions(edcore PUBLIC EDBENCH_HAVE_MPI=1)
  target_link_libraries(edcore PUBLIC MPI::MPI_C)
endif()
if(EDBENCH_CUDA)
  target_compile_definitions(edcore PUBLIC EDBENCH_HAVE_CUDA=1)
  target_link_libraries(edcore PUBLIC CUDA::cudart_static)
  set_target_properties(edcore PROPERTIES CUDA_SEPARABLE_COMPILATION OFF)
  target_compile_options(edcore PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:-Xcompiler=-Wall,-Wextra>)
endif()

add_executable(edbench ${CMAKE_SOURCE_DIR}/harness/main.c)
target_link_libraries(edbench PRIVATE edcore)

# ---- tests --------------------------------------------------------------
enable_testing()
file(GLOB EDTEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/test_*.c)
foreach(src ${EDTEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE edcore)
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS unit SKIP_RETURN_CODE 77
    ENVIRONMENT "EDBENCH=$<TARGET_FILE:edbench>;OMP_NUM_THREADS=2;OPENBLAS_NUM_THREADS=1;OMP_WAIT_POLICY=PASSIVE")
endforeach()
file(GLOB EDCLI_TESTS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/cli_*.sh)
foreach(src ${EDCLI_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_test(NAME ${name} COMMAND bash ${src} $<TARGET_FILE:edbench> ${CMAKE_BINARY_DIR}/testdata)
  set_tests_properties(${name} PROPERTIES LABELS cli SKIP_RETURN_CODE 77
    ENVIRONMENT "OMP_NUM_THREADS=2;OPENBLAS_NUM_THREADS=1;OMP_WAIT_POLICY=PASSIVE")
endforeach()

# ---- the CUDA source run on the host (no GPU needed) ----------------------
# gpu_emulate.h stands in for the CUDA runtime, so CI checks the GPU code
# path (kernels as loops) against the CPU solvers on every machine.
option(EDBENCH_GPU_EMULATION "Build the host emulation of the CUDA solvers (tests)" ON)
if(EDBENCH_GPU_EMULATION AND NOT EDBENCH_SANITIZE)
  enable_language(CXX)
  file(WRITE ${CMAKE_BINARY_DIR}/gpu_emulate.cpp "#include \"${CMAKE_SOURCE_DIR}/solvers/cuda/gpu_solver.cu\"\n")
  set_source_files_properties(${CMAKE_BINARY_DIR}/gpu_emulate.cpp PROPERTIES COMPILE_OPTIONS "-w")
  add_executable(test_gpu_emu ${CMAKE_SOURCE_DIR}/tests/test_gpu.c ${CMAKE_BINARY_DIR}/gpu_emulate.cpp)
  add_executable(edbench_emu ${CMAKE_SOURCE_DIR}/harness/main.c ${CMAKE_BINARY_DIR}/gpu_emulate.cpp)
  foreach(t test_gpu_emu edbench_emu)
    target_compile_definitions(${t} PRIVATE ED_GPU_EMULATE)
    target_compile_features(${t} PRIVATE cxx_std_17)
    target_link_libraries(${t} PRIVATE edcore)
  endforeach()
  add_test(NAME test_gpu_emu COMMAND test_gpu_emu)
  set_tests_properties(test_gpu_emu PROPERTIES LABELS emu
    ENVIRONMENT "OMP_NUM_THREADS=2;OMP_WAIT_POLICY=PASSIVE;OPENBLAS_NUM_THREADS=1")
  # the test's cube keeps its own numbering by default (auto); the same
  # checks on the Morton numbering, where the device's vertex order differs
  # from the mesh's
  add_test(NAME test_gpu_emu_morton COMMAND test_gpu_emu)
  set_tests_properties(test_gpu_emu_morton PROPERTIES LABELS emu
    ENVIRONMENT "EDBENCH_GPU_ORDER=morton;OMP_NUM_THREADS=2;OMP_WAIT_POLICY=PASSIVE;OPENBLAS_NUM_THREADS=1")
  add_test(NAME emu_fit_gpu COMMAND bash ${CMAKE_SOURCE_DIR}/tests/emu_fit_gpu.sh $<TARGET_FILE:edbench> $<TARGET_FILE:edbench_emu>)
  set_tests_properties(emu_fit_gpu PROPERTIES LABELS emu
    ENVIRONMENT "OMP_NUM_THREADS=2;OMP_WAIT_POLICY=PASSIVE;OPENBLAS_NUM_THREADS=1")
  add_test(NAME emu_bench_gpu COMMAND bash ${CMAKE_SOURCE_DIR}/tests/emu_bench_gpu.sh $<TARGET_FILE:edbench_emu>)
  set_tests_properties(emu_bench_gpu PROPERTIES LABELS emu
    ENVIRONMENT "OMP_NUM_THREADS=2;OMP_WAIT_POLICY=PASSIVE;OPENBLAS_NUM_THREADS=1")
  add_test(NAME emu_gpu_translated COMMAND bash ${CMAKE_SOURCE_DIR}/tests/emu_gpu_translated.sh $<TARGET_FILE:edbench> $<TARGET_FILE:edbench_emu>)
  set_tests_properties(emu_gpu_translated PROPERTIES LABELS emu
    ENVIRONMENT "OMP_NUM_THREADS=2;OMP_WAIT_POLICY=PASSIVE;OPENBLAS_NUM_THREADS=1")
endif()
