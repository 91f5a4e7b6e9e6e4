# Finds every dependency of craneassist from Debian's packages. A missing one stops
# configure with the name of the package that provides it (deploy/install-deps.sh
# installs them all).

macro(craneassist_require found what package)
  if(NOT ${found})
    message(FATAL_ERROR
      "craneassist: ${what} not found. Install the Debian package '${package}' "
      "(or run deploy/install-deps.sh as root).")
  endif()
endmacro()

find_package(Eigen3 3.4 QUIET NO_MODULE)
craneassist_require(Eigen3_FOUND "Eigen 3.4" libeigen3-dev)
if(NOT EXISTS "${EIGEN3_INCLUDE_DIR}/unsupported/Eigen/AutoDiff")
  message(FATAL_ERROR "craneassist: Eigen's unsupported AutoDiff module is missing (libeigen3-dev).")
endif()

find_package(nlohmann_json 3.11 QUIET)
craneassist_require(nlohmann_json_FOUND "nlohmann-json 3.11" nlohmann-json3-dev)

find_package(CLI11 QUIET)
craneassist_require(CLI11_FOUND "CLI11" libcli11-dev)

find_package(octomap QUIET)
craneassist_require(octomap_FOUND "OctoMap" liboctomap-dev)

find_package(dynamicEDT3D QUIET)
craneassist_require(dynamicEDT3D_FOUND "dynamicEDT3D" libdynamicedt3d-dev)

find_package(PkgConfig QUIET)
craneassist_require(PKG_CONFIG_FOUND "pkg-config" pkg-config)

# Only the PCL components the self-filter and point-cloud I/O use, through pkg-config:
# Debian's PCLConfig.cmake drags in VTK, whose targets need MPI's CMake targets.
pkg_check_modules(PCL QUIET IMPORTED_TARGET pcl_common>=1.13 pcl_io>=1.13 pcl_filters>=1.13 pcl_kdtree>=1.13)
craneassist_require(PCL_FOUND "PCL 1.13 (common, io, filters, kdtree)" libpcl-dev)
pkg_check_modules(IPOPT QUIET IMPORTED_TARGET ipopt)
craneassist_require(IPOPT_FOUND "Ipopt (pkg-config ipopt)" coinor-libipopt-dev)

find_package(ompl QUIET)
craneassist_require(OMPL_FOUND "OMPL 1.5" libompl-dev)

find_package(Boost 1.74 QUIET COMPONENTS system)
craneassist_require(Boost_FOUND "Boost 1.74 (Beast, Asio, system)" "libboost-dev libboost-system-dev")

find_package(Threads REQUIRED)

# OpenSSL: TLS on the service's port (Beast's ssl_stream), the tokens' salted hashes and
# their random bytes.
find_package(OpenSSL 3 QUIET COMPONENTS SSL Crypto)
craneassist_require(OPENSSL_FOUND "OpenSSL 3 (libssl, libcrypto)" libssl-dev)

# SQLite: the black box (server/blackbox.cpp).
find_package(SQLite3 QUIET)
craneassist_require(SQLite3_FOUND "SQLite 3" libsqlite3-dev)

find_package(GTest QUIET)
craneassist_require(GTest_FOUND "GoogleTest" libgtest-dev)

find_package(benchmark QUIET)
craneassist_require(benchmark_FOUND "Google Benchmark" libbenchmark-dev)
