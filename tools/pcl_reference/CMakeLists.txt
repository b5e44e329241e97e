# Builds the PCL reference driver (not part of microtopo's build or CI):
#   cmake -S tools/pcl_reference -B tools/pcl_reference/build -DCMAKE_BUILD_TYPE=Release
#   cmake --build tools/pcl_reference/build
cmake_minimum_required(VERSION 3.16)
# C is enabled only because Debian's PCLConfig pulls in VTK, whose MPI target needs it.
project(pcl_reference LANGUAGES C CXX)

find_package(PCL 1.13 REQUIRED COMPONENTS common kdtree search features)

add_executable(pcl_reference pcl_reference.cpp)
target_compile_features(pcl_reference PRIVATE cxx_std_17)
target_include_directories(pcl_reference PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(pcl_reference PRIVATE ${PCL_DEFINITIONS})
target_link_libraries(pcl_reference PRIVATE ${PCL_LIBRARIES})
