# A project outside TraqPoint's tree that uses an installed TraqPoint, as a user's would:
#   cmake -S tests/consumer -B /tmp/consumer -DCMAKE_PREFIX_PATH=<install prefix>
cmake_minimum_required(VERSION 3.16)
project(traqpoint_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)

find_package(TraqPoint 0.1 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d features2d)

add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE TraqPoint::traqpoint opencv_imgproc opencv_calib3d)
